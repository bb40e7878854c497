"""The one physics model: numpy and CasADi agree; wake curves; power-balance sanity."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl import physics as ph
from f1_marl.physics import CA, MATH, NP, Control, State
from f1_marl.physics.aero import wake_curve
from f1_marl.vehicle import load_vehicle

P = load_vehicle()
#: The paper's interaction model (its wake set's curves take the time gap [s]).
PAPER = load_vehicle(wake_set="paper", grip_loss="envelope", collision_length_min=0.0)
DRAG_LONG, DOWN_LONG = wake_curve(PAPER, "drag_long"), wake_curve(PAPER, "down_long")


def _paper(curve):
    """A wake curve of the paper's set as a function of its argument (and ops)."""
    return lambda x, ops=NP: curve(x, PAPER, ops)


D_DRAG_LONG, D_DOWN_LONG = _paper(ph.d_drag_long), _paper(ph.d_down_long)
D_DRAG_LAT, D_DOWN_LAT = _paper(ph.d_drag_lat), _paper(ph.d_down_lat)

# Every physics function: name -> (callable(ops, *args), argument ranges).
_V = (5.0, 100.0)
_FUNCS = {
    "engine_power": (lambda o, pf: ph.engine_power(pf, P), [(0, 1.21e6)]),
    "pu_power": (lambda o, pf, pk: ph.pu_power(pf, pk, P), [(0, 1.21e6), (-3e5, 3e5)]),
    "gearbox_power": (lambda o, pu: ph.gearbox_power(pu, P), [(-5e5, 8e5)]),
    "propulsive_power": (
        lambda o, pf, pk, pb: ph.propulsive_power(pf, pk, pb, P),
        [(0, 1.21e6), (-3e5, 3e5), (0, 5e6)],
    ),
    "mguk_dc_power": (lambda o, pk: ph.mguk_dc_power(pk, P), [(-3e5, 3e5)]),
    "mguk_mech_power": (lambda o, pkdc: ph.mguk_mech_power(pkdc, P, o), [(-1.2e5, 1.2e5)]),
    "battery_power": (lambda o, pk: ph.battery_power(pk, P), [(-3e5, 3e5)]),
    "internal_battery_power": (lambda o, pk: ph.internal_battery_power(pk, P), [(-3e5, 3e5)]),
    "aero_power": (lambda o, v, a, c: ph.aero_power(v, a, c, P, o), [_V, (-60, 60), (0, 0.5)]),
    "rolling_power": (lambda o, v, th: ph.rolling_power(v, th, P, o), [_V, (-0.1, 0.1)]),
    "slope_power": (lambda o, v, th: ph.slope_power(v, th, P, o), [_V, (-0.1, 0.1)]),
    "external_power": (
        lambda o, v, a, c, th: ph.external_power(v, a, c, th, P, o),
        [_V, (-60, 60), (0, 0.5), (-0.1, 0.1)],
    ),
    "d_drag_long": (lambda o, t: ph.d_drag_long(t, PAPER, o), [(-0.5, 4.0)]),
    "d_down_long": (lambda o, t: ph.d_down_long(t, PAPER, o), [(-0.5, 4.0)]),
    "d_drag_lat": (lambda o, x: ph.d_drag_lat(x, PAPER, o), [(-3.0, 3.0)]),
    "d_down_lat": (lambda o, x: ph.d_down_lat(x, PAPER, o), [(-3.0, 3.0)]),
    "wake_factors": (
        lambda o, t, y, v: ph.wake_factors(t, y, P, o, v=v)[0]
        + 3 * ph.wake_factors(t, y, P, o, v=v)[1],
        [(-0.5, 3.0), (-6.0, 6.0), _V],
    ),
    "wake_factors_paper": (
        lambda o, t, y: ph.wake_factors(t, y, PAPER, o)[0]
        + 3 * ph.wake_factors(t, y, PAPER, o)[1],
        [(-0.5, 3.0), (-6.0, 6.0)],
    ),
    "collision_margin": (
        lambda o, t, y, v: ph.collision_margin(t, y, P, o, v=v),
        [(-1, 1), (-6, 6), _V],
    ),
    "collision_margin_paper": (
        lambda o, t, y: ph.collision_margin(t, y, PAPER, o),
        [(-1, 1), (-6, 6)],
    ),
    "lat_force_max": (lambda o, v: ph.lat_force_max(v, P), [_V]),
    "acc_force_max": (lambda o, v: ph.acc_force_max(v, P), [_V]),
    "dec_force_max": (lambda o, v: ph.dec_force_max(v, P), [_V]),
    "envelope_margins": (
        lambda o, v, a, fa, fd, cz: sum(ph.envelope_margins(v, a, fa, fd, cz, P)),
        [_V, (-60, 60), (0, 2e4), (-4e4, 0), (0, 0.6)],
    ),
    "envelope_margins_paper": (
        lambda o, v, a, fa, fd, cz: sum(ph.envelope_margins(v, a, fa, fd, cz, PAPER)),
        [_V, (-60, 60), (0, 2e4), (-4e4, 0), (0, 0.6)],
    ),
    "centerline_speed": (
        lambda o, v, y, phi, g: ph.centerline_speed(v, y, phi, g, o),
        [_V, (-6, 6), (-0.5, 0.5), (-0.05, 0.05)],
    ),
}

