"""The ``"plan"`` action map: bounded residuals around each car's optimal solo plan.

The reference of a learner car is its solo optimum in the scenario (the OCP solution
that the ``single`` spec replays, :func:`f1_marl.drivers.solutions.replayed_solution`,
solved once and cached; here for a car ``2 PLAN_EDGE_MARGIN_M`` wider, so that the plan
keeps that margin to the track limits). A tracker drives it in the env's physical
controls (``F1VecEnv(learner_mode="physical")``):

* **feed-forward**: the plan's own tyre force and brake of the interval at the car's
  node and its path curvature (as lateral acceleration at the car's speed), so that a
  car exactly on its plan replays the plan;
* **feedback**: the speed goal at the next node is reached by the force the deviation
  needs in the step (``m v_c dv / ds``, plus the change of the resistances with the
  speed); the line by state feedback on the simulator's own Euler step
  (:func:`lateral_feedback`); the friction ellipses are shared line first;
* **the wake**: where the car ahead takes grip away, the plan's corner speeds ahead are
  lowered to the grip left and braked for in time (:meth:`PlanReference.wake_speed_cap`).
  Why: with the plan's corner speeds a car 0.2-0.7 s behind another runs wide where it
  has less grip; a learner would first have to learn to brake earlier in every corner
  before it could learn anything about the other car.

The learner's three residuals in [-1, 1]: speed (goal v_plan (1 + ``PLAN_SPEED_RANGE``
r)), MGU-K (the plan's normalized MGU-K + ``PLAN_MGUK_RANGE`` r) and offset (a goal up
to ``PLAN_OFFSET_M`` beside the plan, :func:`offset_goal`); the positive speed residual
and the offset act only where the plan leaves grip and room to spare
(:func:`residual_freedom`). At zero residual one car alone laps as its plan does, a
pair finishes its races, and exploration noise keeps the cars on the track
(``tests/test_plan_map.py``); learning is about the interaction.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from f1_marl.drivers.solutions import replayed_solution
from f1_marl.errors import F1MarlError
from f1_marl.ocp.car_solver import resolve_start
from f1_marl.ocp.solution import Solution
from f1_marl.physics import centerline_speed, external_power, mguk_mech_power
from f1_marl.physics.aero import wake_factors
from f1_marl.physics.envelope import (
    acc_force_max,
    dec_force_max,
    envelope_cap,
    envelope_usage,
    lateral_grip,
    lateral_usage,
    split_longitudinal_force,
)
from f1_marl.physics.powertrain import (
    fuel_power_for,
    gearbox_power,
    mguk_dc_power,
    propulsive_power,
    pu_power,
    pu_power_from_gearbox,
    usable_gearbox_power,
)
from f1_marl.sim.core import mguk_dc_from_normalized

#: the residual ranges: speed goal v_plan (1 + 0.1 r) as the ``"racing"`` map's (the
#: learner may go faster than the plan where the tow allows); MGU-K +-0.5 of the
#: normalized range around the plan's (half the range: exploration noise on the full
#: range empties or fills the battery on a lap); offset +-2 m, room to overtake beside
#: the plan's line (a car is about 2 m wide)
PLAN_SPEED_RANGE = 0.1
PLAN_MGUK_RANGE = 0.5
PLAN_OFFSET_M = 2.0
#: m, how far ahead the wake's lower corner speeds are braked for (a braking zone of
#: an F1 car from 300 to 100 km/h is about 100-130 m long)
PLAN_PREVIEW_M = 200.0


#: m, the plan's distance to the track limits (solved for a car this much wider on each
#: side): the optimum touches the limits at corner exits, and a car with a little less
#: grip than the plan's (1 % in the wake 0.7 s behind) left the track there by
#: centimetres (compact track); position goals stay within the plan's limits
PLAN_EDGE_MARGIN_M = 0.03
#: the grip a car in the wake leaves unused where the wake lowers the plan's speed
#: (reached at c_z = 0.02): the feedback that holds the line needs some; at the grip
#: left exactly, the car behind drifted 3 cm off the plan's line through the compact
#: track's last corner and left the track at its exit
PLAN_WAKE_GRIP_MARGIN = 0.03
#: m, how near a track limit an offset goal may come (the plan itself may be nearer):
#: a goal that moves each step (exploration noise) is followed with an error of a few
#: centimetres, excursions of 10-15 cm under exploration noise (0.44 m on the goal);
#: goals up to the limit took 12 of 16 cars off, a band of 0.3 m 10 of 16 (compact)
PLAN_EDGE_BAND_M = 0.5
#: the closed-loop poles per mesh step of the lateral feedback (0: deadbeat, 1: none)
PLAN_LATERAL_POLE = 0.5
#: the ellipse use below which the positive speed and the offset residuals act in full:
#: they fade to 0 where the plan uses the whole ellipse (0.05 below it), and linearly
#: over the PLAN_FADE_M before such a stretch, so that a car faster than its plan or
#: beside it is back on it where the plan leaves no grip to spare. Why: at the friction
#: limit a speed 0.15 % above the plan's or a line 0.1 m beside it left the track in
#: the compact track's first corner (every race); a car 2 m beside its plan needs a
#: stretch, not a step, to rejoin it
PLAN_SPARE_GRIP = 0.05
PLAN_FADE_M = 200.0
#: m, how far ahead of such a stretch the fade ends: the line feedback lags by about
#: its preview (20 m), and a car that met its plan just as the plan met a track limit
#: (the first braking point) crossed the limit by 1-3 cm
PLAN_FADE_LEAD_M = 80.0
#: the share of the plan's braking a car in the wake plans to use into a corner whose
#: speed the wake lowers: the plan brakes at the friction limit, and a car below the
#: plan's speed there has less downforce and so less braking force than the plan used;
#: with the plan's full braking (1.0) the car behind 0.7 s lost its brakes to the
#: envelope and left the track in the first corner (compact track, default scenario)
PLAN_WAKE_BRAKING = 0.9


class PlanMapError(F1MarlError, ValueError):
    """The ``"plan"`` map cannot be built or applied (cars of different vehicles, a
    plan on another mesh, observations that do not fit)."""


def plan_settings() -> dict[str, float]:
    """The ``"plan"`` map's constants, saved with a model (meta.json ``plan``)."""
    return {
        "speed_range": PLAN_SPEED_RANGE,
        "mguk_range": PLAN_MGUK_RANGE,
        "offset_m": PLAN_OFFSET_M,
        "preview_m": PLAN_PREVIEW_M,
        "edge_margin_m": PLAN_EDGE_MARGIN_M,
        "wake_braking": PLAN_WAKE_BRAKING,
        "wake_grip_margin": PLAN_WAKE_GRIP_MARGIN,
        "spare_grip": PLAN_SPARE_GRIP,
        "fade_m": PLAN_FADE_M,
        "fade_lead_m": PLAN_FADE_LEAD_M,
        "lateral_pole": PLAN_LATERAL_POLE,
        "edge_band_m": PLAN_EDGE_BAND_M,
    }


