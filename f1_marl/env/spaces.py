"""Observation and action layouts of the F1 environments, and their encoders.

One layout serves the PettingZoo env (one race, floats) and the batched VecEnv (many
races, arrays); both encoders below build the same numbers (tested).

Observation of car i (float32), in this order:

====  ==========================================================  ===========
 idx  feature                                                     scale
====  ==========================================================  ===========
  0   speed v                                                     / 100 m/s
  1   position between the track limits, -1 left .. +1 right      -
  2   heading phi relative to the centerline                      / phi_max
  3   battery E_b                                                 / E_b_max
  4   battery above the target at the line, E_b - E_b,target      / E_b_max
  5   fuel budget left this lap, E_f,max - E_f                    / E_f,max
  6   K2ES budget left this lap, E_K2ES,max - E_K2ES              / E_K2ES,max *
  7   distance to the line this lap                               / S
  8   distance to the finish of the race                          / (laps S)
  9   wake drag reduction C_x felt now                            -
 10   wake downforce reduction C_z felt now                       -
====  ==========================================================  ===========

(* at least 1 J.) Then for each other car j (scenario order, i left out) 4 values:
time gap t_i - t_j [/ 1 s] (positive: i is behind), lateral gap y_i - y_j [/ w_car],
speed difference v_i - v_j [/ 10 m/s], racing flag (1, or 0 with the three gaps 0 once j stopped);
then for each preview distance d (default 0, 20, 50, 100, 150, 200, 300, 400 m) 3
values: the mesh curvature at s + d [x 100 m], the room to the right limit
y_max(s + d) - y [/ 10 m] and to the left limit y - y_min(s + d) [/ 10 m] (computed as
y_max/10 - y/10 and y/10 - y_min/10 from tables per node).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from f1_marl.errors import EnvArgumentError
from f1_marl.physics.limits import control_bounds
from f1_marl.sim import RaceState, SimModel, SimState, of_others

DEFAULT_PREVIEW_M: tuple[float, ...] = (0.0, 20.0, 50.0, 100.0, 150.0, 200.0, 300.0, 400.0)
V_SCALE = 100.0  # m/s
T_GAP_SCALE = 1.0  # s
DV_SCALE = 10.0  # m/s
CURVATURE_SCALE = 100.0  # m
ROOM_SCALE = 10.0  # m
#: Features appended to the observation of a scenario under the 2026 rules: the override
#: mode granted (1) or not (0), the aero mode of the interval ahead (1 straight, 0 corner).
RULES_2026_FEATURES: tuple[str, ...] = ("override", "straight_mode")
OWN_FEATURES: tuple[str, ...] = (
    "v",
    "y_in_limits",
    "phi",
    "E_b",
    "E_b_above_target",
    "fuel_left",
    "k2es_left",
    "lap_to_go",
    "race_to_go",
    "C_x",
    "C_z",
)
ACTION_MODES = ("normalized", "physical")
NORMALIZED_ACTIONS: tuple[str, ...] = ("throttle", "mguk", "brake", "lateral")
_ACTION_LIMIT = 1.0 + 1e-6  # normalized actions: [-1, 1] and float32 rounding
_REAL_KINDS = "fiu"  # numpy dtype kinds taken as actions: float, signed and unsigned int


@dataclass(frozen=True, eq=False)
class ObservationLayout:
    """Where each feature sits in a car's observation, and the preview tables.

    Tables: ``curvature`` (N, D) the mesh curvature [1/m] at s_k + d; ``y_min``,
    ``y_max`` (N, D, n_cars) the track limits [m] there (periodic over the lap).
    """

    names: tuple[str, ...]
    n_cars: int
    preview_m: tuple[float, ...]
    curvature: np.ndarray
    y_min: np.ndarray
    y_max: np.ndarray
    preview_base: np.ndarray  # (N, n_cars, 3 D): the preview features at y = 0
    preview_y: np.ndarray  # (3 D,): their change per metre of y
    #: 2026 rules only (a model with aero modes or an override curve): the features
    #: RULES_2026_FEATURES appended after the previews; () keeps the 2025 layout
    rules: tuple[str, ...] = ()
    straight_mode: np.ndarray | None = None  # (N, n_cars) 0/1: straight mode from node k

    @property
    def size(self) -> int:
        """Length of one car's observation."""
        return len(self.names)

    @property
    def own_size(self) -> int:
        """Number of own-state features."""
        return len(OWN_FEATURES)


