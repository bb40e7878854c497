"""The rules of the F1 environments, written once for the PettingZoo env (one race,
Python floats, ``MATHX``) and the batched VecEnv (arrays (n_envs, n_cars), ``NPX``):
the options both accept, the scenario keywords, the rewards and penalties, when a car
retires and why, the override mode granted at the detection points (2026), the draw of
the start states and their check against the model's limits, and the checks of the env
arguments (seed, reset options).
"""

from __future__ import annotations

import difflib
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from f1_marl.errors import EnvArgumentError
from f1_marl.ocp.car_solver import common_start_speed
from f1_marl.ocp.guess import quasi_steady_speed
from f1_marl.physics.deployment import override_granted
from f1_marl.physics.limits import StartRange, start_bounds
from f1_marl.scenario import Scenario
from f1_marl.sim import SimModel

REWARDS = ("time", "competitive")
TRACK_LIMITS = ("terminate", "wall", "ignore")
COLLISIONS = ("terminate", "penalize", "ignore")
#: Scenario fields the envs take as keywords (``track`` is an alias of ``track_name``).
SCENARIO_KEYS = ("track", "track_name", "mesh_n", "mesh_refinement", "wake", "collision", "start")
#: The start values of a car, in the order of the keyword arguments of the simulator's
#: ``initial_state``: time [s], speed [m/s], offset [m], heading [rad], battery [J].
START_KEYS = ("t", "v", "y", "phi", "E_b")
START_UNITS = {"t": "s", "v": "m/s", "y": "m", "phi": "rad", "E_b": "J"}
#: Keys of ``reset(options=...)``.
RESET_OPTIONS = ("start",)


@dataclass(frozen=True)
class Penalties:
    """Reward penalties, in seconds (the reward's unit), all >= 0."""

    retire_s: float = 10.0  # s, when a car stops racing before the finish ...
    retire_speed: float = 20.0  # m/s ... plus the rest of the race as if driven at this speed
    wall_s: float = 0.5  # s per step pushed back by a wall (track_limits="wall")
    collision_s: float = 1.0  # s per step inside a collision ellipse (collisions="penalize")
    battery_s_per_MJ: float = 5.0  # s per MJ the battery is short of its target at a line

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise EnvArgumentError(
                    f"penalty {f.name!r} must be a finite number >= 0, got {value!r}"
                )
        if self.retire_speed <= 0:
            raise EnvArgumentError("penalty 'retire_speed' must be > 0")


