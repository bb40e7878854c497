"""A stable-baselines3 VecEnv over the batched simulator: many races in one array.

Needs the optional extra ``f1_marl[rl]`` (stable-baselines3); only this module imports
it. Every car of every race is one of the VecEnv's environments (parameter sharing:
one policy drives all cars, each from its own observation), so ``num_envs = n_races *
n_cars`` and index ``e * n_cars + i`` is car i of race e. One ``step`` advances all
races with one call of :func:`f1_marl.sim.step`: no Python loop over environments.

With ``opponents={car: driver}`` those cars are driven inside the env (batched: one
call per step for all races) and only the other cars, the ``learners``, are rows:
``num_envs = n_races * len(learners)``, index ``e * len(learners) + j``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from f1_marl.env.rules import (
    START_KEYS,
    Penalties,
    Rules,
    check_choice,
    check_scenario_keywords,
    check_seed,
    check_start,
    draw_starts,
    override_at_detection,
    retire_reason,
    start_extremes,
    start_speeds,
)
from f1_marl.env.spaces import (
    ACTION_MODES,
    DEFAULT_PREVIEW_M,
    action_space,
    build_layout,
    observation_space,
    observe_batch,
    real_array,
)
from f1_marl.errors import EnvArgumentError, ResetNeededError
from f1_marl.scenario import Scenario, load_scenario
from f1_marl.sim import (
    NPX,
    SimState,
    Tolerances,
    build_model,
    controls_from_normalized,
    initial_state,
    of_others,
    put_envs,
    retire,
    step,
    wake,
)

MAX_RACES = 100_000
"""Most races one F1VecEnv holds: a step of two-car races peaks at about 3 kB per race
(59 MB measured at 20 000 races, more with more cars), so 100 000 races need a few
hundred MB; far more ran out of memory in reset()."""


def check_n_races(n_races: object) -> int:
    """``n_races`` as an int: an integer (Python or numpy, not a bool) in
    [1, :data:`MAX_RACES`], else an :class:`~f1_marl.errors.EnvArgumentError` naming it."""
    if isinstance(n_races, (bool, np.bool_)) or not isinstance(n_races, (int, np.integer)):
        raise EnvArgumentError(
            f"n_races must be an integer >= 1, got {n_races!r} ({type(n_races).__name__})"
        )
    if not 1 <= n_races <= MAX_RACES:
        raise EnvArgumentError(
            f"n_races must be an integer in [1, {MAX_RACES}] (MAX_RACES: about 3 kB of "
            f"memory per race and step), got {n_races!r}"
        )
    return int(n_races)


@dataclass(frozen=True)
class RacesStep:
    """What one :meth:`F1VecEnv.advance` did, every car of every race (rows ``e *
    n_cars + i``, or (n_races, n_cars) arrays), before any restart."""

    observations: np.ndarray  # (n_races * n_cars, obs_size) float32, after the step
    rewards: np.ndarray  # (n_races, n_cars) [s-equivalent], 0 for cars not racing
    ended: np.ndarray  # (n_races,) bool: the race is over (finish, a car out, max_steps)
    stopped: np.ndarray  # (n_races, n_cars) bool: the car stopped racing on this step
    terminated: np.ndarray  # (n_races, n_cars) bool: own stop or finish of an ended race
    finished: np.ndarray  # (n_races,) bool: the last lap is done
    retired: np.ndarray | None  # (n_races, n_cars) str, the reason where ``stopped``;
    # None when no race ended on the step
    race_time: np.ndarray  # (n_races, n_cars) [s] since the race's start


class BatchedDriver(Protocol):
    """A fixed driver of one car in every race of the batch."""

    action_mode: str  # "normalized" (4 actions) or "physical" (5 SI controls)
    start: Mapping[str, float] | None  # its start state (t, v, y, phi, E_b), or drawn

    def act(self, observations: np.ndarray, nodes: np.ndarray) -> np.ndarray:
        """Actions (n_races, 4 or 5) for its car's observations (n_races, obs_size)
        at the races' mesh nodes (n_races,)."""
        ...


