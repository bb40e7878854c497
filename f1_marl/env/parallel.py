"""The PettingZoo parallel environment: n Formula 1 cars racing on one track."""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from f1_marl.env.numeric_infos import INFO_LAYOUTS, NumericInfos
from f1_marl.env.render import Renderer
from f1_marl.env.rules import (
    COLLISIONS,
    REWARDS,
    SCENARIO_KEYS,
    TRACK_LIMITS,
    Penalties,
    Rules,
    check_choice,
    check_reset_options,
    check_scenario_keywords,
    check_seed,
    check_start,
    draw_starts,
    override_at_detection,
    retire_reason,
    start_speeds,
)
from f1_marl.env.spaces import (
    ACTION_MODES,
    DEFAULT_PREVIEW_M,
    action_space,
    build_layout,
    check_action,
    observation_space,
    observe_race,
)
from f1_marl.errors import EnvArgumentError, ResetNeededError
from f1_marl.physics import CONTROL_NAMES, STATE_NAMES, Control
from f1_marl.scenario import Scenario, load_scenario
from f1_marl.sim import MATHX, RaceState, Tolerances, build_model, controls_from_normalized, scalar

__all__ = [
    "F1RacingEnv",
    "Penalties",
    "REWARDS",
    "TRACK_LIMITS",
    "COLLISIONS",
    "SCENARIO_KEYS",
]
_HISTORY = 400  # nodes of each car's line kept for rendering


