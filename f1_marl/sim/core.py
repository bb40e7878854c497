"""One car's step, written once over an ``ops`` namespace: projection of the controls
onto the model's limits, the physics' explicit Euler step, and the guards after it.

Values are Python floats (``MATHX``, the scalar path of one environment) or numpy
arrays of a common shape (``NPX``, the batched path). ``NPX``/``MATHX`` are the physics'
``NP``/``MATH`` namespaces plus what the projection needs: ``where`` (elementwise
choice), ``any``, ``clip_tol`` (clip with a tolerance, reporting the violation), and
``subset`` (work on the elements that need it only: take them out, put the results
back; for floats the value is handed through).

Projection order (each step reported under its limit's name, see :data:`LIMITS`):

1. box bounds: 0 <= P_f <= P_f_max, 0 <= P_brk <= P_brk_max, a_lat_min <= a_lat <=
   a_lat_max, |P_k| <= P_k_abs_max, P_kdc_min <= P_kdc(P_k) <= P_kdc_max, and under
   the 2026 rules P_kdc <= deploy_cap(v), the smooth speed derating (the normalized
   action mguk = 1 asks for P_kdc_max; this lowers it, reported under ``P_kdc``);
2. energy at the next node: the fuel budget (E_f <= E_f_max, through P_f), the battery
   window (0 <= E_b <= E_b_max, through P_kdc) and the K2ES budget (E_K2ES <=
   E_K2ES_max: the harvest -P_kdc is limited to what is left);
3. the friction ellipses with the wake's downforce loss, natural force split: the
   lateral acceleration keeps priority (it is scaled onto the ellipse only when it
   alone exceeds it); the longitudinal force is then brought into the room left,
   traction by cutting fuel, then MGU-K deploy, then adding brake; braking by
   releasing the brake, then MGU-K harvest, then adding fuel (every lever within the
   limits of 1-2); should the levers run out, the lateral acceleration gives way;
4. P_K2ES in [P_kdc_min, min(0, P_kdc)] and within the K2ES budget (or set to
   min(0, P_kdc) where it follows the MGU-K, as in the normalized action mode).

A limit passed by no more than its tolerance (``tol_*`` of the car namespace, see
:class:`~f1_marl.sim.model.Tolerances`) is left alone, so a solver's solution sitting
on a bound passes unchanged. Where two limits cannot both hold (an empty battery with
the K2ES budget spent, say) the physical one wins and ``infeasible`` is set.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from f1_marl.physics import (
    MATH,
    NP,
    Control,
    State,
    acc_force_max,
    centerline_speed,
    dec_force_max,
    engine_power,
    envelope_cap,
    envelope_margins,
    euler_step,
    gearbox_power,
    internal_battery_power,
    lateral_grip,
    lateral_usage,
    mguk_dc_power,
    mguk_mech_power,
    propulsive_power,
    pu_power,
    split_longitudinal_force,
)
from f1_marl.physics.deployment import deploy_cap
from f1_marl.physics.limits import control_bounds
from f1_marl.physics.powertrain import (
    fuel_power_for,
    mguk_dc_power_for_internal,
    pu_power_from_gearbox,
)

#: Names of the reported limits and the unit of the reported violation.
LIMITS: dict[str, str] = {
    "P_f": "W",
    "P_brk": "W",
    "a_lat": "m/s^2",
    "P_k": "W",
    "P_kdc": "W",
    "P_K2ES": "W",
    "E_f_max": "J",
    "E_b": "J",
    "E_K2ES_max": "J",
    "envelope": "-",
}


# --- numpy helpers ------------------------------------------------------------------
def _np_clip_tol(x: Any, lo: Any, hi: Any, tol: Any) -> tuple[Any, Any]:
    if isinstance(x, np.ndarray) and not any(isinstance(b, np.ndarray) for b in (lo, hi, tol)):
        if x.max() - hi <= tol and lo - x.min() <= tol:  # the common case: nothing to do
            return x, 0.0
    over = x - hi
    under = lo - x
    bad_hi = over > tol
    bad_lo = under > tol
    if not (bad_hi | bad_lo).any():
        return x, 0.0
    new = np.where(bad_hi, hi, np.where(bad_lo, lo, x))
    return new, np.where(bad_hi, over, np.where(bad_lo, under, 0.0))


def _np_any(mask: Any) -> bool:
    return bool(mask.any()) if isinstance(mask, np.ndarray) else bool(mask)


class _Subset:
    """The elements of a batch where a mask holds: ``take`` them out of arrays (and
    parameter namespaces), ``put`` results back."""

    def __init__(self, mask: np.ndarray) -> None:
        self.idx = np.flatnonzero(mask)
        self.shape = mask.shape

    def take(self, *values: Any) -> list[Any]:
        out = []
        for v in values:
            if not isinstance(v, np.ndarray):
                out.append(v)
            elif v.shape == self.shape:
                out.append(v.take(self.idx))
            else:
                out.append(np.broadcast_to(v, self.shape).take(self.idx))
        return out

    def params(self, p: SimpleNamespace) -> SimpleNamespace:
        arrays = {k: v for k, v in vars(p).items() if isinstance(v, np.ndarray)}
        if not arrays:
            return p
        out = SimpleNamespace(**vars(p))
        for name, value in arrays.items():
            setattr(out, name, np.broadcast_to(value, self.shape).take(self.idx))
        return out

    def put(self, full: Any, part: Any) -> np.ndarray:
        if isinstance(full, np.ndarray) and full.shape == self.shape:
            out = full.copy()
        elif full == 0:  # the common case (no wake, no flag): zeros are the cheapest fill
            out = np.zeros(self.shape, dtype=np.result_type(full, part))
        else:
            out = np.full(self.shape, full, dtype=np.result_type(full, part))
        out.flat[self.idx] = part
        return out


class _Whole:
    """The float path's subset: the one value, handed through."""

    def take(self, *values: Any) -> list[Any]:
        return list(values)

    def params(self, p: SimpleNamespace) -> SimpleNamespace:
        return p

    def put(self, full: Any, part: Any) -> Any:
        return part