def build_layout(
    model: SimModel, preview_m: Sequence[float] = DEFAULT_PREVIEW_M
) -> ObservationLayout:
    """The observation layout of ``model`` with previews at ``preview_m`` [m] ahead."""
    preview = tuple(float(d) for d in preview_m)
    if any(not math.isfinite(d) or d < 0 for d in preview):
        raise EnvArgumentError(f"preview distances must be finite and >= 0 m, got {preview_m!r}")
    S = model.length
    ahead = (model.s[:, None] + np.asarray(preview)[None, :]) % S  # (N, D)
    interval = np.clip(
        np.searchsorted(model.s, ahead, side="right") - 1, 0, model.steps_per_lap - 1
    )
    curvature = np.asarray(model.curvature)[interval]
    y_min = np.stack(
        [np.interp(ahead, model.s, model.y_min[:, i]) for i in range(model.n_cars)], -1
    )
    y_max = np.stack(
        [np.interp(ahead, model.s, model.y_max[:, i]) for i in range(model.n_cars)], -1
    )
    names = list(OWN_FEATURES)
    for j in range(model.n_cars - 1):
        names += [f"other{j}_{f}" for f in ("t_gap", "y_gap", "dv", "racing")]
    for d in preview:
        names += [f"ahead{d:g}_{f}" for f in ("curvature", "room_right", "room_left")]
    D = len(preview)
    base = np.empty((model.n_nodes, model.n_cars, D, 3))
    base[..., 0] = (curvature * CURVATURE_SCALE)[:, None, :]
    base[..., 1] = y_max.transpose(0, 2, 1) / ROOM_SCALE
    base[..., 2] = -y_min.transpose(0, 2, 1) / ROOM_SCALE
    slope = np.tile([0.0, -1.0 / ROOM_SCALE, 1.0 / ROOM_SCALE], D)
    rules, straight = (), None
    if model.aero_mask is not None or model.override_cars is not None:
        rules = RULES_2026_FEATURES
        names += list(rules)
        mask = (
            model.aero_mask
            if model.aero_mask is not None
            else np.zeros((model.steps_per_lap, model.n_cars))
        )
        straight = np.vstack([mask, mask[:1]])  # node N-1 is the line: node 0's interval
    return ObservationLayout(
        rules=rules,
        straight_mode=straight,
        names=tuple(names),
        n_cars=model.n_cars,
        preview_m=preview,
        curvature=curvature.astype(np.float64),
        y_min=y_min,
        y_max=y_max,
        preview_base=base.reshape(model.n_nodes, model.n_cars, 3 * D),
        preview_y=slope,
    )


def observation_space(layout: ObservationLayout) -> spaces.Box:
    """A car's observation space: [-1, 1] for the heading, [0, 1] for the wake and the
    racing flags, unbounded elsewhere (energies may pass their windows by the
    projection tolerance, offsets leave the track on the terminal step)."""
    low = np.full(layout.size, -np.inf, dtype=np.float32)
    high = np.full(layout.size, np.inf, dtype=np.float32)
    low[2], high[2] = -1.0, 1.0
    low[9:11], high[9:11] = 0.0, 1.0
    for j in range(layout.n_cars - 1):
        k = layout.own_size + 4 * j + 3
        low[k], high[k] = 0.0, 1.0
    if layout.rules:
        low[-len(layout.rules) :], high[-len(layout.rules) :] = 0.0, 1.0
    return spaces.Box(low, high, dtype=np.float32)