def residual_freedom(use: np.ndarray, s: np.ndarray, edge: np.ndarray) -> np.ndarray:
    """Per interval, the weight in [0, 1] of the positive speed and the offset residuals
    for a plan whose ellipse use per interval is ``use`` on nodes ``s`` [m], at ``edge``
    [m] from the nearer track limit at each node: the plan's spare grip (1 - use) /
    PLAN_SPARE_GRIP or its spare room (edge / PLAN_EDGE_BAND_M - 1), the smaller,
    lowered ahead of each stretch with less by
    the distance to it, min over j >= k of spare_j + (s_j - s_k - PLAN_FADE_LEAD_M) /
    PLAN_FADE_M, through a smoothstep. The lap's last interval counts as one without
    spare grip: a lap's plan ends free, and it ended on a track limit (compact track),
    where a car carrying an offset, or a heading error of 0.002 rad, crossed it."""
    room = np.minimum(edge[:-1], edge[1:]) / PLAN_EDGE_BAND_M - 1.0
    spare = np.clip(np.minimum((1.0 - use) / PLAN_SPARE_GRIP, room), 0.0, 1.0)
    spare[-1] = 0.0
    s_k = np.asarray(s[:-1], dtype=np.float64)
    # min over j >= k of spare_j + s_j / D, from the end backwards
    ahead = np.minimum.accumulate((spare + s_k / PLAN_FADE_M)[::-1])[::-1]
    ramp = np.clip(ahead - (s_k + PLAN_FADE_LEAD_M) / PLAN_FADE_M, 0.0, 1.0)
    # smoothstep: the goal's slope fades too (a kink from a ramp to the plan made the
    # line feedback overshoot by slope x preview, 9 cm at the first braking point)
    return ramp * ramp * (3.0 - 2.0 * ramp)


