"""Solver and environment step the same model: a solution replayed in the env gives
back its states (lap time within 1 ms, speed within 0.01 m/s, no projection)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from f1_marl import load_scenario
from f1_marl.drivers.evaluation import evaluate_policies
from f1_marl.drivers.policies import CenterlinePolicy, ReplayPolicy, start_of
from f1_marl.env.replay import replay_solution
from f1_marl.games.single import best_response, solve_single
from f1_marl.ocp.solver import SolverOptions

N = 120  # mesh nodes of the shared scenario fixture (tests/conftest.py)


@pytest.fixture(scope="module")
def duel():
    """B's best response to A's solo lap, on the paper's model with the flying start:
    B stays behind in A's wake all lap, so A's fixed lap feels no wake in the env either
    (with the final defaults B's tow takes it past A, whose fixed solo lap then feels
    B's wake in the env but not in the best response: not a replay test)."""
    from f1_marl.scenario import load_scenario

    paper = load_scenario("default", mesh_n=N, model="paper", start="flying")
    return best_response(paper, "B", solve_single(paper))


def _assert_consistent(result: dict) -> None:
    assert abs(result["lap_time_error_s"]) < 1e-3
    assert result["max_abs_v_error"] < 1e-2
    assert result["projections"] == 0
    assert result["consistent"]
    for car in result["cars"].values():
        assert car["nodes_reached"] == result["steps"] + 1
        assert car["off_track_steps"] == 0 and car["collision_steps"] == 0


def test_single_car_solution_replays_exactly(solo) -> None:
    result = replay_solution(solo)
    _assert_consistent(result)
    car = result["cars"]["A"]
    assert car["lap_time_env_s"] == pytest.approx(solo.lap_times()["A"], abs=1e-3)
    assert car["max_abs_state_error"]["y"] < 1e-2


def test_best_response_in_the_wake_replays_exactly(duel) -> None:
    b = duel.car("B")
    assert b.c_z_int.max() > 0.1  # B really drives in A's wake
    result = replay_solution(duel)
    _assert_consistent(result)
    assert set(result["cars"]) == {"A", "B"}


def test_a_changed_solution_is_not_consistent(duel) -> None:
    b = duel.car("B")
    controls = b.controls.copy()
    controls[4] *= 1.5  # more lateral acceleration than the tyres give
    changed = dataclasses.replace(
        duel, cars={**duel.cars, "B": dataclasses.replace(b, controls=controls)}
    )
    result = replay_solution(changed)
    assert result["projections"] > 0 and not result["consistent"]
    assert "envelope" in result["cars"]["B"]["projections_by_limit"]


def test_replay_policy_and_start(duel) -> None:
    policy = ReplayPolicy(duel, "B")
    assert policy.n_steps == duel.car("B").controls.shape[1]
    np.testing.assert_array_equal(policy(None, {"node": 3}), duel.car("B").controls[:, 3])
    with pytest.raises(ValueError, match="outside"):
        policy(None, {"node": policy.n_steps})
    start = start_of(duel)
    assert start["B"]["t"] == pytest.approx(duel.car("B").t_init)


def test_evaluate_policies_reports_finishes_winners_gaps(scenario, duel) -> None:
    policies = {"A": ReplayPolicy(duel, "A"), "B": CenterlinePolicy(scenario, "B")}
    result = evaluate_policies(
        policies,
        scenario=scenario,
        episodes=2,
        seed=0,
        reset_options={"start": start_of(duel, ["A"])},
    )
    a, b = result["cars"]["A"], result["cars"]["B"]
    assert result["episodes"] == 2 and result["winners"] == ["A", "A"]
    assert a["finish_rate"] == b["finish_rate"] == 1.0 and a["wins"] == 2
    assert a["mean_lap_time_s"] == pytest.approx(duel.lap_times()["A"], abs=1e-3)
    assert b["mean_lap_time_s"] > a["mean_lap_time_s"] and b["mean_gap_to_leader_s"] > 0.3


@pytest.mark.needs_shared_tracks
def test_real_circuit_replay_at_the_default_solver_tolerance() -> None:
    """On a real circuit's full mesh (Catalunya, N = 465) the open-loop replay
    amplifies IPOPT's defects by about 1e9 over the lap (fixed braking power is unstable
    in v): with tol = 1e-8 the lap drifted by about 13 ms; the solver's default
    tolerances (1e-10) replay exactly (docs/environment.md)."""
    scenario = load_scenario("default", track="Catalunya")
    assert SolverOptions().tol <= 1e-10 and SolverOptions().constr_viol_tol <= 1e-10
    _assert_consistent(replay_solution(solve_single(scenario)))