class F1RacingEnv(ParallelEnv):
    """## Description

    n Formula 1 cars (the scenario's, at least one) race a flying lap (or ``laps``
    laps) on one track, with the physics of ``docs/spec.md``: a hybrid power
    unit with fuel and battery budgets, friction ellipses, and the wake of the cars
    ahead (less drag, less downforce behind them). The environment is stepped in
    *space*: one step advances every car by one interval of the track's mesh (all cars
    are always "at the same place"; the time gaps between them are state). The game
    theory solver of ``f1_marl.games`` solves the same model on the same mesh, so a
    solver solution replayed in ``physical`` action mode gives back its states.

    ## Action space

    ``action_mode="normalized"`` (default): ``Box(-1, 1, (4,), float32)``

    | idx | action   | -1 .. +1 means                                                  |
    |-----|----------|-----------------------------------------------------------------|
    | 0   | throttle | fuel power P_f = 0 .. P_f,max (1.21 MW)                         |
    | 1   | mguk     | MGU-K electrical power P_kdc = P_kdc,min (harvest, -120 kW) .. |
    |     |          | 0 .. P_kdc,max (deploy, +120 kW); P_K2ES = min(0, P_kdc)        |
    | 2   | brake    | brake power 0 .. min(P_brk,max, v F_dec,max(v)), the tyres'     |
    |     |          | full braking force at this speed                                |
    | 3   | lateral  | a_lat = v v_c gamma + lateral g, clipped to [-g, g]: 0 keeps    |
    |     |          | the heading along the centerline, +-1 adds the full grip the    |
    |     |          | wake leaves, g = (1 - C_z) F_lat,max(v) / m, to the right/left  |

    Values outside [-1, 1] (beyond float32 rounding), NaN or a wrong shape raise a
    ValueError naming the agent (``clip_actions=True`` clips instead).

    ``action_mode="physical"``: ``Box(float64)`` of the model's controls in SI units
    (P_f [W], P_k [W], P_brk [W], P_K2ES [W], a_lat [m/s^2]) within their bounds. A
    dict ``{agent: mode}`` mixes modes (e.g. a learner against an equilibrium replay).

    Every control is projected onto the model's limits before the step: power bounds,
    energy budgets (fuel and K2ES per lap, the battery window) and the friction
    ellipses with the wake's downforce loss (``f1_marl.sim.core`` gives the order).
    ``infos[agent]["projections"]`` reports every limit that acted and by how much.

    ## Observation space

    ``Box(float32)`` of 11 own features, 4 per other car and 3 per preview distance
    (39 for two cars and the 8 default distances); the table and scales are in
    ``f1_marl.env.spaces``: speed, position between the track limits, heading, battery
    (and its margin to the target), fuel and K2ES budgets left, distance to the line
    and to the finish, the wake felt now; per other car the time gap, lateral gap,
    speed difference and a racing flag; per distance ahead the track's curvature and
    the room to both limits.

    ## Rewards

    ``reward="time"`` (default): minus the time [s] the car spent on the step (summed
    over the lap: minus the lap time, the solver's cost). ``reward="competitive"``: the
    time gained on the others, -dt_i + mean(dt_j) over the other racing cars. Penalties
    (:class:`Penalties`, seconds) are subtracted: a car that stops racing before the
    finish (off track, collision, stall, spin) pays ``retire_s`` plus the rest of the
    race at ``retire_speed`` (so that crashing never beats driving on); each step at a
    wall ``wall_s``; each step in a collision (``collisions="penalize"``)
    ``collision_s``; at every line ``battery_s_per_MJ`` per MJ that E_b is below its
    target E_b,start + dE_b_target.

    ## Starting state

    Every car at s = 0 (flying start) with E_f = E_K2ES = 0, its time t_init, lateral
    offset y_init, heading phi_init and battery E_b0 from the scenario; where the
    scenario gives ``t_init_range``, ``y_init_range`` or ``E_b0_range`` these are drawn
    uniformly by ``reset(seed)`` (from the env's own generator only; offsets are kept
    within the track limits). Speed: with a ``common`` start (the default for two or
    more cars) every car's the same, the solver's (the first car's v_init, else its
    solo flying lap's start speed); otherwise each car's v_init if > 0, else the
    quasi-steady speed at s = 0. ``reset(options={"start": {agent: {"t", "v", "y",
    "phi", "E_b"}}})`` sets any of these exactly (a solver solution's start, say).
    Every start value is checked against the model's limits
    (:func:`f1_marl.physics.limits.start_bounds`: v in (v_min, 150 m/s], |phi| <=
    phi_max, E_b in [0, E_b_max], t finite; y within the car's track limits at s = 0)
    and ``seed`` must be None or an integer >= 0: anything else raises
    :class:`~f1_marl.errors.EnvArgumentError` naming the agent and field (the rules
    are in :mod:`f1_marl.env.rules`, shared with the VecEnv).

    ## Episode end

    Terminated: every car at the finish line of the last lap; a car leaving the track
    (``track_limits="terminate"``; ``"wall"`` keeps it on the limit instead, ``"ignore"``
    lets it run); cars in a collision (``collisions="terminate"``; the scenario's
    ``collision = false`` turns detection off); a car whose speed falls below v_min
    (stalled) or whose heading passes phi_max (spun). Such a car is removed from
    ``agents`` and no longer makes a wake. Truncated: after ``max_steps`` steps.
    ``agents`` is empty once every car is done; ``step`` then (or before any ``reset``)
    raises :class:`~f1_marl.errors.ResetNeededError`.

    ## Infos

    Per agent: ``state`` (the physics state, SI), ``s`` [m] and ``node`` (mesh node) in
    the lap, ``lap`` (completed), ``wake`` (C_x, C_z felt on the step; at reset: now),
    ``controls`` (applied, SI), ``projections`` ({limit: violation}, units in
    ``f1_marl.sim.LIMITS``), ``infeasible``, the events ``off_track``, ``wall``,
    ``collision``, ``stalled``, ``spun``, ``retired`` (the reason, or None),
    ``finished``, ``lap_times``/``sector_times`` [s] so far (found where the arc
    length crosses the line and the sector boundaries), ``gaps`` ({other racing
    car: (t_gap [s], y_gap [m])}, this car minus the other) and ``observed`` ({other
    racing car: {"v" [m/s], "phi" [rad]}}: what a team sees of it beside the gaps; the
    closed-loop game drivers read both).

    ``infos="numeric"`` gives the same content as flat, fixed-size numbers per agent
    (float, int, bool; the same keys for every agent), for libraries that make tensors
    of the infos (TorchRL, BenchMARL): the keys are in
    :mod:`f1_marl.env.numeric_infos` (``env.numeric_infos.keys``).

    ## Arguments

    ``scenario`` (name, path or Scenario; default ``"default"``); ``action_mode``;
    ``laps`` (1; per-lap budgets reset at each line); ``reward``; ``track_limits``;
    ``collisions``; ``max_steps`` (None); ``sectors`` (3); ``preview_m`` (distances
    ahead [m]); ``penalties``; ``clip_actions``; ``tolerances``
    (``f1_marl.sim.Tolerances``); ``render_mode`` (``"rgb_array"`` or ``"human"``);
    ``infos`` (``"dict"``, default, or ``"numeric"``); any
    Scenario field (``track``, ``mesh_n``, ``wake``, ``collision``, ...) as a keyword.

    ## Version history

    * v0: first version.
    """

    metadata = {
        "name": "f1_marl_racing_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Scenario = "default",
        *,
        action_mode: str | Mapping[str, str] = "normalized",
        laps: int = 1,
        reward: str = "time",
        track_limits: str = "terminate",
        collisions: str = "terminate",
        max_steps: int | None = None,
        sectors: int = 3,
        preview_m: tuple[float, ...] = DEFAULT_PREVIEW_M,
        penalties: Penalties | None = None,
        clip_actions: bool = False,
        tolerances: Tolerances | None = None,
        render_mode: str | None = None,
        infos: str = "dict",
        **scenario_overrides: Any,
    ) -> None:
        check_scenario_keywords(scenario_overrides)
        check_choice("infos", infos, INFO_LAYOUTS)
        if render_mode is not None:
            check_choice("render_mode", render_mode, tuple(self.metadata["render_modes"]))
        if not isinstance(sectors, int) or sectors < 1:
            raise EnvArgumentError(f"sectors must be an integer >= 1, got {sectors!r}")
        self.scenario = load_scenario(scenario, **scenario_overrides)
        self.model = build_model(
            self.scenario, laps=laps, walls=track_limits == "wall", tolerances=tolerances
        )
        self.rules = Rules.create(
            self.scenario, reward, track_limits, collisions, penalties, max_steps
        )
        self.layout = build_layout(self.model, preview_m)
        self.possible_agents = list(self.model.car_names)
        self.agents: list[str] = []
        self._index = {name: i for i, name in enumerate(self.possible_agents)}
        modes = _action_modes(action_mode, self.possible_agents)
        self.action_modes = modes
        self._normalized = tuple(modes[a] == "normalized" for a in self.possible_agents)
        self.observation_spaces = {a: observation_space(self.layout) for a in self.possible_agents}
        self.action_spaces = {
            a: action_space(modes[a], self.model.cars[i])
            for i, a in enumerate(self.possible_agents)
        }
        self.reward_mode = self.rules.reward
        self.track_limits = self.rules.track_limits
        self.collisions = self.rules.collisions
        self.max_steps = self.rules.max_steps
        self.penalties = self.rules.penalties
        self.clip_actions = bool(clip_actions)
        self.render_mode = render_mode
        self._v_start = start_speeds(self.scenario)
        self._sector_cross = _sector_crossings(self.model.s, sectors)
        self._rng = np.random.default_rng()
        self._renderer: Any = None
        self._race: RaceState | None = None
        self.info_layout = infos
        self.numeric_infos = NumericInfos(
            tuple(self.possible_agents), laps, sectors, self.model.override_cars is not None
        )

    # --- PettingZoo API ---------------------------------------------------------------
    def observation_space(self, agent: str):
        """The observation space of ``agent`` (the same object every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str):
        """The action space of ``agent`` (the same object every call)."""
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start a new race; returns ``(observations, infos)``. ``seed`` reseeds the
        env's generator; ``options["start"]`` fixes start values (class docstring)."""
        seed = check_seed(seed)
        fixed = check_reset_options(options, self.possible_agents)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        start = self._draw_start(fixed)
        m = self.model
        self._race = scalar.initial_state(m, **start)
        self._wake = scalar.wake(m, self._race)
        self._E_b_target = tuple(start["E_b"][i] + m.cars[i].dE_b_target for i in range(m.n_cars))
        self._lap_start = list(start["t"])
        self._sector_start = list(start["t"])
        self._lap_times: list[list[float]] = [[] for _ in range(m.n_cars)]
        self._sector_times: list[list[float]] = [[] for _ in range(m.n_cars)]
        self._steps = 0
        self._history = [deque(maxlen=_HISTORY) for _ in range(m.n_cars)]
        if self.render_mode is not None:
            self._record_history()
        self.agents = list(self.possible_agents)
        self._override = [False] * m.n_cars  # override mode granted (2026 rules)
        obs = observe_race(m, self.layout, self._race, self._wake, self._E_b_target, self._override)
        infos = {}
        for a in self.agents:
            i = self._index[a]
            infos[a] = self._info(i, None, self._wake[i], retired=None, finished=False)
        if self.render_mode == "human":
            self.render()
        return {a: obs[self._index[a]] for a in self.agents}, infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Advance every racing car by one mesh interval; returns ``(observations,
        rewards, terminations, truncations, infos)`` of the cars racing before it."""
        if self._race is None or not self.agents:
            raise ResetNeededError(
                "the race is over (or was never started): call reset() before step()"
            )
        self._check_agents(actions)
        m = self.model
        race = self._race
        gamma = m.lists.curvature[race.node]
        controls: list[Control | None] = [None] * m.n_cars
        for a in self.agents:
            i = self._index[a]
            values = check_action(a, actions[a], self.action_modes[a], self.clip_actions)
            if self._normalized[i]:
                controls[i] = controls_from_normalized(
                    race.cars[i], *values, self._wake[i][1], gamma, m.cars[i], MATHX
                )
            else:
                controls[i] = Control(*values)
        racing_before = [self._index[a] for a in self.agents]
        interval = race.node
        race, report = scalar.step(
            m,
            race,
            controls,
            wake_now=self._wake,
            k2es_follows=self._normalized,
            override=self._override if m.override_cars is not None else None,
        )
        if m.override_cars is not None and race.node in m.detection_nodes:
            flags = override_at_detection(
                m,
                np.array([self._override]),
                np.array([race.node]),
                np.array([[x.t for x in race.cars]]),
                np.array([race.active]),
            )
            self._override = [bool(f) for f in flags[0]]
        self._steps += 1
        retired = self._retirements(report)
        if any(r is not None for r in retired):
            race = scalar.retire(race, [r is not None for r in retired])
        self._race = race
        rewards = self._rewards(race, report, retired, racing_before)
        for i in racing_before:
            self._time_sectors(i, interval, report)
        truncate = self.max_steps is not None and self._steps >= self.max_steps
        self._wake = scalar.wake(m, race)
        if self.render_mode is not None:
            self._record_history()
        obs = observe_race(m, self.layout, race, self._wake, self._E_b_target, self._override)
        observations, terms, truncs, infos = {}, {}, {}, {}
        for i in racing_before:
            a = self.possible_agents[i]
            done = retired[i] is not None or report.finished
            observations[a] = obs[i]
            terms[a] = done
            truncs[a] = truncate and not done
            infos[a] = self._info(
                i,
                report.cars[i],
                (report.cars[i].c_x, report.cars[i].c_z),
                retired=retired[i],
                finished=report.finished and retired[i] is None,
            )
        self.agents = [a for a in self.agents if not (terms[a] or truncs[a])]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terms, truncs, infos

    def render(self) -> np.ndarray | None:
        """An RGB frame (``rgb_array``: (H, W, 3) uint8) or a window update (``human``)
        of the track, the cars with their recent lines and wakes, and a gap/energy panel."""
        if self.render_mode is None:
            raise ValueError("render() needs render_mode='rgb_array' or 'human' at creation")
        if self._race is None:
            raise ValueError("render() before reset()")
        if self._renderer is None:
            self._renderer = Renderer(
                self.model, self.scenario.track(), human=self.render_mode == "human"
            )
        return self._renderer.draw(self._frame())

    def close(self) -> None:
        """Close the render window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_renderer"] = None
        return state

    # --- internals ---------------------------------------------------------------------
    def _draw_start(self, fixed: Mapping[str, Mapping[str, float]]) -> dict[str, list[float]]:
        """The scenario's start draws with the values of ``fixed`` (checked options)
        put in, checked against the model's limits."""
        start = draw_starts(self.scenario, self.model, self._rng, 1, self._v_start)
        for agent, values in fixed.items():
            for key, value in values.items():
                start[key][0, self._index[agent]] = value
        check_start(self.model, start, fixed)
        return {key: values[0].tolist() for key, values in start.items()}

    def _check_agents(self, actions: Mapping[str, Any]) -> None:
        if not isinstance(actions, Mapping):
            raise EnvArgumentError(
                f"actions must be a dict agent -> action, got {type(actions).__name__}"
            )
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self.agents]
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"no action for agent(s) {missing}")
            if extra:
                parts.append(f"action(s) for agent(s) {extra} that are not racing")
            raise EnvArgumentError("; ".join(parts) + f" (racing: {self.agents})")

    def _retirements(self, report) -> list[str | None]:
        out: list[str | None] = []
        for r in report.cars:
            if r is None or not (r.stalled or r.spun or r.off_track or r.collision):
                out.append(None)  # no event this step: nothing to rule on
                continue
            off, _, stopped = self.rules.retirements(r.stalled, r.spun, r.off_track, r.collision)
            out.append(retire_reason(r.stalled, r.spun, off, MATHX) if stopped else None)
        return out

    def _rewards(self, race: RaceState, report, retired, racing: list[int]) -> dict[str, float]:
        m = self.model
        s = m.lists.s[race.node]
        competitive = self.rules.reward == "competitive"
        rewards = {}
        for i in racing:
            r = report.cars[i]
            others = sum(report.cars[j].dt for j in racing if j != i) if competitive else 0.0
            reward = self.rules.reward_of(
                m,
                r.dt,
                others,
                len(racing) - 1,
                retired[i] is not None,
                r.wall,
                r.collision,
                report.line,
                race.cars[i].E_b,
                self._E_b_target[i],
                race.lap,
                s,
                MATHX,
            )
            rewards[self.possible_agents[i]] = float(reward)
        return rewards

    def _time_sectors(self, i: int, k: int, report) -> None:
        """Sector and lap times of car ``i`` crossed on interval ``k`` of this step."""
        t_now = self._race.cars[i].t
        t_before = t_now - report.cars[i].dt
        for frac in self._sector_cross.get(k, ()):
            t_cross = t_before + frac * report.cars[i].dt
            self._sector_times[i].append(t_cross - self._sector_start[i])
            self._sector_start[i] = t_cross
        if report.line:
            self._sector_times[i].append(t_now - self._sector_start[i])
            self._sector_start[i] = t_now
            self._lap_times[i].append(t_now - self._lap_start[i])
            self._lap_start[i] = t_now

    def _info(
        self, i: int, r, wake: tuple[float, float], *, retired: str | None, finished: bool
    ) -> dict[str, Any]:
        race = self._race
        x = race.cars[i]
        info = {
            "state": dict(zip(STATE_NAMES, x, strict=True)),
            "s": self.model.lists.s[race.node],
            "node": race.node,
            "lap": race.lap,
            "wake": {"C_x": wake[0], "C_z": wake[1]},
            "retired": retired,
            "finished": finished,
            "lap_times": tuple(self._lap_times[i]),
            "sector_times": tuple(self._sector_times[i]),
            "gaps": {
                self.possible_agents[j]: (x.t - xj.t, x.y - xj.y)
                for j, xj in enumerate(race.cars)
                if j != i and race.active[j]
            },
            "observed": {
                self.possible_agents[j]: {"v": xj.v, "phi": xj.phi}
                for j, xj in enumerate(race.cars)
                if j != i and race.active[j]
            },
        }
        if self.model.override_cars is not None:
            info["override"] = self._override[i]
        if r is None:
            info.update(
                controls={},
                projections={},
                infeasible=False,
                off_track=False,
                wall=False,
                collision=False,
                stalled=False,
                spun=False,
            )
        else:
            info.update(
                controls=dict(zip(CONTROL_NAMES, r.controls, strict=True)),
                projections=r.projections,
                infeasible=r.infeasible,
                off_track=r.off_track,
                wall=r.wall,
                collision=r.collision,
                stalled=r.stalled,
                spun=r.spun,
            )
        return info if self.info_layout == "dict" else self.numeric_infos.flatten(info)

    def _record_history(self) -> None:
        race = self._race
        s_race = race.lap * self.model.length + self.model.lists.s[race.node]
        for i, x in enumerate(race.cars):
            if race.active[i] or not self._history[i]:
                self._history[i].append((s_race, x.y, x.t))

    def _frame(self) -> dict[str, Any]:
        race = self._race
        return {
            "history": [list(h) for h in self._history],
            "cars": race.cars,
            "active": race.active,
            "names": self.possible_agents,
            "wake": self._wake,
            "lap": race.lap,
            "laps": self.model.laps,
            "s": self.model.lists.s[race.node],
            "E_b_target": self._E_b_target,
            "lap_times": [tuple(t) for t in self._lap_times],
        }


def _action_modes(mode: str | Mapping[str, str], agents: list[str]) -> dict[str, str]:
    if isinstance(mode, str):
        check_choice("action_mode", mode, ACTION_MODES)
        return dict.fromkeys(agents, mode)
    unknown = sorted(set(mode) - set(agents))
    if unknown:
        raise EnvArgumentError(f"action_mode names unknown agent(s) {unknown}; agents: {agents}")
    out = {}
    for a in agents:
        out[a] = mode.get(a, "normalized")
        check_choice(f"action_mode[{a!r}]", out[a], ACTION_MODES)
    return out


def _sector_crossings(s: np.ndarray, sectors: int) -> dict[int, tuple[float, ...]]:
    """Interval k -> fractions of it where a sector boundary (not the line) lies."""
    S = float(s[-1])
    out: dict[int, list[float]] = {}
    for m in range(1, sectors):
        b = m * S / sectors
        k = int(np.searchsorted(s, b, side="left")) - 1
        out.setdefault(k, []).append((b - s[k]) / (s[k + 1] - s[k]))
    return {k: tuple(sorted(v)) for k, v in out.items()}