_WHOLE = _Whole()


# --- float helpers ------------------------------------------------------------------
def _math_clip_tol(x: float, lo: float, hi: float, tol: float) -> tuple[float, float]:
    over = x - hi
    if over > tol:
        return hi, over
    under = lo - x
    if under > tol:
        return lo, under
    return x, 0.0


def _math_where(cond: bool, a: Any, b: Any) -> Any:
    return a if cond else b


def _math_subset(mask: bool) -> _Whole:
    return _WHOLE


#: numpy arrays (any common shape) with the projection's helpers.
NPX = SimpleNamespace(**vars(NP))
NPX.__dict__.update(
    name="numpy-sim",
    where=np.where,
    any=_np_any,
    clip_tol=_np_clip_tol,
    subset=_Subset,
)
#: Python floats (one car) with the projection's helpers.
MATHX = SimpleNamespace(**vars(MATH))
MATHX.__dict__.update(
    name="math-sim",
    where=_math_where,
    any=bool,
    clip_tol=_math_clip_tol,
    subset=_math_subset,
)


class CarOutcome(NamedTuple):
    """What one step did to a car (or a batch): next state, applied controls, the
    violation of each limit before projection (units in :data:`LIMITS`; 0 where none,
    possibly a plain 0.0 for a whole batch), and the events of the step."""

    x: State  # state at the next node (guards applied)
    u: Control  # controls applied (projected)
    violations: dict[str, Any]
    infeasible: Any  # some limits could not all hold
    dt: Any  # s, time spent on the step
    off_track: Any  # centre beyond a track limit at the next node (before any wall)
    wall: Any  # pushed back onto the track limit (walls on)
    stalled: Any  # speed fell below v_min (clamped to v_min)
    spun: Any  # |phi| exceeded phi_max (clamped)