def check_choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    """A ValueError naming the argument unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise EnvArgumentError(f"{name} must be one of {list(allowed)}, got {value!r}")


def check_scenario_keywords(overrides: Mapping[str, Any]) -> None:
    """A TypeError naming the keywords that are neither env arguments nor scenario
    fields (:data:`SCENARIO_KEYS`)."""
    unknown = sorted(set(overrides) - set(SCENARIO_KEYS))
    if unknown:
        raise TypeError(
            f"unknown argument(s) {unknown}; scenario fields allowed as "
            f"keywords: {list(SCENARIO_KEYS)}"
        )


@dataclass(frozen=True)
class Rules:
    """How an env scores and ends a car's race: ``reward`` (:data:`REWARDS`),
    ``track_limits`` (:data:`TRACK_LIMITS`), ``collisions`` (:data:`COLLISIONS`;
    ``"ignore"`` where the scenario detects none), ``penalties``, ``max_steps``."""

    reward: str
    track_limits: str
    collisions: str
    penalties: Penalties
    max_steps: int | None

    @classmethod
    def create(
        cls,
        scenario: Scenario,
        reward: str,
        track_limits: str,
        collisions: str,
        penalties: Penalties | None,
        max_steps: int | None,
        *,
        track_limit_modes: tuple[str, ...] = TRACK_LIMITS,
    ) -> Rules:
        """The validated rules (errors name the argument and the accepted values)."""
        check_choice("reward", reward, REWARDS)
        check_choice("track_limits", track_limits, track_limit_modes)
        check_choice("collisions", collisions, COLLISIONS)
        if max_steps is not None and (
            isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1
        ):
            raise EnvArgumentError(f"max_steps must be None or an integer >= 1, got {max_steps!r}")
        return cls(
            reward=reward,
            track_limits=track_limits,
            collisions=collisions if scenario.collision else "ignore",
            penalties=penalties or Penalties(),
            max_steps=max_steps,
        )

    def retirements(self, stalled: Any, spun: Any, off_track: Any, collision: Any) -> tuple:
        """(``off``, ``hit``, ``stopped``) of a step's events (bools or arrays): the cars
        the rules take out of the race for leaving the track (``off``) or for a
        collision (``hit``), where those terminate, and ``stopped``: those and the cars
        that stalled or spun."""
        off = off_track & (self.track_limits == "terminate")
        hit = collision & (self.collisions == "terminate")
        return off, hit, stalled | spun | off | hit

    def reward_of(
        self,
        model: SimModel,
        dt: Any,
        others_dt: Any,
        n_others: Any,
        stopped: Any,
        wall: Any,
        collision: Any,
        line: Any,
        E_b: Any,
        E_b_target: Any,
        lap: Any,
        s: Any,
        ops: Any,
    ) -> Any:
        """The reward [s] of a racing car's step: -dt (``"competitive"``: plus the mean
        ``others_dt / n_others`` of the other racing cars' dt), minus the penalties: a
        car that stopped racing pays ``retire_s`` plus the rest of the race (from lap
        ``lap``, arc length ``s`` [m]) at ``retire_speed``; a step at a wall ``wall_s``;
        a collision (``"penalize"``) ``collision_s``; at a line (``line``) the battery's
        shortfall below ``E_b_target`` [J] at ``battery_s_per_MJ``."""
        pen = self.penalties
        reward = -dt
        if self.reward == "competitive":
            reward = reward + ops.where(n_others > 0, others_dt / ops.fmax(n_others, 1), 0.0)
        if ops.any(stopped):
            to_go = ops.fmax(model.laps * model.length - (lap * model.length + s), 0.0)
            reward = reward - stopped * (pen.retire_s + to_go / pen.retire_speed)
        reward = reward - pen.wall_s * wall
        if self.collisions == "penalize":
            reward = reward - pen.collision_s * collision
        if ops.any(line):
            short = ops.fmax(E_b_target - E_b, 0.0)
            reward = reward - line * (pen.battery_s_per_MJ * short / 1e6)
        return reward


RETIRE_REASONS = ("stalled", "spun", "off_track", "collision")
"""Every value of ``infos[agent]["retired"]`` but None, in :func:`retire_reason`'s order."""


def retire_reason(stalled: Any, spun: Any, off: Any, ops: Any) -> Any:
    """Why a stopped car's race ended (str, or an array of str): ``"stalled"``,
    ``"spun"``, ``"off_track"`` (``off`` of :meth:`Rules.retirements`), else
    ``"collision"`` (:data:`RETIRE_REASONS`)."""
    W = ops.where
    return W(stalled, "stalled", W(spun, "spun", W(off, "off_track", "collision")))


def start_speeds(scenario: Scenario) -> np.ndarray:
    """Start speed [m/s] of each car. A ``common`` start (the default for two or more
    cars): every car the same, the solver's (:func:`~f1_marl.ocp.car_solver.
    common_start_speed`: the first car's v_init, else its solo flying lap's start speed).
    Otherwise each car's v_init if > 0, else the quasi-steady speed of the solver's
    initial guess at s = 0."""
    if scenario.start == "common":
        return np.full(len(scenario.cars), common_start_speed(scenario))
    mesh = scenario.mesh()
    return np.array(
        [
            c.v_init
            if c.v_init > 0
            else quasi_steady_speed(mesh.s, mesh.curvature, mesh.slope, c.params)[0]
            for c in scenario.cars
        ],
        dtype=float,
    )