_STATE_RANGES = [(10, 95), (0, 7e7), (0, 4e6), (0, 100), (0, 2e6), (-6, 6), (-0.5, 0.5)]
_CONTROL_RANGES = [(0, 1.21e6), (-1.3e5, 1.3e5), (0, 5e6), (-1.2e5, 0), (-50, 50)]


def _draw(data, ranges):
    return [
        data.draw(st.floats(lo, hi, allow_nan=False, allow_infinity=False)) for lo, hi in ranges
    ]


def _casadi_eval(fn, args):
    syms = [ca.SX.sym(f"a{i}") for i in range(len(args))]
    out = fn(CA, *syms)
    return float(ca.Function("f", syms, [out])(*args))


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-12 * max(abs(a), abs(b), 1e-300) or abs(a - b) < 1e-300


@pytest.mark.parametrize("name", sorted(_FUNCS))
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_numpy_and_casadi_agree(name, data):
    fn, ranges = _FUNCS[name]
    args = _draw(data, ranges)
    want = float(fn(NP, *args))
    got = _casadi_eval(fn, args)
    assert _close(want, got), (name, args, want, got)
    scalar = float(fn(MATH, *args))
    assert _close(want, scalar), (name, args, want, scalar)


@pytest.mark.parametrize("which", ["time_derivatives", "space_derivatives", "euler_step"])
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_dynamics_numpy_and_casadi_agree(which, data):
    x = _draw(data, _STATE_RANGES)
    u = _draw(data, _CONTROL_RANGES)
    gamma, theta, c_x, ds = _draw(data, [(-0.04, 0.04), (-0.08, 0.08), (0, 0.4), (0.5, 30)])
    func = getattr(ph, which)
    extra = (ds,) if which == "euler_step" else ()
    want = np.array(func(State(*x), Control(*u), *extra, gamma, theta, c_x, P, NP), dtype=float)
    xs, us = ca.SX.sym("x", 7), ca.SX.sym("u", 5)
    sym = func(
        State(*ca.vertsplit(xs)), Control(*ca.vertsplit(us)), *extra, gamma, theta, c_x, P, CA
    )
    got = np.array(ca.Function("f", [xs, us], [ca.vertcat(*sym)])(x, u)).ravel()
    for w, g in zip(want, got, strict=True):
        assert _close(w, g), (which, x, u, want, got)
    scalar = func(State(*x), Control(*u), *extra, gamma, theta, c_x, P, MATH)
    for w, g in zip(want, scalar, strict=True):
        assert _close(w, float(g)), (which, x, u, want, scalar)