def kdc_for_internal_power(P_i: Any, p: Any, ops: Any) -> Any:
    """MGU-K electrical power P_kdc [W] that draws the internal battery power P_i [W]
    (the physics' inverse), with P_i below its branch's minimum -1/(4 a_b) mapped to
    that minimum."""
    return mguk_dc_power_for_internal(ops.fmax(P_i, p.pi_floor), p, ops)


def mguk_dc_from_normalized(mguk: Any, p: Any, ops: Any = NPX) -> Any:
    """The normalized MGU-K action's electrical power P_kdc [W]: mguk P_kdc_max when
    deploying (mguk >= 0), -mguk P_kdc_min when harvesting."""
    return ops.where(mguk >= 0.0, mguk * p.P_kdc_max, -mguk * p.P_kdc_min)


def brake_power_max(v: Any, p: Any, ops: Any = NPX) -> Any:
    """The brake power [W] of the normalized brake action 1 at speed v [m/s]:
    min(P_brk_max, v F_dec,max(v)), the tyres' full braking force."""
    return ops.fmin(p.P_brk_max, v * dec_force_max(v, p))


def normalized_from_fuel_and_brake(
    P_f: Any, P_brk: Any, v: Any, p: Any, ops: Any = NPX
) -> tuple[Any, Any]:
    """The normalized (throttle, brake) [-1, 1] that :func:`controls_from_normalized`
    maps onto fuel power P_f and brake power P_brk [W] at speed v [m/s] (clipped)."""
    throttle = ops.clamp(2.0 * P_f / p.P_f_max - 1.0, -1.0, 1.0)
    brake = ops.clamp(2.0 * P_brk / ops.fmax(brake_power_max(v, p, ops), 1e-9) - 1.0, -1.0, 1.0)
    return throttle, brake


def controls_from_normalized(
    x: State,
    throttle: Any,
    mguk: Any,
    brake: Any,
    lateral: Any,
    c_z: Any,
    gamma: Any,
    p: Any,
    ops: Any,
) -> Control:
    """Physical controls from normalized actions in [-1, 1] (the env's default mode) for
    a car in state ``x`` feeling the wake loss ``c_z`` [-] on an interval of curvature
    ``gamma`` [1/m].

    * throttle: P_f = (throttle + 1)/2 * P_f_max [W];
    * mguk: P_kdc = mguk * P_kdc_max (>= 0, deploy) or -mguk * P_kdc_min (< 0, harvest),
      P_k its mechanical power, P_K2ES = min(0, P_kdc);
    * brake: P_brk = (brake + 1)/2 * min(P_brk_max, v F_dec,max(v)) [W] (1: the tyres'
      full braking force at this speed);
    * lateral: a_lat = v v_c gamma + lateral * g [m/s^2] with g = (1 - C_z)
      F_lat,max(v) / m the lateral grip the wake leaves: 0 keeps the heading along the
      centerline, +-1 adds the full grip to the right/left; clipped to [-g, g] and to
      [a_lat_min, a_lat_max].
    """
    lo, hi = p.u_low, p.u_high
    P_kdc = mguk_dc_from_normalized(mguk, p, ops)
    v = x.v
    grip = lateral_grip(v, c_z, p) / p.m
    a_lat = v * centerline_speed(v, x.y, x.phi, gamma, ops) * gamma + lateral * grip
    return Control(
        P_f=(0.5 * p.P_f_max) * (throttle + 1.0),
        P_k=mguk_mech_power(P_kdc, p, ops),
        P_brk=0.5 * (brake + 1.0) * brake_power_max(v, p, ops),
        P_K2ES=ops.fmin(P_kdc, hi.P_K2ES),
        a_lat=ops.clamp(ops.clamp(a_lat, -grip, grip), lo.a_lat, hi.a_lat),
    )