def draw_starts(
    scenario: Scenario, model: SimModel, rng: np.random.Generator, n: int, v_start: np.ndarray
) -> dict[str, np.ndarray]:
    """``n`` start states of every car, arrays (n, n_cars) under :data:`START_KEYS`: t,
    y and E_b drawn uniformly from the scenario's ``*_range`` where it gives one (car by
    car, in that order, from ``rng``; offsets kept within the track limits), else its
    t_init, y_init and E_b0; v from ``v_start`` [m/s], phi the scenario's phi_init."""
    return _start_columns(scenario, model, n, v_start, lambda b: rng.uniform(*b, size=n))


def start_extremes(scenario: Scenario, model: SimModel, v_start: np.ndarray) -> dict:
    """The two ends of every start range of :func:`draw_starts` (arrays (2, n_cars)):
    every draw lies between them, so checking them checks every draw."""
    return _start_columns(scenario, model, 2, v_start, lambda b: np.array(b, dtype=float))


def _start_columns(
    scenario: Scenario, model: SimModel, n: int, v_start: np.ndarray, pick: Any
) -> dict[str, np.ndarray]:
    cols: dict[str, list[np.ndarray]] = {"t": [], "y": [], "E_b": []}
    for i, c in enumerate(scenario.cars):
        for key, bounds, value in (
            ("t", c.t_init_range, c.t_init),
            ("y", c.y_init_range, c.y_init),
            ("E_b", c.E_b0_range, c.params.E_b0),
        ):
            cols[key].append(pick(bounds) if bounds is not None else np.full(n, float(value)))
        cols["y"][-1] = np.clip(cols["y"][-1], model.y_min[0, i], model.y_max[0, i])
    shape = (n, model.n_cars)
    out = {key: np.stack(cols[key], axis=1) for key in cols}
    out["v"] = np.array(np.broadcast_to(np.asarray(v_start, dtype=float), shape))
    phi = np.array([c.phi_init for c in scenario.cars], dtype=float)
    out["phi"] = np.array(np.broadcast_to(phi, shape))
    return {key: out[key] for key in START_KEYS}


def check_seed(seed: Any, where: str = "seed") -> int | None:
    """``seed`` as an int, or None; an :class:`~f1_marl.errors.EnvArgumentError` unless
    it is None or an integer >= 0 (numpy's generators take no other seed)."""
    if seed is None:
        return None
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise EnvArgumentError(
            f"{where} must be None or an integer >= 0, got {seed!r} ({type(seed).__name__})"
        )
    if seed < 0:
        raise EnvArgumentError(f"{where} must be None or an integer >= 0, got {seed!r}")
    return int(seed)