def longitudinal_room(v: Any, a_lat: Any, c_z: Any, p: Any, *, braking: bool) -> Any:
    """Longitudinal tyre force [N] (magnitude) the friction ellipse of braking or of
    traction leaves at speed v [m/s] beside the lateral acceleration a_lat [m/s^2] in
    the wake c_z [-]."""
    free = np.maximum(envelope_cap(c_z, p) - lateral_usage(v, a_lat, p, c_z), 0.0)
    limit = dec_force_max(v, p, c_z) if braking else acc_force_max(v, p, c_z)
    return np.sqrt(free) * limit


def lateral_feedback(
    v: Any, v_c: Any, y: Any, gamma: Any, error: Any, heading_error: Any, ds: Any
) -> Any:
    """Lateral acceleration [m/s^2] (beyond the feed-forward) that brings a car at speed
    v [m/s] (v_c along the centerline), offset y [m] on an interval of curvature gamma
    [1/m] and length ds [m] onto a line ``error`` [m] to its right, heading
    ``heading_error`` [rad] relative to the line: state feedback on the simulator's own
    explicit Euler step in s (e' = -(1 - y gamma) dphi, dphi' = da / (v v_c)), both
    closed-loop poles at PLAN_LATERAL_POLE per step. Why not the scripted driver's
    continuous law: it is stable on the step only with a preview of 3 ds (41 m on the
    compact track's straights), and its errors decayed too slowly to be gone where the
    plan meets a track limit."""
    q = 1.0 - PLAN_LATERAL_POLE
    k_pos, k_head = q * q / (ds * ds), 2.0 * q / ds
    stretch = 1.0 - y * gamma
    return v * v_c / stretch * (k_pos * error - k_head * stretch * heading_error)


def offset_goal(
    y_plan: np.ndarray, offset: np.ndarray, y_min: np.ndarray, y_max: np.ndarray
) -> np.ndarray:
    """Position goal [m] ``offset`` [m] beside the plan's ``y_plan`` [m], saturating
    smoothly PLAN_EDGE_BAND_M inside the limits ``y_min``, ``y_max`` [m]: y_plan +
    R tanh(offset / R) with R the plan's room to that band on the offset's side (none
    where the plan is in the band). Why smooth: where the plan runs
    diagonally onto a limit, a clipped goal bends onto the limit in one node and the car,
    on the plan's heading, crossed the limit (compact track, offset 0.6 m)."""
    room = np.where(offset >= 0.0, y_max - y_plan, y_plan - y_min) - PLAN_EDGE_BAND_M
    room = np.maximum(room, 1e-3)
    return y_plan + room * np.tanh(offset / room)


def plan_file(folder: str | Path, car: str) -> Path:
    """Where a model folder stores the plan of ``car`` (its solo optimum)."""
    return Path(folder) / f"plan_{car}.npz"


def plan_scenario(scenario: Any) -> Any:
    """The scenario the plans are solved in: its common start's speed fixed (the race's,
    as the env starts it) and every car ``2 PLAN_EDGE_MARGIN_M`` wider, so that each
    plan keeps that margin to the track limits (a car alone is unaffected by its width
    otherwise: no wake, no collision)."""
    scenario = resolve_start(scenario)
    for car in scenario.car_names:
        scenario = scenario.with_car(
            car, w_car=scenario.car(car).params.w_car + 2.0 * PLAN_EDGE_MARGIN_M
        )
    return scenario


def plan_solutions(
    scenario: Any, cars: Sequence[str], folder: str | Path | None = None
) -> list[Solution]:
    """The plan of each of ``cars`` in ``scenario``: its solo optimum in
    :func:`plan_scenario`, read from the model folder ``folder`` where it is stored
    there (a model drives with the plan it was trained on, on any machine), else the
    ``single`` spec's (cached, or solved now)."""
    out = []
    widened = None
    for car in cars:
        stored = None if folder is None else plan_file(folder, car)
        if stored is not None and stored.is_file():
            out.append(Solution.load(stored))
            continue
        widened = widened or plan_scenario(scenario)
        out.append(replayed_solution("single", "", car, widened))
    return out