def project_controls(
    x: State,
    u: Control,
    ds: Any,
    gamma: Any,
    c_z: Any,
    p: Any,
    ops: Any = NPX,
    k2es_follows: Any = False,
) -> tuple[Control, dict[str, Any], Any]:
    """Project the controls ``u`` of a car in state ``x`` onto the model's limits for the
    step of length ``ds`` [m] with curvature ``gamma`` [1/m], wake downforce loss
    ``c_z`` [-]. Returns the applied controls, the violation of every limit in
    :data:`LIMITS` and the ``infeasible`` flag (see module docstring).
    ``k2es_follows`` (bool or per-car bools) sets P_K2ES = min(0, P_kdc)."""
    W = ops.where
    viol: dict[str, Any] = {}
    infeasible: Any = False
    dt = ds / centerline_speed(x.v, x.y, x.phi, gamma, ops)  # s on this step
    kdc_lo_box, kdc_hi_box = p.kdc_lo_box, p.kdc_hi_box

    # 1: box bounds.
    lo, hi = p.u_low, p.u_high
    P_f, viol["P_f"] = ops.clip_tol(u.P_f, lo.P_f, hi.P_f, p.tol_P_f)
    P_brk, viol["P_brk"] = ops.clip_tol(u.P_brk, lo.P_brk, hi.P_brk, p.tol_P_brk)
    a_lat, viol["a_lat"] = ops.clip_tol(u.a_lat, lo.a_lat, hi.a_lat, p.tol_a_lat)
    P_k, viol["P_k"] = ops.clip_tol(u.P_k, lo.P_k, hi.P_k, p.tol_P_k)
    P_kdc, viol["P_kdc"] = ops.clip_tol(
        mguk_dc_power(P_k, p), p.P_kdc_min, p.P_kdc_max, p.tol_P_kdc
    )
    if ops.any(viol["P_kdc"]):
        P_k = W(viol["P_kdc"] > 0.0, mguk_mech_power(P_kdc, p, ops), P_k)
    if ops.any(p.derating):  # 2026: the deployment bound falls with the speed
        p = _derated(x.v, p, ops)
        kdc_hi_box = p.kdc_hi_box
        over = P_kdc - kdc_hi_box
        bad = over > p.tol_P_kdc
        if ops.any(bad):
            P_kdc = W(bad, kdc_hi_box, P_kdc)
            P_k = W(bad, mguk_mech_power(P_kdc, p, ops), P_k)
            viol["P_kdc"] = W(bad, over, viol["P_kdc"])

    # 2: energy at the next node.
    fuel_over = x.E_f + P_f * dt - p.E_f_max
    bad = fuel_over > p.tol_E_f
    viol["E_f_max"] = 0.0
    if ops.any(bad):
        P_f = W(bad, ops.fmax(p.E_f_max - x.E_f, 0.0) / dt, P_f)
        viol["E_f_max"] = W(bad, fuel_over, 0.0)
    E_b_next = x.E_b - internal_battery_power(P_k, p) * dt
    empty = -E_b_next
    full = E_b_next - p.E_b_max
    bad_e = empty > p.tol_E_b
    bad_f = full > p.tol_E_b
    viol["E_b"] = 0.0
    if ops.any(bad_e | bad_f):
        hi_b = kdc_for_internal_power(x.E_b / dt, p, ops)
        lo_b = kdc_for_internal_power((x.E_b - p.E_b_max) / dt, p, ops)
        target = W(bad_e, hi_b, lo_b)
        infeasible = (bad_e | bad_f) & ((target < kdc_lo_box) | (target > kdc_hi_box))
        P_kdc = W(bad_e | bad_f, ops.clamp(target, kdc_lo_box, kdc_hi_box), P_kdc)
        P_k = W(bad_e | bad_f, mguk_mech_power(P_kdc, p, ops), P_k)
        viol["E_b"] = W(bad_e, empty, W(bad_f, full, 0.0))
    k2es_over = x.E_K2ES - ops.fmin(P_kdc, 0.0) * dt - p.E_K2ES_max
    bad_k = k2es_over > p.tol_E_K2ES
    viol["E_K2ES_max"] = 0.0
    if ops.any(bad_k):
        k2_lo = ops.fmin((x.E_K2ES - p.E_K2ES_max) / dt, 0.0)
        cap = ops.fmin(kdc_hi_box, kdc_for_internal_power(x.E_b / dt, p, ops))
        infeasible = infeasible | (bad_k & (k2_lo > cap))
        P_kdc = W(bad_k, ops.fmax(ops.fmin(k2_lo, cap), kdc_lo_box), P_kdc)
        P_k = W(bad_k, mguk_mech_power(P_kdc, p, ops), P_k)
        viol["E_K2ES_max"] = W(bad_k, k2es_over, 0.0)

    # 3: friction ellipses with the wake's downforce loss.
    v = x.v
    F_acc, F_dec = split_longitudinal_force(propulsive_power(P_f, P_k, P_brk, p) / v, ops)
    g_acc, g_dec = envelope_margins(v, a_lat, F_acc, F_dec, c_z, p)
    excess = ops.fmax(g_acc, g_dec)
    need = excess > p.tol_envelope
    viol["envelope"] = 0.0
    if ops.any(need):
        viol["envelope"] = W(need, excess, 0.0)
        sub = ops.subset(need)
        p_sub = sub.params(p)
        values = sub.take(v, P_f, P_k, P_brk, a_lat, c_z, P_kdc, x.E_f, x.E_b, x.E_K2ES, dt)
        fitted = _fit_envelope(*values, p_sub, ops)
        P_f, P_k, P_brk, a_lat = (
            sub.put(full_value, part)
            for full_value, part in zip((P_f, P_k, P_brk, a_lat), fitted[:4], strict=True)
        )
        infeasible = infeasible | sub.put(False, fitted[4])
        P_kdc = sub.put(P_kdc, mguk_dc_power(fitted[1], p_sub))

    # 4: the K2ES counter.
    k2es_cap = ops.fmin(P_kdc, hi.P_K2ES)
    if k2es_follows is True:
        viol["P_K2ES"] = 0.0
        return Control(P_f, P_k, P_brk, k2es_cap, a_lat), viol, infeasible
    P_K2ES, viol["P_K2ES"] = ops.clip_tol(u.P_K2ES, lo.P_K2ES, k2es_cap, p.tol_P_kdc)
    k2es_over = x.E_K2ES - P_K2ES * dt - p.E_K2ES_max
    bad_k = k2es_over > p.tol_E_K2ES
    if k2es_follows is not False:  # per-car modes: the followers are set below
        bad_k = bad_k & ~np.asarray(k2es_follows)
    if ops.any(bad_k):
        k2_lo = ops.fmin((x.E_K2ES - p.E_K2ES_max) / dt, k2es_cap)
        infeasible = infeasible | (bad_k & ((x.E_K2ES - p.E_K2ES_max) / dt > k2es_cap))
        P_K2ES = W(bad_k, k2_lo, P_K2ES)
        viol["E_K2ES_max"] = viol["E_K2ES_max"] + W(bad_k, k2es_over, 0.0)
    if k2es_follows is not False:
        P_K2ES = W(k2es_follows, k2es_cap, P_K2ES)
        viol["P_K2ES"] = W(k2es_follows, 0.0, viol["P_K2ES"])
    return Control(P_f, P_k, P_brk, P_K2ES, a_lat), viol, infeasible


