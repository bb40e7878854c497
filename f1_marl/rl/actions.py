"""The learner's action space, mapped onto the env's normalized actions.

``"env"``: the env's own four actions (throttle, mguk, brake, lateral). ``"pedal"``:
three actions (pedal, mguk, lateral) with one pedal axis, throttle for p > 0 and brake
for p < 0 (throttle = 2 max(p, 0) - 1, brake = 2 max(-p, 0) - 1). Why: the env maps
action 0 to half throttle *and* half brake, which is where a fresh Gaussian policy
starts, so it first crawls (a 98 s lap of a 41 s circuit, measured) and must learn to
move the brake's mean two standard deviations away before it can drive; on the pedal
axis 0 is coasting and full throttle never brakes.

``"line"``: three actions (pedal, mguk, target) with pedal and MGU-K as in ``"pedal"``
and the third a TARGET position across the car's usable width at its current node
(-1 the left limit y_min, +1 the right limit y_max, 0 midway: the centerline on a
symmetric track), which :class:`LineLaw` turns into the env's lateral action from the
car's own raw observation. Why: the env's lateral action steers relative to the
centerline's heading, so a wide line takes a long coordinated sequence of lateral
actions that a Gaussian policy rarely explores; a target position is one action held.
``"racing"``: three RESIDUAL actions around the scripted ``racingline`` driver
(:class:`f1_marl.drivers.policies.CenterlinePolicy` on the minimum-curvature line): a speed
residual r (the speed goal is v_ref (1 + ``RACING_SPEED_RANGE`` r) with v_ref that
driver's planned speed at the next node, reached by its longitudinal law: the
propulsive power that gets there in one step, split into fuel and brake),
the MGU-K as in ``"pedal"``, and an offset o from the reference line (the position
goal is y_ref + ``RACING_OFFSET_M`` o, within the limits), steered onto with the
line's own heading and curvature as feed-forward. Why: with the ``"line"`` map the
learner plateaued at a near-centerline lap (50.6 s on a 41.25 s circuit) because the
wide line is a coordinated swing of the target over ~100 m that the retirement
penalty makes costly to explore; at zero residual this map drives the racing line
(45.9 s, every lap finished), so exploration starts from a fast, safe lap.
The ``"line"`` and ``"racing"`` maps need the raw (un-normalized) observation of each
row: ``MappedActions``
keeps it, and :class:`f1_marl.rl.saved.LearnedPolicy` passes it at evaluation; both
call :func:`to_env_actions`, the one implementation.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnvWrapper

from f1_marl.drivers.policies import (
    CLOSE_GAP_S,
    CLOSE_SPEED,
    CLOSE_WIDTHS,
    RACING_LINE_MARGIN_M,
    CenterlinePolicy,
    line_feedback,
)
from f1_marl.env.spaces import DEFAULT_PREVIEW_M, OWN_FEATURES, ROOM_SCALE, T_GAP_SCALE, V_SCALE
from f1_marl.errors import F1MarlError
from f1_marl.physics import centerline_speed, external_power, mguk_mech_power
from f1_marl.physics.powertrain import fuel_and_brake_for, usable_gearbox_power
from f1_marl.rl.plan_map import PlanReference, plan_actions, plan_settings, plan_solutions
from f1_marl.sim.core import mguk_dc_from_normalized, normalized_from_fuel_and_brake

#: the maps :class:`LineLaw` drives (registered with ``law=True``: raw observations needed)
LAW_MAPS = ("line", "racing", "plan")
#: the ``"racing"`` map's residual ranges: speed goal v_ref (1 + 0.1 r), so that the
#: learner can exceed the plan's margins (grip 0.9, braking 0.7) or back off; position
#: goal y_ref + 2 m o, the reference's distance to the limits (its margin). Why 0.1:
#: per-step exploration noise on the speed goal is rectified where the brakes saturate
#: (a noisy goal above v cuts the braking, one below cannot add to it); at 0.1, with
#: residual noise N(0, 0.22) on all three actions (log_std_init -1.5) 16 of 16 pairs
#: finish, N(0, 0.37) 13 of 16 (scripts/check_racing_map.py, docs/benchmarks.md)
RACING_SPEED_RANGE = 0.1
RACING_OFFSET_M = 2.0

#: m, the line law's shortest spatial time constant L (saved with a model as
#: meta.json's line_lookahead_m). Why 20 m: with the learner's initial exploration
#: noise (target ~ N(0, 0.6) each step) on the centerline's speed profile, 16 of 16
#: laps finish at 20 m, 10 of 16 at 15 m and 3 of 16 at 10 m (the pedal map: 0 of 16).
LINE_LOOKAHEAD_M = 20.0


def racing_settings() -> dict[str, float]:
    """The ``"racing"`` map's constants, saved with a model (meta.json ``racing``)."""
    return {
        "speed_range": RACING_SPEED_RANGE,
        "offset_m": RACING_OFFSET_M,
        "margin_m": RACING_LINE_MARGIN_M,
    }