def save_plans(folder: str | Path, scenario: Any, cars: Sequence[str]) -> list[Path]:
    """Store the plans of ``cars`` in the model folder ``folder`` (each file written
    atomically; one already there is kept: a resumed run keeps its plan)."""
    written = []
    for car in cars:
        path = plan_file(folder, car)
        if not path.is_file():
            (plan,) = plan_solutions(scenario, [car])
            plan.save(path)  # atomic
        written.append(path)
    return written


@dataclass(frozen=True)
class PlanReference:
    """The plans of the learner cars, row j of each array the j-th learner's: speed
    ``v`` [m/s], offset ``y`` [m] and heading ``phi`` [rad] at the N nodes; per
    interval the plan's fuel, MGU-K and brake power ``P_f``, ``P_k``, ``P_brk`` [W], its
    lateral acceleration beyond the centerline's own per unit v v_c ``turn`` [1/m] (its
    path curvature), its normalized MGU-K ``mguk``, its lateral acceleration ``a_lat``
    [m/s^2] and longitudinal tyre forces ``F_acc`` >= 0, ``F_dec`` <= 0 [N] (the
    simulator's split of the net force) and its use of the friction ellipses ``use``
    [-] (the larger left-hand side, 1 at the limit), and the weight of the positive
    speed and the offset residuals ``freedom`` [-] (:func:`residual_freedom`).
    Shared: the cars' ``params``, their limits ``y_min``/``y_max`` [m]
    (N,), the mesh ``ds`` [m], curvature ``gamma`` [1/m], slope ``theta`` [rad] per
    interval, the car's own left limit ``y_left`` [m] (N,; what the observations' room
    is measured from), nodes ``s`` [m], the preview window in nodes ``window``, the
    gearbox cap ``pg_peak`` [W] and the learners' names ``cars``."""

    cars: tuple[str, ...]
    v: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    P_f: np.ndarray
    P_k: np.ndarray
    P_brk: np.ndarray
    turn: np.ndarray
    mguk: np.ndarray
    a_lat: np.ndarray
    F_acc: np.ndarray
    F_dec: np.ndarray
    use: np.ndarray
    freedom: np.ndarray
    params: Any
    y_min: np.ndarray
    y_max: np.ndarray
    y_left: np.ndarray
    ds: np.ndarray
    gamma: np.ndarray
    theta: np.ndarray
    s: np.ndarray
    window: int
    pg_peak: float

    @classmethod
    def from_solutions(
        cls, scenario: Any, plans: Sequence[Solution], cars: Sequence[str]
    ) -> PlanReference:
        """The reference of ``cars`` (one vehicle) from their solo solutions ``plans``
        (each on ``scenario``'s mesh)."""
        mesh = scenario.mesh()
        params = [scenario.car(c).params for c in cars]
        if any(p != params[0] for p in params):
            raise PlanMapError(
                f"the 'plan' action map needs learners of one vehicle: {list(cars)} differ"
            )
        p = params[0]
        gamma = np.asarray(mesh.curvature, dtype=np.float64)
        lim_lo, lim_hi = mesh.y_bounds(p.w_car + 2.0 * PLAN_EDGE_MARGIN_M)  # the plans' limits
        rows: dict[str, list[np.ndarray]] = {k: [] for k in (
            "v", "y", "phi", "P_f", "P_k", "P_brk", "turn", "mguk", "a_lat", "F_acc", "F_dec",
            "use", "freedom")}
        for car, plan in zip(cars, plans, strict=True):
            sol = plan.car(car)
            if sol.states.shape[1] != mesh.s.size:
                raise PlanMapError(
                    f"the plan of {car!r} has {sol.states.shape[1]} nodes, the scenario's "
                    f"mesh {mesh.s.size}: solve it on the scenario's mesh"
                )
            v, y, phi = (np.asarray(sol.state(k), dtype=np.float64) for k in ("v", "y", "phi"))
            a_lat = np.asarray(sol.control("a_lat"), dtype=np.float64)
            vk, yk, pk = v[:-1], y[:-1], phi[:-1]
            vv_c = vk * centerline_speed(vk, yk, pk, gamma)
            P_k = np.asarray(sol.control("P_k"), dtype=np.float64)
            P_kdc = mguk_dc_power(P_k, p)
            mguk = np.where(P_kdc >= 0.0, P_kdc / p.P_kdc_max, -P_kdc / p.P_kdc_min)
            rows["v"].append(v)
            rows["y"].append(y)
            rows["phi"].append(phi)
            rows["P_f"].append(np.asarray(sol.control("P_f"), dtype=np.float64))
            rows["P_k"].append(P_k)
            rows["P_brk"].append(np.asarray(sol.control("P_brk"), dtype=np.float64))
            rows["turn"].append(a_lat / vv_c - gamma)
            rows["mguk"].append(np.clip(mguk, -1.0, 1.0))
            F_acc, F_dec = split_longitudinal_force(
                propulsive_power(rows["P_f"][-1], P_k, rows["P_brk"][-1], p) / vk
            )
            rows["a_lat"].append(a_lat)
            rows["F_acc"].append(F_acc)
            rows["F_dec"].append(F_dec)
            rows["use"].append(np.maximum(*envelope_usage(vk, a_lat, F_acc, F_dec, p)))
            edge = np.minimum(y - lim_lo, lim_hi - y)
            rows["freedom"].append(residual_freedom(rows["use"][-1], mesh.s, edge))
        y_min, y_max = mesh.y_bounds(p.w_car + 2.0 * PLAN_EDGE_MARGIN_M)  # the plans' limits
        ds = np.asarray(mesh.ds, dtype=np.float64)
        return cls(
            cars=tuple(cars),
            **{k: np.stack(v) for k, v in rows.items()},
            params=p,
            y_min=np.asarray(y_min, dtype=np.float64),
            y_max=np.asarray(y_max, dtype=np.float64),
            y_left=np.asarray(mesh.y_bounds(p.w_car)[0], dtype=np.float64),
            ds=ds,
            gamma=gamma,
            theta=np.asarray(mesh.slope, dtype=np.float64),
            s=np.asarray(mesh.s, dtype=np.float64),
            window=max(1, int(np.ceil(PLAN_PREVIEW_M / max(float(ds.min()), 1e-3)))),
            pg_peak=usable_gearbox_power(p),
        )

    def wake_speed_cap(
        self,
        j: np.ndarray,
        k: np.ndarray,
        c_z: np.ndarray,
        t_gaps: np.ndarray,
        y_gaps: np.ndarray,
    ) -> np.ndarray:
        """Speed goal cap [m/s] at node k+1 of rows (learner j, node k) that feel the
        wake loss ``c_z`` now, at time gaps ``t_gaps`` [s] and lateral gaps ``y_gaps``
        [m] (n, others; NaN for a car not racing) to the other cars.

        The wake expected at each node of the preview is the larger of the loss felt
        now and the loss the same time gaps give at the plan's speed there (a distance
        wake grows as the speeds fall into a corner): the wake model's own
        :func:`~f1_marl.physics.aero.wake_factors`. Where the plan's forces no longer
        fit the friction ellipses in that wake (with a PLAN_WAKE_GRIP_MARGIN), the
        plan's speed is scaled by (fit / the plan's own fit in clean air)^(1/4) (forces
        ~ v^2, ellipses quadratic in them), and the cap at k+1 is the speed from which
        that speed is reached with the plan's own loss of kinetic energy on the way,
        scaled by the braking grip left. Rows with no car ahead and no wake felt get no cap
        (inf): the car ahead of a pair skips the preview (the curves are exactly 0 below
        their gate, so such a row would get none anyway; half the map's time)."""
        cap = np.full(k.shape, np.inf)
        behind = np.isfinite(t_gaps) & (t_gaps > 0.0)
        rows = np.flatnonzero((c_z > 0.0) | behind.any(axis=1))
        if rows.size:
            cap[rows] = self._wake_cap(j[rows], k[rows], c_z[rows], t_gaps[rows], y_gaps[rows])
        return cap

    def _wake_cap(
        self, j: np.ndarray, k: np.ndarray, c_z: np.ndarray, t_gaps: np.ndarray,
        y_gaps: np.ndarray,
    ) -> np.ndarray:
        """:meth:`wake_speed_cap` of rows that may feel a wake."""
        n_nodes = self.s.size
        ahead = np.minimum(k[:, None] + 1 + np.arange(self.window)[None, :], n_nodes - 2)
        v_ahead = self.v[j[:, None], ahead]
        p = self.params
        keep = np.ones_like(v_ahead)
        for o in range(t_gaps.shape[1]):
            behind = np.isfinite(t_gaps[:, o]) & (t_gaps[:, o] > 0.0)
            t = np.where(behind, t_gaps[:, o], 10.0)[:, None]
            y = np.where(behind, y_gaps[:, o], 0.0)[:, None]
            _, c_o = wake_factors(t, y, p, v=v_ahead)
            keep = keep * (1.0 - np.where(behind[:, None], c_o, 0.0))
        c = np.maximum(c_z[:, None], 1.0 - keep)  # combined as the env does: 1 - prod(1 - c)
        # the plan's forces at node j against the friction ellipses in the wake c: where
        # they no longer fit, forces that scale with v^2 fit at (cap / usage)^(1/4) v
        a = self.a_lat[j[:, None], ahead]
        use = np.maximum(*envelope_usage(
            v_ahead, a, self.F_acc[j[:, None], ahead], self.F_dec[j[:, None], ahead], p, c
        ))
        use = use / (1.0 - PLAN_WAKE_GRIP_MARGIN * np.minimum(c / 0.02, 1.0))
        # relative to the plan's own fit in clean air (1 there: the optimum sits on the
        # limit to IPOPT's tolerance, its use a little above 1 at some nodes)
        own = np.minimum(1.0, 1.0 / np.maximum(self.use[j[:, None], ahead], 1e-12))
        fit = np.minimum(1.0, envelope_cap(c, p) / np.maximum(use, 1e-12))
        factor = np.minimum(1.0, (fit / own) ** 0.25)
        k1 = np.minimum(k + 1, n_nodes - 1)
        v_next = self.v[j, k1]
        braking = PLAN_WAKE_BRAKING * dec_force_max(v_ahead, p, c) / dec_force_max(v_ahead, p)
        target = v_ahead * factor
        # v_next^2 - v_j^2: the plan's kinetic energy (x 2 / m) shed from k+1 to j
        allowed = target * target + braking * np.maximum(v_next[:, None] ** 2 - v_ahead**2, 0.0)
        near = (self.s[ahead] - self.s[k1][:, None]) <= PLAN_PREVIEW_M
        cap = np.min(np.where(near & (factor < 1.0), allowed, np.inf), axis=1)
        return np.sqrt(np.clip(cap, 0.25 * v_next * v_next, None))