def _derated(v: Any, p: Any, ops: Any) -> SimpleNamespace:
    """A copy of the parameters ``p`` whose MGU-K box top ``kdc_hi_box`` [W] is lowered
    to the smooth speed derating :func:`~f1_marl.physics.deployment.deploy_cap` at
    speed v [m/s] (cars without the derating keep theirs)."""
    cap = ops.fmin(p.kdc_hi_box, deploy_cap(v, p, ops))
    if isinstance(p.derating, np.ndarray):  # a race of cars with and without it
        cap = np.where(p.derating > 0.0, cap, p.kdc_hi_box)
    out = SimpleNamespace(**vars(p))
    out.kdc_hi_box = cap
    return out


def _fit_envelope(
    v: Any,
    P_f: Any,
    P_k: Any,
    P_brk: Any,
    a_lat: Any,
    c_z: Any,
    P_kdc: Any,
    E_f: Any,
    E_b: Any,
    E_K2ES: Any,
    dt: Any,
    p: Any,
    ops: Any,
) -> tuple[Any, Any, Any, Any, Any]:
    """Bring (P_f, P_k, P_brk, a_lat) of cars outside their friction ellipses onto them
    (the levers of the module docstring, within the limits of steps 1-2). Returns them
    and the cars for which even the last lever did not suffice."""
    W = ops.where
    hi_u = control_bounds(p)[1]
    cap = envelope_cap(c_z, p)
    lat = lateral_usage(v, a_lat, p, c_z)
    shrink = lat > cap
    a_lat = W(shrink, a_lat * ops.sqrt(cap / ops.fmax(lat, 1e-300)), a_lat)
    lat = W(shrink, cap, lat)
    room = ops.sqrt(ops.fmax(cap - lat, 0.0))
    F_long = propulsive_power(P_f, P_k, P_brk, p) / v
    F_hi = room * acc_force_max(v, p, c_z)
    F_lo = -room * dec_force_max(v, p, c_z)
    too_high = F_long > F_hi
    too_low = F_long < F_lo
    stuck: Any = False

    if ops.any(too_high):  # traction: cut fuel, then MGU-K deploy, then add brake
        P_hi = v * F_hi
        P_u_need = pu_power_from_gearbox(ops.fmin(P_hi + P_brk, p.pg_peak), p, ops)
        P_f_need = fuel_power_for(P_u_need, P_k, p)
        P_f = W(too_high, ops.fmax(P_f_need, 0.0), P_f)
        rest = too_high & (P_f_need < 0.0)
        if ops.any(rest):
            P_k_lo = _mguk_range(P_kdc, E_b, E_K2ES, dt, p, ops)[0]
            floor_k = ops.fmin(P_k, ops.fmax(P_k_lo, 0.0))
            P_k_need = P_u_need - engine_power(0.0, p)
            P_k = W(rest, ops.fmax(P_k_need, floor_k), P_k)
            rest = rest & (P_k_need < floor_k)
            P_brk_need = gearbox_power(pu_power(P_f, P_k, p), p) - P_hi
            P_brk = W(rest, ops.fmin(P_brk_need, hi_u.P_brk), P_brk)
            stuck = rest & (P_brk_need > hi_u.P_brk)

    if ops.any(too_low):  # braking: release the brake, then MGU-K harvest, then add fuel
        P_lo = v * F_lo
        P_brk_need = gearbox_power(pu_power(P_f, P_k, p), p) - P_lo
        P_brk = W(too_low, ops.fmax(P_brk_need, 0.0), P_brk)
        rest = too_low & (P_brk_need < 0.0)
        if ops.any(rest):
            P_u_need = pu_power_from_gearbox(P_lo, p, ops)
            P_k_hi = _mguk_range(P_kdc, E_b, E_K2ES, dt, p, ops)[1]
            ceil_k = ops.fmax(P_k, ops.fmin(P_k_hi, 0.0))
            P_k_need = P_u_need - engine_power(P_f, p)
            P_k = W(rest, ops.fmin(P_k_need, ceil_k), P_k)
            rest = rest & (P_k_need > ceil_k)
            P_f_need = fuel_power_for(P_u_need, P_k, p)
            P_f_hi = ops.fmin(hi_u.P_f, ops.fmax(p.E_f_max - E_f, 0.0) / dt)
            P_f = W(rest, ops.fmin(P_f_need, P_f_hi), P_f)
            stuck = stuck | (rest & (P_f_need > P_f_hi))

    if ops.any(stuck):  # last resort: the lateral acceleration gives way
        F_long = propulsive_power(P_f, P_k, P_brk, p) / v
        F_max = W(F_long >= 0.0, acc_force_max(v, p, c_z), dec_force_max(v, p, c_z))
        long_use = (F_long / F_max) ** 2
        lat_room = ops.fmax(cap - long_use, 0.0)
        give = stuck & (lat > lat_room)
        a_lat = W(give, a_lat * ops.sqrt(lat_room / ops.fmax(lat, 1e-300)), a_lat)
        stuck = stuck & (long_use > cap + p.tol_envelope)
    return P_f, P_k, P_brk, a_lat, stuck