def test_dynamics_vectorized_over_batches():
    """A (cars, envs) batch steps elementwise like the scalars."""
    rng = np.random.default_rng(0)
    shape = (3, 5)
    x = State(*(rng.uniform(lo, hi, shape) for lo, hi in _STATE_RANGES))
    u = Control(*(rng.uniform(lo, hi, shape) for lo, hi in _CONTROL_RANGES))
    out = ph.euler_step(x, u, 5.0, 0.01, 0.0, 0.1, P)
    i, j = 2, 4
    single = ph.euler_step(
        State(*(f[i, j] for f in x)), Control(*(f[i, j] for f in u)), 5.0, 0.01, 0.0, 0.1, P
    )
    for batch_field, single_field in zip(out, single, strict=True):
        assert np.shape(batch_field) in (shape, ())
        assert np.broadcast_to(batch_field, shape)[i, j] == pytest.approx(single_field, rel=1e-15)


LONG_ANCHORS_T = [-0.2, 0.0, 0.1, 0.2, 0.5, 1.0, 1.5, 2.0]
DRAG_LONG_ANCHORS = [0, 0.05, 0.30, 0.40, 0.25, 0.13, 0.06, 0.02]
DOWN_LONG_ANCHORS = [0, 0.08, 0.45, 0.60, 0.42, 0.24, 0.11, 0.04]
LAT_ANCHORS_X = [0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5]
DRAG_LAT_ANCHORS = [1.00, 0.93, 0.78, 0.62, 0.48, 0.20, 0.06, 0.01]
DOWN_LAT_ANCHORS = [1.00, 0.55, 0.15, 0.03, 0.00, 0.00, 0.00, 0.00]


@pytest.mark.parametrize(
    "curve, xs, anchors",
    [
        (D_DRAG_LONG, LONG_ANCHORS_T, DRAG_LONG_ANCHORS),
        (D_DOWN_LONG, LONG_ANCHORS_T, DOWN_LONG_ANCHORS),
        (D_DRAG_LAT, LAT_ANCHORS_X, DRAG_LAT_ANCHORS),
        (D_DOWN_LAT, LAT_ANCHORS_X, DOWN_LAT_ANCHORS),
    ],
)
def test_wake_curves_hit_anchors(curve, xs, anchors):
    got = curve(np.array(xs))
    assert np.max(np.abs(got - np.array(anchors))) <= 0.02
    if curve in (D_DRAG_LAT, D_DOWN_LAT):  # symmetric
        np.testing.assert_allclose(curve(-np.array(xs)), got, rtol=0, atol=1e-15)


def test_longitudinal_peak_and_gate():
    t = np.linspace(-1.0, 6.0, 70001)
    for curve in (D_DRAG_LONG, D_DOWN_LONG):
        d = curve(t)
        assert abs(t[np.argmax(d)] - 0.2) < 0.04  # peak near 0.2 s
        assert np.all(d >= 0)
        assert np.all(d[t <= -0.1] == 0.0)  # the car ahead feels nothing, exactly
        assert d[-1] < 1e-3  # fades out far behind
    for curve in (D_DRAG_LAT, D_DOWN_LAT):
        assert curve(5.0) < 1e-3


def _derivatives(curve):
    x = ca.SX.sym("x")
    f = curve(x, CA)
    d1 = ca.jacobian(f, x)
    d2 = ca.jacobian(d1, x)
    return ca.Function("d", [x], [f, d1, d2])


@pytest.mark.parametrize("curve", [D_DRAG_LONG, D_DOWN_LONG, D_DRAG_LAT, D_DOWN_LAT])
def test_wake_curves_are_c2(curve):
    """Value, first and second derivative continuous, checked at the gate joints and on a
    fine grid (no jump larger than what the local slope explains)."""
    fd = _derivatives(curve)
    joints = []
    for c in (DRAG_LONG, DOWN_LONG):
        if curve in (D_DRAG_LONG, D_DOWN_LONG):
            joints += [c.t0, c.t1]
    for x0 in joints:  # one-sided values converge to each other as h -> 0
        gaps = []
        for h in (1e-4, 1e-6):
            left = np.array([float(v) for v in fd(x0 - h)])
            right = np.array([float(v) for v in fd(x0 + h)])
            gaps.append(np.abs(left - right))
        assert np.all(gaps[1] <= gaps[0] / 20 + 1e-10), (x0, gaps)
    # no jump anywhere: neighbour differences of f, f', f'' shrink with the grid step
    coarse = np.array([[float(v) for v in fd(x)] for x in np.linspace(-0.5, 3.0, 3501)])
    fine = np.array([[float(v) for v in fd(x)] for x in np.linspace(-0.5, 3.0, 35001)])
    jump_coarse = np.max(np.abs(np.diff(coarse, axis=0)), axis=0)
    jump_fine = np.max(np.abs(np.diff(fine, axis=0)), axis=0)
    assert np.all(jump_fine <= jump_coarse / 5 + 1e-12), (jump_coarse, jump_fine)