def check_racing_settings(saved: object, where: str) -> None:
    """Raise unless a model's saved ``"racing"`` constants are this version's (a model
    trained with other constants would be driven by another map)."""
    check_settings("racing", saved, where)


class ActionMapError(F1MarlError, ValueError):
    """An action map is unknown, or the ``"line"`` map lacks what it needs (raw
    observations, a preview at 0 m, one set of vehicle constants per row)."""


@dataclass(frozen=True)
class ActionMap:
    """One action map: ``size`` learner actions, turned into the env's normalized
    actions (n, 4) by ``convert(actions, obs, line)`` (actions clipped to [-1, 1];
    ``obs`` the rows' raw observations and ``line`` the :class:`LineLaw`, both given
    when ``law``), or with ``physical`` into the env's SI controls (n, 5: the env then
    built with ``learner_mode="physical"``, the policy's ``action_mode`` physical);
    ``settings()`` its constants saved with a model (meta.json under the map's name,
    checked on loading), None if it has none; ``doc`` its docs line."""

    name: str
    size: int
    convert: Callable[[np.ndarray, np.ndarray | None, LineLaw | None], np.ndarray]
    doc: str
    law: bool = False
    settings: Callable[[], dict[str, float]] | None = None
    physical: bool = False


#: the action maps by name (see the module docstring)
ACTION_MAPS: dict[str, ActionMap] = {}


def register_action_map(entry: ActionMap, *, replace: bool = False) -> ActionMap:
    """Add an action map: ``train.action_map``, model folders and training find it by
    its name from then on."""
    if entry.name in ACTION_MAPS and not replace:
        raise ActionMapError(f"action map {entry.name!r} is already registered (replace=True)")
    ACTION_MAPS[entry.name] = entry
    return entry


def action_map(mapping: str) -> ActionMap:
    """The registered map ``mapping`` (an ActionMapError naming the known ones if none)."""
    entry = ACTION_MAPS.get(mapping)
    if entry is None:
        raise ActionMapError(f"action map must be one of {tuple(ACTION_MAPS)}, got {mapping!r}")
    return entry


def action_size(mapping: str) -> int:
    """Number of learner actions of ``mapping``."""
    return action_map(mapping).size


def env_action_mode(mapping: str) -> str:
    """The env action mode ``mapping`` produces: ``"physical"`` or ``"normalized"``."""
    return "physical" if action_map(mapping).physical else "normalized"


def check_settings(mapping: str, saved: object, where: str) -> None:
    """Raise unless a model's saved constants of ``mapping`` (meta.json under its name)
    are this version's (a model trained with other constants would be driven by
    another map); nothing for a map without constants."""
    entry = action_map(mapping)
    if entry.settings is None:
        return
    now = entry.settings()
    if saved != now:
        raise ActionMapError(
            f"{where}: the model's {mapping!r} map constants {saved!r} differ from this "
            f"version's {now!r}"
        )