def _mguk_range(P_kdc: Any, E_b: Any, E_K2ES: Any, dt: Any, p: Any, ops: Any) -> tuple[Any, Any]:
    """Range (P_k_lo, P_k_hi) [W] of the MGU-K power that the box, the battery window
    and the K2ES budget allow on this step, widened to include the present P_kdc."""
    hi_b = kdc_for_internal_power(E_b / dt, p, ops)
    lo_b = kdc_for_internal_power((E_b - p.E_b_max) / dt, p, ops)
    k2_lo = ops.fmin((E_K2ES - p.E_K2ES_max) / dt, 0.0)
    kdc_lo = ops.fmin(ops.fmax(ops.fmax(p.kdc_lo_box, lo_b), k2_lo), P_kdc)
    kdc_hi = ops.fmax(ops.fmin(p.kdc_hi_box, hi_b), P_kdc)
    return mguk_mech_power(kdc_lo, p, ops), mguk_mech_power(kdc_hi, p, ops)


def advance_car(
    x: State,
    u: Control,
    ds: Any,
    gamma: Any,
    theta: Any,
    c_x: Any,
    c_z: Any,
    y_lo: Any,
    y_hi: Any,
    p: Any,
    ops: Any = NPX,
    *,
    k2es_follows: Any = False,
    walls: bool = False,
) -> CarOutcome:
    """Project ``u``, take the Euler step over the interval (``ds`` [m], ``gamma``
    [1/m], ``theta`` [rad], wake ``c_x``, ``c_z`` [-]) and apply the guards at the next
    node, whose track limits are ``y_lo``, ``y_hi`` [m].

    Guards: v < v_min is clamped to v_min (``stalled``), |phi| > phi_max clamped
    (``spun``); with ``walls`` a car beyond a limit is put on it with its heading turned
    parallel to the track (``wall``), else it is only reported (``off_track``).
    """
    W = ops.where
    u_applied, viol, infeasible = project_controls(x, u, ds, gamma, c_z, p, ops, k2es_follows)
    xn = euler_step(x, u_applied, ds, gamma, theta, c_x, p, ops)
    v, y, phi = xn.v, xn.y, xn.phi
    stalled = v < p.v_min - p.tol_v
    if ops.any(stalled):
        v = W(stalled, p.v_min, v)
    spun = (phi > p.phi_max + p.tol_phi) | (phi < -p.phi_max - p.tol_phi)
    if ops.any(spun):
        phi = ops.clamp(phi, -p.phi_max, p.phi_max)
    out_hi = y > y_hi + p.tol_y
    out_lo = y < y_lo - p.tol_y
    off = out_hi | out_lo
    if walls and ops.any(off):
        y = W(out_hi, y_hi, W(out_lo, y_lo, y))
        phi = W(out_hi, ops.fmin(phi, 0.0), W(out_lo, ops.fmax(phi, 0.0), phi))
    return CarOutcome(
        x=State(v, xn.E_f, xn.E_b, xn.t, xn.E_K2ES, y, phi),
        u=u_applied,
        violations=viol,
        infeasible=infeasible,
        dt=xn.t - x.t,
        off_track=off,
        wall=off & walls,
        stalled=stalled,
        spun=spun,
    )