def test_numeric_derivatives_match_casadi():
    """Finite differences of the numpy curve agree with CasADi's AD derivative."""
    fd = _derivatives(D_DRAG_LONG)
    for t in (-0.05, 0.0, 0.15, 0.3, 1.2):
        h = 1e-6
        num = (D_DRAG_LONG(t + h) - D_DRAG_LONG(t - h)) / (2 * h)
        assert num == pytest.approx(float(fd(t)[1]), rel=1e-6, abs=1e-8)


def test_wake_only_behind_and_collision():
    c_x, c_z = ph.wake_factors(-0.5, 0.0, PAPER)
    assert c_x == 0.0 and c_z == 0.0
    c_x, c_z = ph.wake_factors(0.2, 0.0, PAPER)
    assert 0.35 < c_x < 0.45 and 0.55 < c_z < 0.65
    _, c_z_side = ph.wake_factors(0.2, 2.0, PAPER)
    assert c_z_side < 0.01
    assert ph.collision_margin(0.0, 0.0, PAPER) == -1.0
    assert ph.collision_margin(0.1, 0.0, PAPER) == pytest.approx(0.0)
    assert ph.collision_margin(0.0, 2.0, PAPER) == pytest.approx(0.0)
    assert ph.combine_reductions([0.2]) == pytest.approx(0.2)
    assert ph.combine_reductions([0.2, 0.5]) == pytest.approx(1 - 0.8 * 0.5)


def test_mguk_inverse():
    P_k = np.linspace(-2e5, 2e5, 101)
    np.testing.assert_allclose(ph.mguk_mech_power(ph.mguk_dc_power(P_k, P), P), P_k, rtol=1e-10)
    from f1_marl.physics.powertrain import mguk_dc_power_for_internal

    P_i = ph.internal_battery_power(P_k, P)
    np.testing.assert_allclose(
        mguk_dc_power_for_internal(P_i, P), ph.mguk_dc_power(P_k, P), rtol=1e-9, atol=1e-6
    )


def _top_speed(p) -> float:
    """Steady speed on a flat straight at full fuel and MGU-K power: P_p = P_ext."""
    from scipy.optimize import brentq

    P_k = ph.mguk_mech_power(p.P_kdc_max, p)
    P_p = ph.propulsive_power(p.P_f_max, P_k, 0.0, p)
    return brentq(lambda v: P_p - ph.external_power(v, 0.0, 0.0, 0.0, p), 10.0, 200.0)


def test_top_speed_from_power_balance_is_plausible():
    v_top = _top_speed(P) * 3.6
    assert 330.0 <= v_top <= 370.0, v_top
    # with the wake at its peak, the car behind is faster
    assert _top_speed(P.replace(c_d1=P.c_d1 * (1 - 0.4))) * 3.6 > v_top + 20


def test_envelope_margins_signs():
    v = 50.0
    g_acc, g_dec = ph.envelope_margins(v, 0.0, 0.0, 0.0, 0.0, P)
    assert g_acc == pytest.approx(-1.0) and g_dec == pytest.approx(-1.0)
    a_max = ph.lat_force_max(v, P) / P.m
    g_acc, _ = ph.envelope_margins(v, a_max, 0.0, 0.0, 0.0, P)
    assert g_acc == pytest.approx(0.0, abs=1e-12)
    g_acc, _ = ph.envelope_margins(v, a_max, 0.0, 0.0, 0.3, P)  # wake: less grip
    assert g_acc > 0
    f_acc, f_dec = ph.split_longitudinal_force(np.array([-3.0, 2.0]))
    assert f_acc.tolist() == [0.0, 2.0] and f_dec.tolist() == [-3.0, 0.0]