def action_space(mode: str, p: object) -> spaces.Box:
    """A car's action space: ``normalized`` Box(-1, 1, (4,)) float32 (throttle, mguk,
    brake, lateral), or ``physical`` (P_f, P_k, P_brk, P_K2ES [W], a_lat [m/s^2]) float64
    within the vehicle's bounds ``p``."""
    if mode == "normalized":
        return spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
    if mode == "physical":
        low, high = control_bounds(p)
        return spaces.Box(np.array(low), np.array(high), dtype=np.float64)
    raise EnvArgumentError(f"action mode must be one of {ACTION_MODES}, got {mode!r}")


def real_array(values: object, who: str) -> np.ndarray:
    """``values`` as a float64 array, or an :class:`~f1_marl.errors.EnvArgumentError`
    naming ``who``: only real numbers (float, int dtypes) are actions; complex values
    (numpy would drop the imaginary part with a warning), bools, strings, bytes and
    objects are refused. The one dtype check of every env view (ParallelEnv, AEC,
    SingleCarEnv through :func:`check_action`, and the VecEnv)."""
    try:
        raw = np.asarray(values)
    except (TypeError, ValueError):
        raise EnvArgumentError(f"{who} is not numeric: {_short(values)}") from None
    kind = raw.dtype.kind
    if kind not in _REAL_KINDS:
        what = "complex (only real numbers are actions)" if kind == "c" else "not numeric"
        raise EnvArgumentError(f"{who} is {what}, dtype {raw.dtype}: {_short(values)}")
    return raw.astype(np.float64, copy=False)


def _short(value: object, limit: int = 200) -> str:
    """``repr(value)``, cut to ``limit`` characters (a batch of actions can be large)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def check_action(agent: str, action: object, mode: str, clip: bool = False) -> list[float]:
    """The action of ``agent`` as floats, or a ValueError naming the agent and the
    problem: not numeric, wrong shape, not finite, or (normalized mode, unless
    ``clip``) outside [-1, 1] beyond float32 rounding."""
    size = 4 if mode == "normalized" else 5
    if isinstance(action, np.ndarray) and action.shape == (size,) and action.dtype.kind == "f":
        out = action.tolist()
    else:
        values = real_array(action, f"action of agent {agent!r}")
        if values.shape != (size,):
            raise EnvArgumentError(
                f"action of agent {agent!r} must have shape ({size},) in {mode} "
                f"mode, got shape {values.shape}"
            )
        out = values.tolist()
    for a in out:
        if not -math.inf < a < math.inf:
            raise EnvArgumentError(f"action of agent {agent!r} is not finite: {out}")
    if mode == "normalized":
        if clip:
            return [min(max(a, -1.0), 1.0) for a in out]
        for a in out:
            if not -_ACTION_LIMIT <= a <= _ACTION_LIMIT:
                bad = [
                    n
                    for n, v in zip(NORMALIZED_ACTIONS, out, strict=True)
                    if abs(v) > _ACTION_LIMIT
                ]
                raise EnvArgumentError(
                    f"action of agent {agent!r} is outside [-1, 1] in {bad}: {out}"
                )
    return out


def observe_batch(
    model: SimModel,
    layout: ObservationLayout,
    state: SimState,
    c_x: np.ndarray,
    c_z: np.ndarray,
    E_b_target: np.ndarray,
    override: np.ndarray | None = None,
) -> np.ndarray:
    """Observations (n_envs, n_cars, size) float32 of every car of every environment:
    ``c_x``, ``c_z`` the wake felt now, ``E_b_target`` [J] (n_envs, n_cars),
    ``override`` the cars' override flags (2026 rules; None: none granted)."""
    p = model.stacked
    k = state.node
    n_envs, n = state.v.shape
    y_lo, y_hi = model.y_min.take(k, axis=0), model.y_max.take(k, axis=0)
    s = model.s.take(k)[:, None]
    S = model.length
    own = [
        state.v / V_SCALE,
        2.0 * (state.y - y_lo) / (y_hi - y_lo) - 1.0,
        state.phi / p.phi_max,
        state.E_b / p.E_b_max,
        (state.E_b - E_b_target) / p.E_b_max,
        (p.E_f_max - state.E_f) / p.E_f_max,
        (p.E_K2ES_max - state.E_K2ES) / p.E_K2ES_scale,
        np.broadcast_to((S - s) / S, (n_envs, n)),
        np.broadcast_to(
            ((model.laps - state.lap[:, None]) * S - s) / (model.laps * S), (n_envs, n)
        ),
        c_x,
        c_z,
    ]
    parts = [np.stack(own, axis=-1)]
    if n > 1:
        racing = of_others(model, state.active)
        w_car = p.w_car if not isinstance(p.w_car, np.ndarray) else p.w_car[:, None]
        rel = (
            np.stack(
                [
                    (state.t[:, :, None] - of_others(model, state.t)) / T_GAP_SCALE,
                    (state.y[:, :, None] - of_others(model, state.y)) / w_car,
                    (state.v[:, :, None] - of_others(model, state.v)) / DV_SCALE,
                    np.ones(racing.shape),
                ],
                axis=-1,
            )
            * racing[..., None]
        )
        parts.append(rel.reshape(n_envs, n, 4 * (n - 1)))
    parts.append(layout.preview_base.take(k, axis=0) + state.y[:, :, None] * layout.preview_y)
    if layout.rules:
        granted = np.zeros((n_envs, n)) if override is None else override.astype(float)
        parts.append(np.stack([granted, layout.straight_mode.take(k, axis=0)], -1))
    return np.concatenate(parts, axis=-1).astype(np.float32)