def plan_actions(
    plan: PlanReference,
    residuals: np.ndarray,
    rows: np.ndarray,
    node: np.ndarray,
    v: np.ndarray,
    y: np.ndarray,
    phi: np.ndarray,
    c_z: np.ndarray,
    t_gaps: np.ndarray,
    y_gaps: np.ndarray,
) -> np.ndarray:
    """The env's physical controls (n, 5: P_f, P_k, P_brk, P_K2ES [W], a_lat [m/s^2])
    of the ``"plan"`` map for ``residuals`` (n, 3) in [-1, 1] of rows whose learner
    index is ``rows`` (n,), at mesh node ``node``, speed ``v`` [m/s], offset ``y`` [m],
    heading ``phi`` [rad], wake loss ``c_z`` [-], time and lateral gaps to the other
    cars ``t_gaps`` [s], ``y_gaps`` [m] (n, others; NaN where one is not racing; see
    the module docstring). Physical, not normalized: the normalized lateral action spans the
    grip around the centerline's own lateral acceleration, and where the line crosses a
    tight corner's centerline (11 of the compact track's 299 intervals at N = 300) the
    plan's lateral acceleration lies outside that span."""
    p = plan.params
    j, k = rows, np.minimum(node, plan.ds.size - 1)
    k1 = np.minimum(k + 1, plan.s.size - 1)
    gamma, ds = plan.gamma[k], plan.ds[k]
    v_p, y_p, phi_p = plan.v[j, k], plan.y[j, k], plan.phi[j, k]
    v_c = centerline_speed(v, y, phi, gamma)
    v_c_p = centerline_speed(v_p, y_p, phi_p, gamma)
    # the line: the plan's, or the offset goal beside it (lateral feed-forward: the
    # plan's path curvature at the car's speed; feedback onto the goal line)
    free = plan.freedom[j, k]
    k1s = np.minimum(k1, plan.ds.size - 1)
    off = PLAN_OFFSET_M * residuals[:, 2]
    y_p1 = plan.y[j, k1]
    goal = offset_goal(y_p, off * free, plan.y_min[k], plan.y_max[k])
    goal_next = offset_goal(y_p1, off * plan.freedom[j, k1s], plan.y_min[k1], plan.y_max[k1])
    # the goal line's heading: the plan's, turned by the difference of their slopes
    phi_ref = phi_p + (
        np.arctan((goal_next - goal) / (ds * (1.0 - goal * gamma)))
        - np.arctan((y_p1 - y_p) / (ds * (1.0 - y_p * gamma)))
    )
    grip = lateral_grip(v, c_z, p) / p.m
    a_ff = np.clip(v * v_c * (gamma + plan.turn[j, k]), -grip, grip)
    a_want = a_ff + lateral_feedback(v, v_c, y, gamma, goal - y, phi - phi_ref, ds)
    # the speed goal: positive residuals only where the plan leaves grip to spare (at
    # the friction limit any speed above the plan's leaves the line)
    r_v = residuals[:, 0]
    theta = plan.theta[k]
    v_goal = np.minimum(plan.v[j, k1], plan.wake_speed_cap(j, k, c_z, t_gaps, y_gaps)) * (
        1.0 + PLAN_SPEED_RANGE * np.where(r_v > 0.0, r_v * free, r_v)
    )
    # longitudinal: in forces (the friction ellipses' terms), the plan's net tyre force,
    # the change of the resistances with the speed and the force that reaches the goal
    # in the step
    mguk = np.clip(plan.mguk[j, k] + PLAN_MGUK_RANGE * residuals[:, 1], -1.0, 1.0)
    P_kdc = mguk_dc_from_normalized(mguk, p)
    P_k = mguk_mech_power(P_kdc, p)
    a_lat_p = v_p * v_c_p * (gamma + plan.turn[j, k])
    P_brk_p = plan.P_brk[j, k]
    F_long = (
        plan.F_acc[j, k] + plan.F_dec[j, k]
        + (external_power(v, a_ff, 0.0, theta, p) / v
           - external_power(v_p, a_lat_p, 0.0, theta, p) / v_p)
        + p.m * v_c * ((v_goal - plan.v[j, k1]) - (v - v_p)) / ds
    )
    # the friction ellipses: the line first (its lateral acceleration within the grip),
    # the longitudinal force within what it leaves. Why this order: where the plan uses
    # the whole ellipse (traction-limited exits, braking into corners) a line-first
    # law can still correct an error of centimetres, which a force-first law kept for
    # the rest of the lap (3 cm from the start, off the track where the plan ends the
    # lap on its limit)
    a_lat = np.clip(a_want, -grip, grip)
    F_long = np.clip(F_long, -longitudinal_room(v, a_lat, c_z, p, braking=True),
                     longitudinal_room(v, a_lat, c_z, p, braking=False))
    P_g = F_long * v + P_brk_p
    P_coast = gearbox_power(pu_power(0.0, P_k, p), p)
    drive = P_g >= P_coast
    P_u = pu_power_from_gearbox(np.minimum(np.where(drive, P_g, P_coast), plan.pg_peak), p)
    P_f = np.where(drive, np.clip(fuel_power_for(P_u, P_k, p), 0.0, p.P_f_max), 0.0)
    P_brk = np.minimum(np.where(drive, P_brk_p, P_brk_p + P_coast - P_g), p.P_brk_max)
    P_K2ES = np.minimum(P_kdc, 0.0)
    return np.stack([P_f, P_k, P_brk, P_K2ES, a_lat], axis=1)
