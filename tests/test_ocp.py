"""Single-car OCP: convergence, mesh refinement, physics checks, save/load, warm start,
errors, KKT conditions at the IPOPT solution, best response (slipstream, collision)."""

from __future__ import annotations

import math
import os
import signal
import threading
import time

import casadi as ca
import numpy as np
import pytest

from f1_marl.checks import solution_checks
from f1_marl.errors import InvalidParameterError
from f1_marl.games.single import best_response, solve_single
from f1_marl.ocp.car_solver import CarSolver
from f1_marl.ocp.kkt import kkt_block
from f1_marl.ocp.solution import Solution
from f1_marl.ocp.solver import SolverError, SolverOptions
from f1_marl.physics import mguk_dc_power
from f1_marl.scenario import load_scenario

N = 80


def test_converges_with_plausible_lap(solo):
    assert solo.converged and solo.status == "Solve_Succeeded"
    lap = solo.lap_times()["A"]
    assert 38.0 < lap < 45.0  # 2.87 km at about 250 km/h on average
    assert solo.stats["iterations"] < 300


def test_lap_time_stable_under_mesh_refinement():
    coarse = solve_single(load_scenario("default", mesh_n=120)).lap_times()["A"]
    fine = solve_single(load_scenario("default", mesh_n=240)).lap_times()["A"]
    assert abs(fine - coarse) / fine < 0.01


def test_physics_of_the_solution(solo, scenario):
    car = solo.cars["A"]
    p = car.params
    checks = solution_checks(car, scenario.mesh())
    assert checks["battery_margin_J"] >= -1e-2  # J: battery end condition
    # IPOPT relaxes bounds by 1e-8 relative (bound_relax_factor)
    assert checks["k2es_margin_J"] >= -1e-8 * p.E_K2ES_max
    assert checks["fuel_margin_J"] >= -1e-8 * p.E_f_max
    assert checks["ellipse_violation_rel"] <= 1e-6  # friction ellipses
    P_k, P_K2ES = car.control("P_k"), car.control("P_K2ES")
    P_kdc = mguk_dc_power(P_k, p)
    assert np.all(P_kdc >= p.P_kdc_min - 1e-3) and np.all(P_kdc <= p.P_kdc_max + 1e-3)
    assert np.all(P_K2ES <= np.minimum(P_kdc, 0) + 1e-3)  # the harvest is counted
    # the racing line uses the track: it touches a limit in the corners
    y_min, y_max = scenario.mesh().y_bounds(p.w_car)
    y = car.state("y")
    assert np.min(y - y_min) < 0.05 and np.min(y_max - y) < 0.05


def test_save_load_round_trip(solo, tmp_path):
    path = solo.save(tmp_path / "solo")
    assert path.suffix == ".npz"
    back = Solution.load(path)
    assert back.kind == solo.kind and back.status == solo.status
    assert back.scenario == solo.scenario
    np.testing.assert_array_equal(back.s, solo.s)
    for name, car in solo.cars.items():
        other = back.cars[name]
        for field in ("states", "controls", "F_acc", "c_x_int", "c_z_int", "w", "lam_x", "lam_g"):
            np.testing.assert_array_equal(getattr(other, field), getattr(car, field))
    assert back.stats["iterations"] == solo.stats["iterations"]


def test_load_rejects_other_files(tmp_path):
    path = tmp_path / "x.npz"
    np.savez(path, a=np.zeros(3))
    with pytest.raises(ValueError, match="not an f1_marl solution"):
        Solution.load(path)


def test_warm_start_from_own_solution(solo, scenario):
    again = solve_single(scenario, guess=solo)
    assert again.converged
    assert again.stats["iterations"] <= solo.stats["iterations"] // 4
    assert again.lap_times()["A"] == pytest.approx(solo.lap_times()["A"], abs=1e-6)


def test_solver_failure_raises_with_status_and_last_iterate(scenario):
    with pytest.raises(SolverError) as info:
        solve_single(scenario, options=SolverOptions(max_iter=3))
    err = info.value
    assert err.status == "Maximum_Iterations_Exceeded" and err.status in str(err)
    assert err.result is not None and err.result.x.size > 0  # last iterate kept
    assert err.solution is not None and not err.solution.converged
    assert err.result.iterations == 3


def test_ctrl_c_stops_ipopt_and_propagates():
    """CasADi's IPOPT turns the KeyboardInterrupt of Ctrl-C into the status
    NonIpopt_Exception_Thrown (a failed solve, and the loop goes on); run_nlp must stop
    the solve and raise it instead, and restore the SIGINT handler."""
    solver = CarSolver(load_scenario("default", mesh_n=300), "A")
    # a run started in the background (`cmd &`) inherits SIGINT ignored, which is respected
    handler = signal.signal(signal.SIGINT, signal.default_int_handler)
    statuses = []
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    t0 = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            while time.perf_counter() - t0 < 30.0:
                statuses.append(solver.solve()[1].status)
        timer.join()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, handler)
    assert "NonIpopt_Exception_Thrown" not in statuses  # never recorded as a result
    assert time.perf_counter() - t0 < 10.0


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"tol": math.inf}, r"field 'tol' must be a finite number"),
        ({"tol": 0.0}, r"field 'tol' must be a finite number > 0"),
        ({"acceptable_tol": math.nan}, r"field 'acceptable_tol'"),
        ({"max_iter": -1}, r"field 'max_iter' must be an integer >= 0"),
        ({"max_iter": 2.5}, r"field 'max_iter'"),
        ({"mu_init": -1e-6}, r"field 'mu_init'"),
        ({"print_every": 0}, r"field 'print_every'"),
        ({"extra": {"no_such_option": 1}}, r"no_such_option=1 \(No such IPOPT option"),
        ({"extra": {"tol": "tight"}}, r"tol='tight' \(type mismatch\)"),
        ({"extra": {"max_iter": -5}}, r"max_iter=-5"),
        ({"linear_solver": "ma99"}, r"linear_solver='ma99'.*bundled IPOPT"),
    ],
)
def test_solver_options_are_checked_before_any_build(changes, message):
    with pytest.raises(InvalidParameterError, match="SolverOptions: " + ".*" + message):
        SolverOptions(**changes)