def test_gearbox_peak_power_is_the_top_of_the_curve_and_inf_when_lossless():
    peak = ph.gearbox_peak_power(P)
    assert peak == pytest.approx(-0.25 / P.a_g)
    P_u_top = -0.5 / P.a_g
    assert ph.gearbox_power(P_u_top, P) == pytest.approx(peak, rel=1e-12)
    assert ph.gearbox_power(0.9 * P_u_top, P) < peak and ph.gearbox_power(1.1 * P_u_top, P) < peak
    assert ph.gearbox_peak_power(P.replace(a_g=0.0)) == float("inf")


@settings(max_examples=60, deadline=None)
@given(P_p=st.floats(-3e6, 2e6), P_k=st.floats(-1e5, 1e5), lossless=st.booleans())
def test_fuel_and_brake_split_gives_the_propulsive_power(P_p, P_k, lossless):
    p = P.replace(a_g=0.0) if lossless else P
    P_f, P_brk = ph.fuel_and_brake_for(P_p, P_k, p)
    assert 0.0 <= P_f <= p.P_f_max and 0.0 <= P_brk <= p.P_brk_max
    assert P_f == 0.0 or P_brk == 0.0  # never both
    got = ph.propulsive_power(P_f, P_k, P_brk, p)
    if P_f in (0.0, p.P_f_max) and P_brk in (0.0, p.P_brk_max) and P_f + P_brk > 0:
        return  # a capped lever: the power is the nearest reachable one
    assert got == pytest.approx(P_p, rel=1e-9, abs=1e-3)


def test_fuel_and_brake_split_caps_the_gearbox_power():
    P_f, _ = ph.fuel_and_brake_for(2e6, 0.0, P, P_g_max=5e5)
    assert ph.gearbox_power(ph.pu_power(P_f, 0.0, P), P) == pytest.approx(5e5, rel=1e-9)


def test_control_bounds_follow_the_parameters():
    low, high = ph.control_bounds(P)
    assert low._fields == high._fields == ph.CONTROL_NAMES
    assert all(lo <= hi for lo, hi in zip(low, high, strict=True))
    assert (low.P_f, high.P_f) == (0.0, P.P_f_max)
    assert (low.P_k, high.P_k) == (-P.P_k_abs_max, P.P_k_abs_max)
    assert (low.P_K2ES, high.P_K2ES) == (P.P_kdc_min, 0.0)
    lo_kdc, hi_kdc = ph.mguk_dc_box(P)
    assert P.P_kdc_min <= lo_kdc < 0.0 < hi_kdc <= P.P_kdc_max
    assert lo_kdc >= ph.mguk_dc_power(-P.P_k_abs_max, P)


def test_start_bounds_name_every_start_value_but_y():
    r = ph.start_bounds(P)
    assert set(r) == {"t", "v", "phi", "E_b"}
    assert not r["v"].holds(P.v_min) and r["v"].holds(P.v_min + 1e-9)
    assert not r["v"].holds(1e6) and r["v"].holds(_top_speed(P))
    assert r["E_b"].holds(0.0) and r["E_b"].holds(P.E_b_max) and not r["E_b"].holds(-1.0)
    assert not r["phi"].holds(3.0) and not r["E_b"].holds(float("nan"))
    assert r["v"].describe() == f"({P.v_min:g}, {ph.V_PLAUSIBLE_MAX:g}]"


def test_wake_curves_are_those_of_the_parameter_set_asked_even_when_cached() -> None:
    """The wake curves are cached by parameter set (the scalar env's step): a copy with
    other coefficients gets its own, and a namespace of the same numbers the same."""
    import dataclasses
    from types import SimpleNamespace

    p = load_vehicle("f1-2025")
    first = wake_curve(p, "down_long")
    assert wake_curve(p, "down_long") is first
    q = dataclasses.replace(p, wake_down_long_t0=first.t0 + 0.25)
    assert wake_curve(q, "down_long").t0 == pytest.approx(first.t0 + 0.25)
    assert wake_curve(p, "down_long").t0 == first.t0
    ns = SimpleNamespace(**dataclasses.asdict(p))
    assert wake_curve(ns, "down_long") == first