def check_reset_options(options: Any, agents: list[str]) -> dict[str, dict[str, float]]:
    """The fixed start values ``{agent: {key: value}}`` of ``reset(options=...)``, with
    an :class:`~f1_marl.errors.EnvArgumentError` naming what is wrong: options not a
    dict, a misspelt key (close to one of :data:`RESET_OPTIONS`; other unknown keys
    are ignored with a UserWarning), ``options["start"]`` not a dict of
    dicts, an unknown agent or start key (:data:`START_KEYS`), a value that is not a
    real number. Ranges are checked by :func:`check_start`."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise EnvArgumentError(
            f"options must be None or a dict with keys {list(RESET_OPTIONS)}, "
            f"got {type(options).__name__}"
        )
    for key in sorted(str(k) for k in set(options) - set(RESET_OPTIONS)):
        # PettingZoo's API test passes {"options": 1}: options are env-specific, so a
        # foreign key is ignored with a warning; a misspelt one of ours is an error.
        close = difflib.get_close_matches(key, RESET_OPTIONS, n=1, cutoff=0.6)
        message = f"unknown reset option {key!r}; accepted: {list(RESET_OPTIONS)}"
        if close:
            raise EnvArgumentError(f"{message} (did you mean {close[0]!r}?)")
        warnings.warn(f"{message}: ignored", UserWarning, stacklevel=3)
    start = options.get("start")
    if start is None:
        return {}
    if not isinstance(start, Mapping):
        raise EnvArgumentError(
            "options['start'] must be a dict agent -> {key: value} with keys in "
            f"{list(START_KEYS)}, got {type(start).__name__}"
        )
    strangers = sorted(str(a) for a in set(start) - set(agents))
    if strangers:
        raise EnvArgumentError(
            f"options['start'] names unknown agent(s) {strangers}; agents: {agents}"
        )
    out: dict[str, dict[str, float]] = {}
    for agent, given in start.items():
        where = f"options['start'][{agent!r}]"
        if not isinstance(given, Mapping):
            raise EnvArgumentError(
                f"{where} must be a dict key -> value with keys in {list(START_KEYS)}, "
                f"got {type(given).__name__}"
            )
        bad = sorted(str(k) for k in set(given) - set(START_KEYS))
        if bad:
            raise EnvArgumentError(f"{where} has unknown key(s) {bad}; known: {list(START_KEYS)}")
        out[agent] = {}
        for key, value in given.items():
            if isinstance(value, (bool, np.bool_)) or not isinstance(
                value, (int, float, np.integer, np.floating)
            ):
                raise EnvArgumentError(
                    f"{where}[{key!r}] must be a real number ({START_UNITS[key]}), got {value!r}"
                )
            out[agent][key] = float(value)
    return out


def check_start(
    model: SimModel,
    start: Mapping[str, np.ndarray],
    given: Mapping[str, Mapping[str, float]] | None = None,
) -> None:
    """An :class:`~f1_marl.errors.EnvArgumentError` naming the agent, the start key,
    the value and its range unless every start value (arrays (n, n_cars) under
    :data:`START_KEYS`) is finite and within the model's limits: those of
    :func:`~f1_marl.physics.limits.start_bounds`, and for y the car's track limits at
    s = 0. ``given``: the values that came from ``options["start"]`` (the others are
    the scenario's)."""
    given = given or {}
    for i, name in enumerate(model.car_names):
        ranges: dict[str, StartRange] = dict(start_bounds(model.vehicles[i]))
        ranges["y"] = StartRange(float(model.y_min[0, i]), float(model.y_max[0, i]))
        for key in START_KEYS:
            values = np.asarray(start[key], dtype=float)[:, i]
            ok = np.isfinite(values) & ranges[key].holds(values)
            if not ok.all():
                value = float(values[np.flatnonzero(~ok)[0]])
                why = {"y": " (the track limits of the car's centre at s = 0)"}.get(key, "")
                source = (
                    f"options['start'][{name!r}][{key!r}]"
                    if key in given.get(name, {})
                    else "the scenario's start"
                )
                raise EnvArgumentError(
                    f"start {key!r} of agent {name!r} is {value!r} {START_UNITS[key]} "
                    f"(from {source}): it must be finite and in "
                    f"{ranges[key].describe()}{why}"
                )


def override_at_detection(
    model: SimModel, flags: np.ndarray, node: np.ndarray, t: np.ndarray, active: np.ndarray
) -> np.ndarray:
    """The override flags ((n_envs, n_cars) bool) after a step that brought each race to
    mesh node ``node`` ((n_envs,)): where that node is a detection point, the rule's new
    verdict (:func:`~f1_marl.physics.deployment.override_granted` on the cars' times
    ``t`` [s] and ``active``), which holds until the next one; elsewhere ``flags``.
    Both envs call it (the PettingZoo env with n_envs = 1); only for a model with an
    override curve (``model.override_cars``)."""
    at = np.isin(node, model.detection_nodes)
    if not at.any():
        return flags
    granted = override_granted(t, active, model.override_eligible)
    return np.where(at[:, None], granted, flags)