def test_kkt_conditions_hold_at_ipopt_solution(scenario):
    solver = CarSolver(scenario, "A")
    car, result = solver.solve()
    block = kkt_block(solver.problem)
    lam, mu = block.multipliers_from_ipopt(result.lam_x, result.lam_g)
    check = ca.Function(
        "kkt",
        [solver.problem.w, solver.problem.p, block.lam, block.mu],
        [block.stationarity, block.c, block.mu * block.c],
    )
    stationarity, c, comp = (
        np.array(v).ravel() for v in check(result.x, solver.param_vector(), lam, mu)
    )
    assert np.max(np.abs(stationarity)) < 1e-6
    assert np.max(c) < 1e-6 and np.min(mu) >= 0
    assert np.min(comp) > -1e-6
    lam_x, lam_g = block.multipliers_to_ipopt(lam, mu)
    np.testing.assert_allclose(lam_x, result.lam_x, atol=1e-12)
    np.testing.assert_allclose(lam_g, result.lam_g, atol=1e-12)


def test_best_response_slipstream_and_collision():
    """On a straight-dominated track the car 0.3 s behind a fixed car is faster than
    alone (drag reduction), and never violates the collision ellipse."""
    scenario = load_scenario("default", track="speedway", mesh_n=100).with_car("B", t_init=0.3)
    alone = {n: solve_single(scenario, n) for n in ("A", "B")}
    fixed = Solution(
        kind="fixed",
        scenario=scenario,
        s=alone["A"].s,
        cars={"A": alone["A"].cars["A"], "B": alone["B"].cars["B"]},
        converged=True,
        status="given",
    )
    br = best_response(scenario, "B", fixed)
    assert br.converged
    assert br.lap_times()["B"] < alone["B"].lap_times()["B"] - 0.3
    t_gap, y_gap = br.gap("B", "A")
    p = scenario.car("B").params
    assert np.min((t_gap / p.t_gap_min) ** 2 + (y_gap / p.y_gap_min) ** 2) >= 1 - 1e-6
    assert br.cars["B"].c_x_int.max() > 0.2  # it uses the wake
    np.testing.assert_array_equal(br.cars["A"].states, alone["A"].cars["A"].states)


def test_cars_of_one_build_share_the_compiled_nlp(scenario):
    """B's solver built from A's (identical cars; B with another battery target) solves
    exactly what its own build solves, warm-start variant included, and carries B's
    parameters; a car of another build is refused."""
    from f1_marl.ocp.car_solver import build_key

    sc = scenario.with_car("B", t_init=0.4, dE_b_target=-1.0e5)
    solver_a = CarSolver(sc, "A", ["B"])
    shared = CarSolver(sc, "B", ["A"], compiled_from=solver_a)
    own = CarSolver(sc, "B", ["A"])
    assert shared.nlp is solver_a.nlp and own.nlp is not solver_a.nlp
    assert shared.build_s < own.build_s
    alone = solve_single(sc, "A").cars["A"]
    others = {"A": tuple(alone.state(k) for k in ("t", "y", "v"))}
    results = []
    for solver in (shared, own):
        sol, res = solver.solve(others=others, start=solver.start_from(alone, False))
        warm, warm_res = solver.solve(others=others, start=solver.start_from(sol))
        assert res.success and warm_res.success
        results.append((sol, warm))
    for a, b in zip(results[0], results[1], strict=True):
        np.testing.assert_array_equal(a.states, b.states)
        assert a.params.dE_b_target == -1.0e5 and a.name == "B"
    assert len(shared._variants) == 2 and shared._variants is solver_a._variants
    heavier = sc.with_car("B", m=900.0)
    assert build_key(heavier, "B", 1, solver_a.options) != solver_a.key
    with pytest.raises(ValueError, match="another NLP"):
        CarSolver(heavier, "B", ["A"], compiled_from=solver_a)


def test_fixed_trajectories_must_be_finite(scenario):
    n = scenario.mesh().n
    t, y, v = np.linspace(0.0, 40.0, n), np.zeros(n), np.full(n, 50.0)
    t[3] = np.nan
    with pytest.raises(ValueError, match="trajectory of 'A' holds NaN"):
        best_response(scenario, "B", {"A": (t, y, v)})
    # the collision floor reads the other car's speed: (t, y) alone is refused
    with pytest.raises(ValueError, match=r"give 'A' as \(t, y, v\)"):
        best_response(scenario, "B", {"A": (np.linspace(0.0, 40.0, n), y)})