@dataclass(frozen=True)
class Reference:
    """The ``"racing"`` map's reference at the N mesh nodes, for one car's constants:
    the left limit of the car's centre ``y_min`` [m], the line's place above it
    ``y_left`` = y_ref - y_min [m], the usable
    width ``width`` = y_max - y_min [m], heading ``phi`` [rad], the line's curvature
    beyond the centerline's ``turn`` = kappa_ref - gamma and the centerline's ``gamma``
    [1/m], the planned speed ``v`` [m/s] (the scripted ``racingline`` driver's), and
    the car's width and least lateral gap [m] (for the driver's caution behind a car),
    the mesh steps ``ds`` [m] and slopes ``theta`` [rad] per interval, the car's
    ``params`` and its gearbox cap ``pg_peak`` [W] (the scripted driver's)."""

    y_min: np.ndarray
    y_left: np.ndarray
    width: np.ndarray
    phi: np.ndarray
    turn: np.ndarray
    gamma: np.ndarray
    v: np.ndarray
    w_car: float
    y_gap_min: float
    ds: np.ndarray
    theta: np.ndarray
    params: object
    pg_peak: float

    @classmethod
    def for_car(cls, scenario, car: str) -> Reference:
        """The reference of ``car`` in ``scenario`` (its scripted racing-line plan)."""
        driver = CenterlinePolicy(
            scenario, car, line="min-curvature", margin=RACING_LINE_MARGIN_M, offset=None
        )
        ref = driver.reference
        y_min, y_max = scenario.mesh().y_bounds(driver.params.w_car)
        return cls(
            y_min=np.asarray(y_min),
            y_left=np.asarray(ref.y - y_min),
            width=np.asarray(y_max - y_min),
            phi=np.asarray(ref.phi),
            turn=np.asarray(ref.kappa - ref.gamma),
            gamma=np.asarray(ref.gamma),
            v=np.asarray(driver.v_target),
            w_car=float(driver.params.w_car),
            y_gap_min=float(driver.params.y_gap_min),
            ds=np.asarray(scenario.mesh().ds, dtype=float),
            theta=np.asarray(scenario.mesh().slope, dtype=float),
            params=driver.params,
            pg_peak=usable_gearbox_power(driver.params),
        )