def observe_race(
    model: SimModel,
    layout: ObservationLayout,
    state: RaceState,
    wake_now: Sequence[tuple[float, float]],
    E_b_target: Sequence[float],
    override: Sequence[bool] | None = None,
) -> list[np.ndarray]:
    """Observations (one float32 array per car) of one race: the scalar twin of
    :func:`observe_batch` (same numbers, built from floats); ``override`` the cars'
    override flags (2026 rules)."""
    k = state.node
    S = model.length
    s = model.lists.s[k]
    lap_to_go = (S - s) / S
    race_to_go = ((model.laps - state.lap) * S - s) / (model.laps * S)
    y_lo_row, y_hi_row = model.lists.y_min[k], model.lists.y_max[k]
    base = layout.preview_base[k]
    slope = layout.preview_y
    size = layout.size
    cars = state.cars
    n = model.n_cars
    out = []
    for i in range(n):
        p = model.cars[i]
        x = cars[i]
        y_lo, y_hi = y_lo_row[i], y_hi_row[i]
        c_x, c_z = wake_now[i]
        row = [
            x.v / V_SCALE,
            2.0 * (x.y - y_lo) / (y_hi - y_lo) - 1.0,
            x.phi / p.phi_max,
            x.E_b / p.E_b_max,
            (x.E_b - E_b_target[i]) / p.E_b_max,
            (p.E_f_max - x.E_f) / p.E_f_max,
            (p.E_K2ES_max - x.E_K2ES) / p.E_K2ES_scale,
            lap_to_go,
            race_to_go,
            c_x,
            c_z,
        ]
        for j in range(n):
            if j == i:
                continue
            if state.active[j]:
                xj = cars[j]
                row += [
                    (x.t - xj.t) / T_GAP_SCALE,
                    (x.y - xj.y) / p.w_car,
                    (x.v - xj.v) / DV_SCALE,
                    1.0,
                ]
            else:
                row += [0.0, 0.0, 0.0, 0.0]
        obs = np.empty(size, dtype=np.float32)
        obs[: len(row)] = row
        if layout.rules:
            obs[len(row) : -2] = base[i] + x.y * slope
            obs[-2] = 1.0 if override is not None and override[i] else 0.0
            obs[-1] = layout.straight_mode[k, i]
        else:
            obs[len(row) :] = base[i] + x.y * slope
        out.append(obs)
    return out