class F1VecEnv(VecEnv):
    """``n_races`` races of the scenario's cars as a VecEnv of ``n_races * n_cars``
    environments, normalized actions (clipped to [-1, 1]; NaN raises), the observations
    and rewards of :class:`~f1_marl.env.F1RacingEnv` (same layout, same penalties).

    Episodes: a race ends for all its cars when the last lap is done (terminated), when
    any of its cars stops racing (that car terminated, the others truncated, with
    ``infos[k]["TimeLimit.truncated"] = True`` so that SB3 bootstraps their values), or
    after ``max_steps`` steps (truncated). A race that ends is reset at once, its cars'
    last observations in ``infos[k]["terminal_observation"]``; ``infos[k]`` then also
    holds ``retired`` (the reason or None), ``finished`` and ``race_time`` [s]. Starts
    are drawn like ``F1RacingEnv.reset`` from the VecEnv's own generator (``seed()``).
    Track limits: ``"terminate"`` or ``"wall"``; collisions: as in the PettingZoo env.
    Wrap with ``VecMonitor`` for episode returns. ``n_races``: an integer (numpy's too,
    not a bool) in [1, :data:`MAX_RACES`]. One step is :meth:`advance` (all races) then
    :meth:`restart` of the ended ones; TorchRL's env calls the two apart.

    ``opponents``: ``{car: BatchedDriver}`` drives those cars inside the env (their
    start state fixed when the driver gives one, e.g. a replayed solution's); the
    rows are the other cars' (``learners``), with their rewards; a race ends when a
    learner stops racing, while an opponent that stops leaves the race and the learners
    race on (a replayed opponent cannot react to a learner off its equilibrium line).
    ``learner_mode``: the learners' actions, ``"normalized"`` (4) or ``"physical"`` (5
    SI controls, for physical action maps such as ``"plan"``).
    """

    def __init__(
        self,
        scenario: str | Scenario = "default",
        n_races: int = 64,
        *,
        laps: int = 1,
        reward: str = "time",
        track_limits: str = "terminate",
        collisions: str = "terminate",
        max_steps: int | None = None,
        preview_m: tuple[float, ...] = DEFAULT_PREVIEW_M,
        penalties: Penalties | None = None,
        tolerances: Tolerances | None = None,
        seed: int | None = None,
        opponents: Mapping[str, BatchedDriver] | None = None,
        learner_mode: str = "normalized",
        **scenario_overrides: Any,
    ) -> None:
        n_races = check_n_races(n_races)
        check_choice("learner_mode", learner_mode, ACTION_MODES)
        check_scenario_keywords(scenario_overrides)
        self.scenario = load_scenario(scenario, **scenario_overrides)
        self.rules = Rules.create(
            self.scenario,
            reward,
            track_limits,
            collisions,
            penalties,
            max_steps,
            track_limit_modes=("terminate", "wall"),
        )
        self.model = build_model(
            self.scenario, laps=laps, walls=track_limits == "wall", tolerances=tolerances
        )
        self.layout = build_layout(self.model, preview_m)
        self.n_races = n_races
        self.n_cars = self.model.n_cars
        self._opponents = _opponent_drivers(self.model.car_names, opponents or {})
        self.learners = tuple(
            c for i, c in enumerate(self.model.car_names) if i not in dict(self._opponents)
        )
        self._rows = np.array([self.model.car_names.index(c) for c in self.learners])
        self.reward_mode = self.rules.reward
        self.track_limits = self.rules.track_limits
        self.collisions = self.rules.collisions
        self.max_steps = self.rules.max_steps
        self.penalties = self.rules.penalties
        self.render_mode = None
        self._rng = np.random.default_rng(check_seed(seed))
        self._v_start = start_speeds(self.scenario)
        check_start(self.model, start_extremes(self.scenario, self.model, self._v_start))
        self.learner_mode = learner_mode
        first = self.model.vehicles[int(self._rows[0])] if len(self._rows) else None
        super().__init__(
            n_races * len(self.learners),
            observation_space(self.layout),
            action_space(learner_mode, first),
        )
        self._actions: np.ndarray | None = None
        self.state: SimState | None = None
        self._override: np.ndarray | None = None  # (n_races, n_cars) granted (2026 rules)

    # --- VecEnv API --------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Start every race; returns the observations (num_envs, obs_size) float32."""
        given = sorted({str(k) for options in self._options for k in (options or {})})
        if given:
            raise EnvArgumentError(
                f"F1VecEnv takes no reset options (its starts are drawn from the scenario's "
                f"ranges), got {given} from set_options()"
            )
        if self._seeds[0] is not None:
            self._rng = np.random.default_rng(self._seeds[0])
        self._reset_seeds()
        self._reset_options()
        self._actions = None  # actions stored before the reset belong to no step
        self.state, self._E_b_target = self._starts(self.n_races)
        self._override = self._no_override(self.n_races)
        self._steps = np.zeros(self.n_races, dtype=np.int64)
        self._t_start = self.state.t.copy()
        self._wake = wake(self.model, self.state)
        self._obs_full = self._observe(self.state, self._wake, self._E_b_target)
        return self._learner_rows(self._obs_full)

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions (num_envs, 4) for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """Advance every race by one mesh interval; returns (obs, rewards, dones, infos)."""
        actions, self._actions = self._actions, None  # taken: the next step needs new ones
        if actions is None and self.state is not None:
            raise ResetNeededError(
                "step_wait() without actions: call step_async(actions) first (or step(actions))"
            )
        E, C, L = self.n_races, self.n_cars, len(self.learners)
        out = self.advance(actions)
        obs = out.observations
        infos: list[dict[str, Any]] = [{} for _ in range(E * C)]  # learner rows kept below
        races = np.flatnonzero(out.ended)
        if races.size:
            for e in races.tolist():
                for i in range(C):
                    k = e * C + i
                    infos[k] = {
                        "terminal_observation": obs[k].copy(),
                        "TimeLimit.truncated": not bool(out.terminated[e, i]),
                        "retired": str(out.retired[e, i]) if out.stopped[e, i] else None,
                        "finished": bool(out.finished[e]) and not out.stopped[e, i],
                        "race_time": float(out.race_time[e, i]),
                    }
            self.restart(races)  # the terminal observations above are copies
        rewards = out.rewards
        if self._opponents:
            keep = (np.arange(E)[:, None] * C + self._rows[None, :]).ravel()
            infos = [infos[k] for k in keep.tolist()]
            obs, rewards = self._learner_rows(obs), rewards[:, self._rows]
        dones = np.repeat(out.ended, L)
        return obs, rewards.ravel().astype(np.float32), dones, infos

    def advance(self, actions: Any) -> RacesStep:
        """One step of every race with the learners' normalized ``actions`` (num_envs, 4),
        checked (real, finite), clipped to [-1, 1] (with ``learner_mode="physical"``
        their SI controls (num_envs, 5): P_f, P_k, P_brk, P_K2ES [W], a_lat [m/s^2],
        projected onto the limits as any physical action); ended races are **not** restarted
        (:meth:`restart` does that; :meth:`step_wait` calls both, TorchRL's env
        :class:`~f1_marl.env.torchrl_env.F1TorchRLEnv` one per call)."""
        if self.state is None:
            raise ResetNeededError("the F1VecEnv was never reset: call reset() before step()")
        m = self.model
        E, C, L = self.n_races, self.n_cars, len(self.learners)
        a = real_array(actions, f"actions of the F1VecEnv (cars {list(self.learners)})")
        width = 5 if self.learner_mode == "physical" else 4
        if a.shape != (E * L, width):
            raise EnvArgumentError(
                f"{self.learner_mode} actions must have shape ({E * L}, {width}), got {a.shape}"
            )
        if not np.isfinite(a).all():
            bad = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
            raise EnvArgumentError(
                f"action of environment {bad} (race {bad // L}, car "
                f"{self.learners[bad % L]!r}) is not finite: {a[bad].tolist()}"
            )
        st = self.state
        physical: dict[int, np.ndarray] = {}
        if width == 5:  # the learners' SI controls beside (dummy) normalized actions
            physical = {int(i): a.reshape(E, L, 5)[:, j] for j, i in enumerate(self._rows)}
            a = np.zeros((E * L, 4))
        if self._opponents:
            a, more = self._opponent_actions(a.reshape(E, L, 4), st.node)
            physical.update(more)
        a = np.ascontiguousarray(np.clip(a, -1.0, 1.0).reshape(E, C, 4).transpose(2, 0, 1))
        c_x, c_z = self._wake
        u = controls_from_normalized(
            st.cars,
            a[0],
            a[1],
            a[2],
            a[3],
            c_z,
            m.curvature_cars.take(st.node, axis=0),
            m.stacked,
            NPX,
        )
        if physical:
            u = _put_columns(u, physical)
        racing = st.active
        st, rep = step(m, st, u, wake_now=(c_x, c_z), k2es_follows=True, override=self._override)
        if self._override is not None:  # the 1 s rule at the detection points (2026)
            self._override = override_at_detection(m, self._override, st.node, st.t, st.active)
        off, hit, stopped = self.rules.retirements(
            rep.stalled, rep.spun, rep.off_track, rep.collision
        )
        out = off | hit
        if out.any():
            st = retire(st, out)
        rewards = self._rewards(st, rep, racing, stopped)
        self._steps += 1
        # a stopped opponent leaves the race (as in the PettingZoo env); the learners
        # race on: a replayed opponent cannot react, and its retirement is not theirs
        ended = rep.finished | (stopped[:, self._rows].any(axis=1) if self._opponents
                                else stopped.any(axis=1))
        if self.max_steps is not None:
            ended |= self._steps >= self.max_steps
        self._wake = wake(m, st)
        obs = self._observe(st, self._wake, self._E_b_target, self._override)
        self.state = st
        self._obs_full = obs
        return RacesStep(
            observations=obs,
            rewards=rewards,
            ended=ended,
            stopped=stopped,
            terminated=ended[:, None] & (stopped | rep.finished[:, None]),
            finished=rep.finished,
            retired=retire_reason(rep.stalled, rep.spun, off, NPX) if ended.any() else None,
            race_time=st.t - self._t_start,
        )

    def restart(self, races: np.ndarray) -> np.ndarray:
        """Restart ``races`` (indices) with new starts drawn from the scenario's ranges;
        returns their cars' observations (len(races) * n_cars, obs_size), also written
        into the rows of the observations the last :meth:`advance` returned."""
        if self.state is None:
            raise ResetNeededError("the F1VecEnv was never reset: call reset() first")
        m, C = self.model, self.n_cars
        races = np.asarray(races, dtype=np.int64)
        fresh, target = self._starts(races.size)
        self.state = put_envs(self.state, races, fresh)
        self._E_b_target = self._E_b_target.copy()
        self._E_b_target[races] = target
        self._t_start = self._t_start.copy()
        self._t_start[races] = fresh.t
        self._steps[races] = 0
        if self._override is not None:
            self._override[races] = False
        w_x, w_z = wake(m, fresh)
        self._wake = (
            _put_rows(self._wake[0], races, w_x),
            _put_rows(self._wake[1], races, w_z),
        )
        obs = self._observe(fresh, (w_x, w_z), target)
        rows = (races[:, None] * C + np.arange(C)[None, :]).ravel()
        self._obs_full[rows] = obs  # in place: the array advance() returned changes too
        return obs

    def learner_observations(self) -> np.ndarray:
        """The learners' latest observations (num_envs, obs_size): after :meth:`advance`
        the ended races' last ones, after :meth:`restart` the new starts'."""
        if self.state is None:
            raise ResetNeededError("the F1VecEnv was never reset: call reset() first")
        return self._learner_rows(self._obs_full)

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Seed the starts of the next :meth:`reset` (``seed`` None or an integer >= 0;
        anything else raises :class:`~f1_marl.errors.EnvArgumentError` here, not deep
        inside stable-baselines3)."""
        return super().seed(check_seed(seed))

    def close(self) -> None:
        """Nothing to release (no subprocesses, no windows)."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The attribute of the (one, shared) environment, once per index."""
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the shared environment (all indices share it)."""
        setattr(self, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call a method of the shared environment, once per index."""
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """No environment is wrapped by a Gymnasium wrapper."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """No rendering in the batched env (render one race with F1RacingEnv)."""
        return [None for _ in range(self.num_envs)]

    # --- opponents -----------------------------------------------------------------------
    def _learner_rows(self, obs: np.ndarray) -> np.ndarray:
        """The learners' rows of all cars' observations; the opponents' kept for them."""
        if not self._opponents:
            return obs
        self._obs_all = obs.reshape(self.n_races, self.n_cars, -1)
        return self._obs_all[:, self._rows].reshape(-1, self.layout.size)

    def _opponent_actions(
        self, learner: np.ndarray, nodes: np.ndarray
    ) -> tuple[np.ndarray, dict[int, np.ndarray]]:
        """All cars' normalized actions (E, C, 4) and the physical controls (E, 5) of
        the physical-mode opponents by car index."""
        full = np.zeros((self.n_races, self.n_cars, 4))
        full[:, self._rows] = learner
        physical: dict[int, np.ndarray] = {}
        for i, driver in self._opponents:
            act = np.asarray(driver.act(self._obs_all[:, i], nodes), dtype=np.float64)
            if driver.action_mode == "physical":
                physical[i] = act
            else:
                full[:, i] = act
        return full, physical

    # --- internals ---------------------------------------------------------------------
    def _starts(self, n: int) -> tuple[SimState, np.ndarray]:
        """n new starts drawn from the scenario's ranges, and their battery targets [J]."""
        m = self.model
        start = draw_starts(self.scenario, m, self._rng, n, self._v_start)
        for i, driver in self._opponents:
            for key, value in (driver.start or {}).items():
                start[key][:, i] = value
        state = initial_state(m, n, **start)
        return state, start["E_b"] + m.stacked.dE_b_target

    def _observe(
        self,
        state: SimState,
        wake_now: tuple[np.ndarray, np.ndarray],
        target: np.ndarray,
        override: np.ndarray | None = None,
    ) -> np.ndarray:
        """Observations (n races * n_cars, size) of ``state``; ``override`` the cars'
        override flags (None: none granted, as at a start)."""
        obs = observe_batch(
            self.model, self.layout, state, wake_now[0], wake_now[1], target, override
        )
        return obs.reshape(-1, self.layout.size)

    def _no_override(self, n: int) -> np.ndarray | None:
        """Override flags of n races before their first detection point (all False);
        None when no car has an override curve (the 2025 rules: nothing to track)."""
        if self.model.override_cars is None:
            return None
        return np.zeros((n, self.n_cars), dtype=bool)

    def _rewards(self, st: SimState, rep, racing: np.ndarray, stopped: np.ndarray) -> np.ndarray:
        """The rewards of F1RacingEnv (:meth:`Rules.reward_of`), (n_races, n_cars)."""
        m = self.model
        competitive = self.rules.reward == "competitive"
        reward = self.rules.reward_of(
            m,
            rep.dt,
            of_others(m, rep.dt).sum(axis=2) if competitive else 0.0,
            of_others(m, racing).sum(axis=2) if competitive else 0,
            stopped,
            rep.wall,
            rep.collision,
            rep.line[:, None],
            st.E_b,
            self._E_b_target,
            st.lap[:, None],
            m.s.take(st.node)[:, None],
            NPX,
        )
        return np.where(racing, reward, 0.0)