@dataclass(frozen=True)
class LineLaw:
    """The ``"line"`` map's feedback from a target position to the lateral action.

    With W = y_max - y_min the car's usable width at its node and q = y - y_min its
    place in it (both read from the observation's room to the limits at preview 0 m),
    the target T in [-1, 1] is the offset error e = (T + 1)/2 W - q [m] (positive:
    towards +y, the right). The law is the critically damped spatial feedback of
    :class:`f1_marl.drivers.policies.CenterlinePolicy` on top of the centerline's own lateral
    acceleration (the env adds v v_c gamma itself):
    a_fb = v^2 (e / L - 2 phi) / L [m/s^2], i.e. a heading rate that closes the heading
    onto phi_des = e / (2 L) over the preview distance L; lateral = a_fb / g clipped
    to [-1, 1], g = (1 - C_z) F_lat,max(v) / m the grip the env scales the lateral
    action by. L = max(``lookahead``, 3 ds) with ds the mesh step from the car's node
    (found from the observation's distance to the line) keeps the explicit step stable.

    ``phi_max``, ``m``, ``alpha0..2`` (the grip polynomial) per row, broadcast over
    the rows of a batch; ``room_index``: where the preview-0 triple starts; ``s_nodes``
    [m] the mesh nodes, ``lookahead_m`` [m] L per interval; ``reference`` the
    ``"racing"`` map's (None for ``"line"``).
    """

    room_index: int
    length_m: float
    s_nodes: np.ndarray
    lookahead_m: np.ndarray
    phi_max: np.ndarray
    m: np.ndarray
    alpha: np.ndarray  # (3, rows or 1): alpha0, alpha1, alpha2
    reference: Reference | None = None
    n_others: int = 1
    plan: PlanReference | None = None

    @classmethod
    def for_cars(
        cls,
        params: Sequence[object],
        n_cars: int,
        s_nodes: np.ndarray,
        preview_m: Sequence[float] = DEFAULT_PREVIEW_M,
        lookahead_m: float = LINE_LOOKAHEAD_M,
    ) -> LineLaw:
        """The law for rows driven by cars of vehicle ``params`` (one per row, or one
        for every row) in a scenario of ``n_cars`` cars on the mesh nodes ``s_nodes``
        [m] (0 .. the lap length), observation previews ``preview_m`` [m] (0 m must be
        one of them), shortest spatial time constant ``lookahead_m`` [m]."""
        preview = [float(d) for d in preview_m]
        if 0.0 not in preview:
            raise ActionMapError(
                f"the 'line' action map reads the room at preview 0 m; previews are {preview}"
            )
        room = len(OWN_FEATURES) + 4 * (n_cars - 1) + 3 * preview.index(0.0) + 1
        return cls(
            room_index=room,
            n_others=n_cars - 1,
            length_m=float(s_nodes[-1]),
            s_nodes=np.asarray(s_nodes, dtype=np.float64),
            lookahead_m=np.maximum(float(lookahead_m), 3.0 * np.diff(s_nodes)),
            phi_max=np.array([p.phi_max for p in params], dtype=np.float64),
            m=np.array([p.m for p in params], dtype=np.float64),
            alpha=np.array([[p.alpha0, p.alpha1, p.alpha2] for p in params]).T,
        )

    @classmethod
    def for_scenario(
        cls,
        scenario,
        learners: Sequence[str] | None = None,
        lookahead_m: float = LINE_LOOKAHEAD_M,
        mapping: str = "line",
        plan_folder: str | None = None,
    ) -> LineLaw:
        """The law of ``mapping`` (``"line"``, ``"racing"`` or ``"plan"``) for a batch
        whose rows cycle over ``learners`` (default: every car of ``scenario``) as in
        :class:`F1VecEnv`; one row set for cars that share their constants, so that a
        batch of any length works then (``"racing"`` and ``"plan"`` need that: one
        vehicle). ``"plan"``: the learners' solo plans, read from ``plan_folder`` (a
        model folder) where they are stored there, else solved or cached
        (:func:`f1_marl.rl.plan_map.plan_solutions`)."""
        if mapping not in LAW_MAPS:
            raise ActionMapError(f"no line law for the action map {mapping!r}")
        mesh = scenario.mesh()
        names = list(learners or scenario.car_names)
        params = [scenario.car(c).params for c in names]
        key = [(p.phi_max, p.m, p.alpha0, p.alpha1, p.alpha2) for p in params]
        if len(set(key)) == 1:
            params = params[:1]
        if mapping in ("racing", "plan") and any(p != params[0] for p in params):
            raise ActionMapError(
                f"the {mapping!r} action map needs learners of one vehicle: {names} differ"
            )
        law = cls.for_cars(
            params, len(scenario.car_names), np.asarray(mesh.s), lookahead_m=lookahead_m
        )
        if mapping == "racing":
            law = replace(law, reference=Reference.for_car(scenario, names[0]))
        if mapping == "plan":
            plans = plan_solutions(scenario, names, plan_folder)
            law = replace(law, plan=PlanReference.from_solutions(scenario, plans, names))
        return law

    def plan_actions(self, actions: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The ``"plan"`` map's physical controls (n, 5) for residuals ``actions``
        (n, 3) in [-1, 1] (speed, MGU-K, offset) and raw observations (n, size) of rows
        that cycle over the law's learners (:mod:`f1_marl.rl.plan_map`)."""
        plan = self.plan
        if plan is None:
            raise ActionMapError("the 'plan' action map needs a law with the cars' plans")
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[0] != actions.shape[0]:
            raise ActionMapError(
                f"the 'plan' action map needs one raw observation per action row: "
                f"{actions.shape[0]} actions, observations of shape {obs.shape}"
            )
        n_learners = len(plan.cars)
        if obs.shape[0] % n_learners:
            raise ActionMapError(
                f"{obs.shape[0]} rows do not cycle over the {n_learners} learners "
                f"{list(plan.cars)} of the 'plan' law"
            )
        s = self.length_m * (1.0 - obs[:, 7])  # the node's s: lap_to_go = (S - s) / S
        node = np.clip(np.searchsorted(self.s_nodes, s - 1e-3), 0, self.s_nodes.size - 1)
        rows = np.arange(obs.shape[0]) % n_learners
        return plan_actions(
            plan,
            actions,
            rows,
            node,
            v=obs[:, 0] * V_SCALE,
            y=plan.y_left[node] + obs[:, self.room_index + 1] * ROOM_SCALE,
            phi=obs[:, 2] * self.phi_max[0],
            c_z=obs[:, 10],
            **self._gaps(obs, plan.params.w_car),
        )

    def _gaps(self, obs: np.ndarray, w_car: float) -> dict[str, np.ndarray]:
        """Time gaps [s] and lateral gaps [m] (n, others) to the other cars from the
        observations, NaN for a car no longer racing."""
        base = len(OWN_FEATURES)
        cols = base + 4 * np.arange(self.n_others)
        racing = obs[:, cols + 3] > 0.5
        return {
            "t_gaps": np.where(racing, obs[:, cols] * T_GAP_SCALE, np.nan),
            "y_gaps": np.where(racing, obs[:, cols + 1] * w_car, np.nan),
        }

    def lateral(self, target: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """The env's lateral action (n,) for targets (n,) in [-1, 1] and raw
        observations (n, size) of the same rows (the ``"line"`` map)."""
        return self._steer(obs, target=target)[0]

    def racing(
        self, actions: np.ndarray, obs: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The ``"racing"`` map's normalized (throttle, brake, lateral) (n,) each for
        residuals ``actions`` (n, 3) in [-1, 1] (speed, MGU-K, offset) and raw
        observations (n, size): the scripted driver's longitudinal law (the propulsive
        power that reaches the speed goal at the next node, fuel above the engine's
        drag, brake below; at the learner's MGU-K power)."""
        if self.reference is None:
            raise ActionMapError("the 'racing' action map needs a law with its reference")
        lateral, node, v, a_lat, v_c = self._steer(obs, offset=actions[:, 2])
        ref = self.reference
        p = ref.params
        obs = np.asarray(obs, dtype=np.float64)
        plan = ref.v[np.minimum(node + 1, ref.v.size - 1)] * np.sqrt(1.0 - obs[:, 10])
        close = np.zeros(obs.shape[0], dtype=bool)
        for j in range(self.n_others):  # the scripted driver's caution behind a car
            t_gap, y_gap, racing = (obs[:, len(OWN_FEATURES) + 4 * j + i] for i in (0, 1, 3))
            close |= (racing > 0.5) & (t_gap > 0.0) & (t_gap * T_GAP_SCALE < CLOSE_GAP_S) & (
                np.abs(y_gap) * ref.w_car < CLOSE_WIDTHS * ref.y_gap_min
            )
        plan = np.where(close, CLOSE_SPEED * plan, plan)
        goal = plan * (1.0 + RACING_SPEED_RANGE * actions[:, 0])
        step = np.minimum(node, ref.ds.size - 1)
        P_k = mguk_mech_power(mguk_dc_from_normalized(actions[:, 1], p), p)
        P_p = external_power(v, a_lat, 0.0, ref.theta[step], p) + p.m * v * v_c * (
            goal - v
        ) / ref.ds[step]
        P_f, P_brk = fuel_and_brake_for(P_p, P_k, p, P_g_max=ref.pg_peak)
        throttle, brake = normalized_from_fuel_and_brake(P_f, P_brk, v, p)
        return throttle, brake, lateral

    def _steer(
        self, obs: np.ndarray, *, target: np.ndarray | None = None, offset: np.ndarray | None = None
    ) -> tuple[np.ndarray, ...]:
        """(lateral action, node, v, a_lat beyond v v_c gamma, v_c) of the rows: onto
        ``target`` across the width (``"line"``) or ``offset`` from the reference line
        (``"racing"``; for ``"line"`` v_c is v)."""
        obs = np.asarray(obs, dtype=np.float64)
        target = offset if target is None else target
        if obs.ndim != 2 or obs.shape[0] != target.shape[0]:
            raise ActionMapError(
                f"the 'line' action map needs one raw observation per action row: "
                f"{target.shape[0]} actions, observations of shape {obs.shape}"
            )
        rows = self.phi_max.size
        if rows > 1 and obs.shape[0] % rows:
            raise ActionMapError(
                f"{obs.shape[0]} rows do not cycle over the {rows} cars of the 'line' law"
            )
        reps = obs.shape[0] // rows
        phi_max, m = np.tile(self.phi_max, reps), np.tile(self.m, reps)
        a0, a1, a2 = (np.tile(a, reps) for a in self.alpha)
        v = obs[:, 0] * V_SCALE
        phi = obs[:, 2] * phi_max
        c_z = obs[:, 10]
        room_right = obs[:, self.room_index] * ROOM_SCALE
        room_left = obs[:, self.room_index + 1] * ROOM_SCALE
        s = self.length_m * (1.0 - obs[:, 7])  # the node's s: lap_to_go = (S - s) / S
        node = np.clip(np.searchsorted(self.s_nodes, s - 1e-3), 0, self.s_nodes.size - 1)
        L = self.lookahead_m[np.minimum(node, self.lookahead_m.size - 1)]
        grip = (1.0 - c_z) * ((a2 * v + a1) * v + a0) / m
        ref = self.reference
        if offset is None or ref is None:  # "line": a place across the width
            error = 0.5 * (target + 1.0) * (room_right + room_left) - room_left
            a_lat = line_feedback(v, error, phi, L)
            v_c = v
        else:  # "racing": beside the reference line, with its heading and curvature
            # the step's means, as the scripted driver (node and next node)
            nxt = np.minimum(node + 1, ref.y_left.size - 1)
            y_left = 0.5 * (ref.y_left[node] + ref.y_left[nxt])
            goal = np.clip(y_left + RACING_OFFSET_M * offset, 0.0, ref.width[node])
            y = ref.y_min[node] + room_left
            v_c = centerline_speed(v, y, phi, ref.gamma[node])
            phi_ref = 0.5 * (ref.phi[node] + ref.phi[nxt])
            turn = 0.5 * (ref.turn[node] + ref.turn[nxt])
            a_lat = v * v_c * turn + line_feedback(v, goal - room_left, phi - phi_ref, L)
        lateral = np.clip(a_lat / grip, -1.0, 1.0)
        return lateral, node, v, lateral * grip, v_c


def to_env_actions(
    actions: np.ndarray,
    mapping: str,
    obs: np.ndarray | None = None,
    line: LineLaw | None = None,
) -> np.ndarray:
    """The env's normalized actions (n, 4) for learner actions (n, action_size), or
    its SI controls (n, 5) for a ``physical`` map (``"plan"``); the maps with a law
    (``"line"``, ``"racing"``, ``"plan"``) also need the rows' raw observations ``obs``
    and the ``line`` law (:meth:`LineLaw.for_scenario` of that map)."""
    a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    entry = action_map(mapping)
    if entry.law and (obs is None or line is None):
        raise ActionMapError(f"the {mapping!r} action map needs the raw observations and its law")
    return entry.convert(a, obs, line)


def _pedal_axis(a: np.ndarray) -> np.ndarray:
    """(n, 4) with throttle, MGU-K and brake from the pedal axis a[:, 0] and a[:, 1]."""
    pedal = a[:, 0]
    out = np.empty((a.shape[0], 4))
    out[:, 0] = 2.0 * np.maximum(pedal, 0.0) - 1.0
    out[:, 1] = a[:, 1]
    out[:, 2] = 2.0 * np.maximum(-pedal, 0.0) - 1.0
    return out


def _env_map(a: np.ndarray, obs: np.ndarray | None, line: LineLaw | None) -> np.ndarray:
    return a


def _pedal_map(a: np.ndarray, obs: np.ndarray | None, line: LineLaw | None) -> np.ndarray:
    out = _pedal_axis(a)
    out[:, 3] = a[:, 2]
    return out


def _line_map(a: np.ndarray, obs: np.ndarray | None, line: LineLaw | None) -> np.ndarray:
    assert obs is not None and line is not None
    out = _pedal_axis(a)
    out[:, 3] = line.lateral(a[:, 2], obs)
    return out


def _racing_map(a: np.ndarray, obs: np.ndarray | None, line: LineLaw | None) -> np.ndarray:
    assert obs is not None and line is not None
    out = _pedal_axis(a)
    out[:, 0], out[:, 2], out[:, 3] = line.racing(a, obs)
    return out


def _plan_map(a: np.ndarray, obs: np.ndarray | None, line: LineLaw | None) -> np.ndarray:
    assert obs is not None and line is not None
    return line.plan_actions(a, obs)


for _entry in (
    ActionMap("env", 4, _env_map, "the env's own four actions (throttle, mguk, brake, lateral)"),
    ActionMap("pedal", 3, _pedal_map, "one pedal axis (throttle > 0, brake < 0), mguk, lateral"),
    ActionMap(
        "line", 3, _line_map, "pedal, mguk and a target position across the width", law=True
    ),
    ActionMap(
        "racing",
        3,
        _racing_map,
        "speed, mguk and offset residuals around the scripted racing line",
        law=True,
        settings=racing_settings,
    ),
    ActionMap(
        "plan",
        3,
        _plan_map,
        "speed, mguk and offset residuals around the car's optimal solo plan, tracked",
        law=True,
        settings=plan_settings,
        physical=True,
    ),
):
    register_action_map(_entry)


class MappedActions(VecEnvWrapper):
    """A VecEnv whose actions are ``mapping``'s (see the module docstring); it keeps
    the last raw observation of every row for the ``"line"`` map (wrap it inside
    VecNormalize, which would hand the law normalized ones)."""

    def __init__(self, venv, mapping: str, line: LineLaw | None = None) -> None:
        n = action_size(mapping)
        super().__init__(venv, action_space=spaces.Box(-1.0, 1.0, (n,), dtype=np.float32))
        self.mapping = mapping
        self.line = line
        self._obs: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(to_env_actions(actions, self.mapping, self._obs, self.line))

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self._obs = obs
        return obs, rewards, dones, infos
