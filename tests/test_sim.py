"""The simulator: projection onto the model's limits, guards, wake, laps, and the scalar
path against the batched path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl import load_scenario
from f1_marl.physics import (
    MATH,
    NP,
    Control,
    State,
    envelope_cap,
    envelope_usage,
    propulsive_power,
    split_longitudinal_force,
    wake_factors,
)
from f1_marl.sim import (
    LIMITS,
    MATHX,
    NPX,
    Tolerances,
    advance_car,
    build_model,
    controls_from_normalized,
    initial_state,
    project_controls,
    put_envs,
    scalar,
    step,
    wake,
)

SCENARIO = load_scenario("default", mesh_n=120)
MODEL = build_model(SCENARIO)
P = MODEL.cars[0]
X0 = State(v=60.0, E_f=1e6, E_b=2e6, t=10.0, E_K2ES=2e5, y=0.5, phi=0.01)
DS, GAMMA = 20.0, 0.004


def _project(x: State = X0, c_z: float = 0.0, **controls: float):
    u = Control(**{"P_f": 3e5, "P_k": 0.0, "P_brk": 0.0, "P_K2ES": 0.0, "a_lat": 0.0, **controls})
    return project_controls(x, u, DS, GAMMA, c_z, P, MATHX)


def _usage(x: State, u: Control, p=P, c_z=0.0) -> tuple[float, float]:
    F = propulsive_power(u.P_f, u.P_k, u.P_brk, p) / x.v
    ops = MATH if isinstance(F, float) else NP
    return envelope_usage(x.v, u.a_lat, *split_longitudinal_force(F, ops), p, c_z)


def _dt(x: State) -> float:
    return DS * (1 - x.y * GAMMA) / (x.v * math.cos(x.phi))


def test_feasible_control_passes_unchanged() -> None:
    u = Control(P_f=4e5, P_k=5e4, P_brk=0.0, P_K2ES=0.0, a_lat=5.0)
    out, viol, infeasible = project_controls(X0, u, DS, GAMMA, 0.0, P, MATHX)
    assert out == u
    assert all(v == 0.0 for v in viol.values())
    assert not infeasible


def test_control_just_past_a_bound_within_tolerance_is_not_projected() -> None:
    u = Control(P_f=P.P_f_max * (1 + 5e-8), P_k=0.0, P_brk=0.0, P_K2ES=0.0, a_lat=0.0)
    out, viol, _ = project_controls(X0, u, DS, GAMMA, 0.0, P, MATHX)
    assert out.P_f == u.P_f and viol["P_f"] == 0.0
    u = u._replace(P_f=P.P_f_max * (1 + 1e-6))
    out, viol, _ = project_controls(X0, u, DS, GAMMA, 0.0, P, MATHX)
    assert out.P_f == P.P_f_max and viol["P_f"] == pytest.approx(1e-6 * P.P_f_max)


@pytest.mark.parametrize(
    ("controls", "limit", "field", "expected"),
    [
        ({"P_f": 2e6}, "P_f", "P_f", P.P_f_max),
        ({"P_f": -1e5}, "P_f", "P_f", 0.0),
        ({"P_brk": -10.0}, "P_brk", "P_brk", 0.0),
        ({"P_brk": 9e6, "P_f": 0.0}, "P_brk", "P_brk", None),
        ({"a_lat": 80.0}, "a_lat", "a_lat", None),
        ({"P_k": 5e5}, "P_k", "P_k", None),
        ({"P_k": 2.5e5}, "P_kdc", "P_k", None),
        ({"P_K2ES": 1e4}, "P_K2ES", "P_K2ES", 0.0),
    ],
)
def test_box_bounds_are_projected_and_reported(controls, limit, field, expected) -> None:
    out, viol, _ = _project(**controls)
    assert viol[limit] > 0.0
    if expected is not None:
        assert getattr(out, field) == expected
    assert 0.0 <= out.P_f <= P.P_f_max
    assert 0.0 <= out.P_brk <= P.P_brk_max
    assert P.a_lat_min <= out.a_lat <= P.a_lat_max
    assert abs(out.P_k) <= P.P_k_abs_max
    kdc = out.P_k + P.a_k * out.P_k**2
    assert P.P_kdc_min - 1e-6 <= kdc <= P.P_kdc_max + 1e-6


def test_fuel_budget_ends_exactly_on_the_budget() -> None:
    x = X0._replace(E_f=P.E_f_max - 1e5)
    out, viol, _ = _project(x, P_f=P.P_f_max)
    assert viol["E_f_max"] == pytest.approx(x.E_f + P.P_f_max * _dt(x) - P.E_f_max)
    xn = advance_car(x, out, DS, GAMMA, 0.0, 0.0, 0.0, -5.0, 5.0, P, MATHX).x
    assert xn.E_f == pytest.approx(P.E_f_max, abs=1e-6)


def test_battery_window_both_ends() -> None:
    # empty: full deploy with 1 kJ left is cut to what the battery holds
    x = X0._replace(E_b=1e3)
    u = Control(3e5, 1.1e5, 0.0, 0.0, 0.0)
    out, viol, _ = project_controls(x, u, DS, GAMMA, 0.0, P, MATHX)
    assert viol["E_b"] > 0
    xn = advance_car(x, out, DS, GAMMA, 0.0, 0.0, 0.0, -5.0, 5.0, P, MATHX).x
    assert xn.E_b == pytest.approx(0.0, abs=1e-6)
    # full: harvest into a full battery is limited
    x = X0._replace(E_b=P.E_b_max - 1e3)
    u = Control(3e5, -1.1e5, 0.0, -1e5, 0.0)
    out, viol, _ = project_controls(x, u, DS, GAMMA, 0.0, P, MATHX)
    assert viol["E_b"] > 0
    xn = advance_car(x, out, DS, GAMMA, 0.0, 0.0, 0.0, -5.0, 5.0, P, MATHX).x
    assert xn.E_b == pytest.approx(P.E_b_max, abs=1e-6)


def test_k2es_budget_limits_the_harvest_and_the_counter() -> None:
    x = X0._replace(E_K2ES=P.E_K2ES_max - 2e3)
    u = Control(0.0, -1.2e5, 0.0, -1.2e5, 0.0)
    out, viol, _ = project_controls(x, u, DS, GAMMA, 0.0, P, MATHX)
    assert viol["E_K2ES_max"] > 0
    kdc = out.P_k + P.a_k * out.P_k**2
    assert out.P_K2ES <= min(0.0, kdc) + 1e-9
    xn = advance_car(x, out, DS, GAMMA, 0.0, 0.0, 0.0, -5.0, 5.0, P, MATHX).x
    assert xn.E_K2ES == pytest.approx(P.E_K2ES_max, abs=1e-3)
    # following the MGU-K, the counter is min(0, P_kdc) and is not itself reported
    out_f, viol_f, _ = project_controls(x, u, DS, GAMMA, 0.0, P, MATHX, k2es_follows=True)
    assert out_f.P_K2ES == pytest.approx(min(0.0, out_f.P_k + P.a_k * out_f.P_k**2))
    assert viol_f["P_K2ES"] == 0.0


@pytest.mark.parametrize("c_z", [0.0, 0.3, 0.6])
def test_friction_ellipse_with_the_wakes_downforce_loss(c_z: float) -> None:
    cap = envelope_cap(c_z, P)  # 1: the loss is in the limits (grip_loss = "downforce")
    for controls in (
        {"P_f": P.P_f_max, "a_lat": 40.0},
        {"P_f": 0.0, "P_brk": 5e6},
        {"P_f": 0.0, "P_brk": 3e6, "a_lat": -30.0},
        {"a_lat": 55.0},
    ):
        out, viol, infeasible = _project(c_z=c_z, **controls)
        assert viol["envelope"] > 0 and not infeasible
        use_acc, use_dec = _usage(X0, out, c_z=c_z)
        assert max(use_acc, use_dec) <= cap + 1e-9


def test_lateral_priority_cuts_throttle_not_steering() -> None:
    a_lat = 35.0  # 84 % of the lateral grip at 60 m/s; full throttle needs 20 % more
    out, viol, _ = _project(P_f=P.P_f_max, a_lat=a_lat)
    assert viol["envelope"] > 0
    assert out.a_lat == a_lat and out.P_f < P.P_f_max


def test_projection_is_idempotent_and_batched_agrees() -> None:
    rng = np.random.default_rng(1)
    n = 200
    x = State(
        v=rng.uniform(6, 95, n),
        E_f=rng.uniform(0, P.E_f_max, n),
        E_b=rng.uniform(0, P.E_b_max, n),
        t=np.zeros(n),
        E_K2ES=rng.uniform(0, P.E_K2ES_max, n),
        y=rng.uniform(-4, 4, n),
        phi=rng.uniform(-0.3, 0.3, n),
    )
    u = Control(
        P_f=rng.uniform(-2e5, 2e6, n),
        P_k=rng.uniform(-4e5, 4e5, n),
        P_brk=rng.uniform(-1e5, 6e6, n),
        P_K2ES=rng.uniform(-2e5, 1e5, n),
        a_lat=rng.uniform(-80, 80, n),
    )
    c_z = rng.uniform(0, 0.6, n)
    out, viol, infeasible = project_controls(x, u, DS, GAMMA, c_z, MODEL.stacked, NPX)
    assert np.mean(infeasible) < 0.02  # only the corner cases of the module docstring
    use_acc, use_dec = _usage(x, out, MODEL.stacked, c_z)
    assert np.all(np.maximum(use_acc, use_dec) <= envelope_cap(c_z, MODEL.stacked) + 1e-9)
    again, viol2, _ = project_controls(x, out, DS, GAMMA, c_z, MODEL.stacked, NPX)
    assert all(np.all(np.asarray(v) == 0.0) for v in viol2.values())
    np.testing.assert_array_equal(np.array(again), np.array(out))
    for j in range(n):
        xj = State(*(float(f[j]) for f in x))
        uj = Control(*(float(f[j]) for f in u))
        oj, vj, ij = project_controls(xj, uj, DS, GAMMA, float(c_z[j]), P, MATHX)
        np.testing.assert_allclose(np.array(oj), np.array(out)[:, j], rtol=1e-12, atol=1e-9)
        assert {k for k, v in vj.items() if v > 0} == {
            k for k in LIMITS if np.ndim(viol[k]) and viol[k][j] > 0
        }
        assert ij == bool(np.broadcast_to(infeasible, (n,))[j])


@settings(max_examples=150, deadline=None)
@given(
    v=st.floats(5.5, 100.0),
    E_f=st.floats(0.0, 1.0),
    E_b=st.floats(0.0, 1.0),
    E_K2ES=st.floats(0.0, 1.0),
    y=st.floats(-4.0, 4.0),
    phi=st.floats(-0.8, 0.8),
    P_f=st.floats(-1e6, 5e6),
    P_k=st.floats(-1e6, 1e6),
    P_brk=st.floats(-1e6, 1e7),
    P_K2ES=st.floats(-1e6, 1e6),
    a_lat=st.floats(-200.0, 200.0),
    c_z=st.floats(0.0, 0.7),
)
def test_any_control_lands_within_every_limit(
    v, E_f, E_b, E_K2ES, y, phi, P_f, P_k, P_brk, P_K2ES, a_lat, c_z
) -> None:
    x = State(v, E_f * P.E_f_max, E_b * P.E_b_max, 0.0, E_K2ES * P.E_K2ES_max, y, phi)
    u = Control(P_f, P_k, P_brk, P_K2ES, a_lat)
    out, _, infeasible = project_controls(x, u, DS, GAMMA, c_z, P, MATHX)
    assert all(math.isfinite(f) for f in out)
    # within each bound, or past it by no more than its tolerance (left unchanged)
    assert -P.tol_P_f <= out.P_f <= P.P_f_max + P.tol_P_f
    assert -P.tol_P_brk <= out.P_brk <= P.P_brk_max + P.tol_P_brk
    assert P.a_lat_min - P.tol_a_lat <= out.a_lat <= P.a_lat_max + P.tol_a_lat
    assert abs(out.P_k) <= P.P_k_abs_max + P.tol_P_k
    kdc = out.P_k + P.a_k * out.P_k**2
    assert P.P_kdc_min - P.tol_P_kdc <= kdc <= P.P_kdc_max + P.tol_P_kdc
    assert P.P_kdc_min - P.tol_P_kdc <= out.P_K2ES <= min(0.0, kdc) + P.tol_P_kdc
    xn = advance_car(x, out, DS, GAMMA, 0.0, 0.0, c_z, -5.0, 5.0, P, MATHX).x
    assert all(math.isfinite(f) for f in xn)
    assert xn.E_f <= P.E_f_max + P.tol_E_f
    if not infeasible:
        assert -P.tol_E_b <= xn.E_b <= P.E_b_max + P.tol_E_b
        assert xn.E_K2ES <= P.E_K2ES_max + P.tol_E_K2ES
        assert max(_usage(x, out, c_z=c_z)) <= envelope_cap(c_z, P) + P.tol_envelope


def test_empty_battery_with_spent_k2es_budget_is_reported_infeasible() -> None:
    x = X0._replace(E_b=10.0, E_K2ES=P.E_K2ES_max)
    out, viol, infeasible = _project(x, P_k=0.0)
    assert infeasible
    xn = advance_car(x, out, DS, GAMMA, 0.0, 0.0, 0.0, -5.0, 5.0, P, MATHX).x
    assert xn.E_b >= -P.tol_E_b  # the battery (physical) wins over the K2ES rule


def test_guards_stall_spin_walls() -> None:
    slow = X0._replace(v=5.2)
    o = advance_car(slow, Control(0.0, 0.0, 5e6, 0.0, 0.0), DS, 0.0, 0.0, 0.0, 0.0, -5, 5, P, MATHX)
    assert o.stalled and o.x.v == P.v_min
    turning = X0._replace(v=8.0, phi=0.95)
    o = advance_car(
        turning, Control(0.0, 0.0, 0.0, 0.0, 20.0), DS, 0.0, 0.0, 0.0, 0.0, -50, 50, P, MATHX
    )
    assert o.spun and o.x.phi == P.phi_max
    drift = X0._replace(y=4.9, phi=0.2)
    u = Control(3e5, 0.0, 0.0, 0.0, 0.0)
    o = advance_car(drift, u, DS, 0.0, 0.0, 0.0, 0.0, -5, 5, P, MATHX)
    assert o.off_track and not o.wall and o.x.y > 5
    o = advance_car(drift, u, DS, 0.0, 0.0, 0.0, 0.0, -5, 5, P, MATHX, walls=True)
    assert o.off_track and o.wall and o.x.y == 5 and o.x.phi == 0.0


def _start(model, t=(0.0, 0.3), y=(0.0, 0.2)):
    v0 = 60.0
    return scalar.initial_state(
        model, v=[v0, v0], y=list(y), phi=[0.0, 0.0], t=list(t), E_b=[2e6, 2e6]
    )


def test_wake_acts_on_the_car_behind_only() -> None:
    st0 = _start(MODEL)
    (cx_a, cz_a), (cx_b, cz_b) = scalar.wake(MODEL, st0)
    assert cx_a == 0.0 and cz_a == 0.0
    exp_x, exp_z = wake_factors(0.3, 0.2, SCENARIO.cars[1].params, v=60.0)
    assert cx_b == pytest.approx(float(exp_x)) and cz_b == pytest.approx(float(exp_z))
    # 0.3 s at 60 m/s is 18 m: the ground-effect wake's tow, and a small downforce loss
    assert cx_b > 0.2 and 0.0 < cz_b < 0.1
    batch = initial_state(MODEL, 1, v=60.0, y=np.array([0.0, 0.2]), t=np.array([0.0, 0.3]))
    c_x, c_z = wake(MODEL, batch)
    np.testing.assert_allclose(c_x[0], [cx_a, cx_b], rtol=1e-12)
    np.testing.assert_allclose(c_z[0], [cz_a, cz_b], rtol=1e-12)
    gone = st0._replace(active=(False, True))
    assert scalar.wake(MODEL, gone)[1] == (0.0, 0.0)
    no_wake = build_model(SCENARIO.replace(wake=False))
    assert scalar.wake(no_wake, st0) == ((0.0, 0.0), (0.0, 0.0))


def test_collision_is_detected_inside_the_ellipse() -> None:
    st0 = _start(MODEL, t=(0.0, 0.05), y=(0.0, 0.5))
    u = Control(3e5, 0.0, 0.0, 0.0, 0.0)
    _, rep = scalar.step(MODEL, st0, [u, u])
    assert rep.cars[0].collision and rep.cars[1].collision
    clear = _start(MODEL, t=(0.0, 0.05), y=(-2.5, 2.5))
    _, rep = scalar.step(MODEL, clear, [u, u])
    assert not rep.cars[0].collision


def test_laps_reset_the_per_lap_budgets_at_the_line() -> None:
    model = build_model(load_scenario("default", track="oval", mesh_n=120), laps=2)
    st0 = _start(model)
    lines = 0
    for _ in range(model.steps_per_lap):
        gamma = model.lists.curvature[st0.node]
        u = [
            controls_from_normalized(x, -0.2, 0.0, -1.0, 0.0, 0.0, gamma, p, MATHX)
            for x, p in zip(st0.cars, model.cars, strict=True)
        ]
        st0, rep = scalar.step(model, st0, u)
        lines += rep.line
    assert all(st0.active)
    assert lines == 1 and not rep.finished
    assert st0.node == 0 and st0.lap == 1 and st0.cars[0].E_f == 0.0
    assert rep.E_f_end[0] > 1e6
    assert st0.cars[0].t > 20.0  # time runs on


@pytest.mark.parametrize("walls", [False, True])
def test_scalar_and_batched_paths_agree(walls: bool) -> None:
    model = build_model(SCENARIO, walls=walls)
    rng = np.random.default_rng(7)
    race = _start(model)
    batch = initial_state(model, 1, v=60.0, y=np.array([0.0, 0.2]), t=np.array([0.0, 0.3]))
    for _ in range(model.steps_per_lap):
        raw = rng.uniform([0, -1.5e5, 0, -1.2e5, -25], [1.3e6, 1.5e5, 2e6, 0, 25], size=(2, 5))
        controls = [Control(*row) for row in raw]
        race, rep = scalar.step(model, race, controls)
        batch, brep = step(model, batch, Control(*(raw.T[:, None, :])))
        np.testing.assert_allclose(
            np.array(race.cars), np.array(batch.cars)[:, 0, :].T, rtol=1e-11, atol=1e-9
        )
        assert list(race.active) == batch.active[0].tolist()
        assert race.node == int(batch.node[0])
        for i, r in enumerate(rep.cars):
            if r is None:
                continue
            assert set(r.projections) == {k for k in LIMITS if brep.violations[k][0, i] > 0}
            assert r.off_track == bool(brep.off_track[0, i])
            assert r.dt == pytest.approx(float(brep.dt[0, i]), rel=1e-12)
        if not any(race.active):
            break


def test_batched_envs_at_different_nodes_step_independently() -> None:
    u = Control(*(np.full((1, 2), v) for v in (5e5, 0.0, 0.0, 0.0, 0.0)))
    one = initial_state(MODEL, 1, v=60.0, t=np.array([0.0, 0.4]))
    later = one
    for _ in range(7):
        later, _ = step(MODEL, later, u)
    both = put_envs(initial_state(MODEL, 2, v=60.0, t=np.array([0.0, 0.4])), np.array([1]), later)
    u2 = Control(*(np.full((2, 2), v) for v in (5e5, 0.0, 0.0, 0.0, 0.0)))
    stepped, _ = step(MODEL, both, u2)
    first, _ = step(MODEL, one, u)
    second, _ = step(MODEL, later, u)
    assert stepped.node.tolist() == [1, 8]
    np.testing.assert_array_equal(np.array(stepped.cars)[:, :1], np.array(first.cars))
    np.testing.assert_array_equal(np.array(stepped.cars)[:, 1:], np.array(second.cars))


def test_model_validation() -> None:
    with pytest.raises(ValueError, match="laps"):
        build_model(SCENARIO, laps=0)
    with pytest.raises(ValueError, match="tolerance"):
        Tolerances(envelope=-1.0)