def _opponent_drivers(
    cars: Sequence[str], opponents: Mapping[str, BatchedDriver]
) -> list[tuple[int, BatchedDriver]]:
    """(car index, driver) of every opponent, checked."""
    unknown = sorted(set(opponents) - set(cars))
    if unknown:
        raise EnvArgumentError(f"opponents {unknown} are not cars of the scenario {list(cars)}")
    if len(opponents) >= len(cars):
        raise EnvArgumentError("opponents drive every car: at least one car must be a learner")
    out = []
    for car, driver in opponents.items():
        if getattr(driver, "action_mode", None) not in ("normalized", "physical"):
            raise EnvArgumentError(
                f"opponent {car!r}: action_mode must be 'normalized' or 'physical'"
            )
        extra = sorted(set(getattr(driver, "start", None) or {}) - set(START_KEYS))
        if extra:
            raise EnvArgumentError(
                f"opponent {car!r}: unknown start keys {extra}; known {START_KEYS}"
            )
        out.append((cars.index(car), driver))
    return out


def _put_columns(u: Any, physical: dict[int, np.ndarray]) -> Any:
    """The controls ``u`` (fields (E, C)) with car i's columns set to ``physical[i]``
    (E, 5: P_f, P_k, P_brk, P_K2ES, a_lat)."""
    fields = [np.array(f, dtype=np.float64) for f in u]
    for i, controls in physical.items():
        for field, column in zip(fields, controls.T, strict=True):
            field[:, i] = column
    return type(u)(*fields)


def _put_rows(full: np.ndarray, rows: np.ndarray, part: np.ndarray) -> np.ndarray:
    out = full.copy()
    out[rows] = part
    return out


__all__ = ["F1VecEnv", "BatchedDriver", "RacesStep", "MAX_RACES", "check_n_races"]
