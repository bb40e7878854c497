"""Policy specs, the evaluation harness and the open-loop regret (no torch needed)."""

from __future__ import annotations

import json
import math

import pytest

from f1_marl.cli import main
from f1_marl.drivers.exploit import ExploitError, open_loop_regret
from f1_marl.drivers.policies import load_baseline
from f1_marl.drivers.policy_eval import ci95, evaluate_drivers
from f1_marl.drivers.solutions import solution_key
from f1_marl.drivers.specs import PolicySpecError, parse_spec, resolve, resolve_all
from f1_marl.scenario import load_scenario


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("F1_MARL_CACHE", str(tmp_path / "cache"))


@pytest.fixture(scope="module")
def coarse():
    return load_scenario("default", mesh_n=80)


def test_parse_spec_accepts_every_kind_and_names_bad_ones() -> None:
    assert parse_spec("nash") == ("nash", "")
    assert parse_spec("stackelberg:A") == ("stackelberg", "A")
    assert parse_spec("ppo:baselines/ppo-selfplay") == ("ppo", "baselines/ppo-selfplay")
    assert parse_spec("random:3") == ("random", "3")
    for bad, word in (
        ("nashh", "unknown kind"),
        ("stackelberg", "leading car"),
        ("ppo", "model folder"),
        ("nash:A", "no argument"),
    ):
        with pytest.raises(PolicySpecError, match=word):
            parse_spec(bad)


def test_resolve_names_missing_cars_folders_and_seeds(coarse, tmp_path) -> None:
    with pytest.raises(PolicySpecError, match="no model folder"):
        resolve(f"ppo:{tmp_path / 'nothing'}", "A", coarse)
    with pytest.raises(PolicySpecError, match="seed must be an integer"):
        resolve("random:x", "A", coarse)
    with pytest.raises(ValueError, match="no car named 'C'"):
        resolve("centerline", "C", coarse)
    with pytest.raises(PolicySpecError, match="one policy per car"):
        resolve_all({"A": "centerline"}, coarse)


def test_stored_nash_is_used_for_its_own_scenario_only(coarse) -> None:
    default = load_scenario("default")
    assert solution_key(load_baseline("nash").scenario) == solution_key(default)
    assert solution_key(coarse) != solution_key(default)
    driver = resolve("nash", "B", default)
    assert driver.is_replay and driver.start["t"] == pytest.approx(0.5)


def test_nash_against_nash_reproduces_the_solver_laps() -> None:
    scenario = load_scenario("default")
    drivers = resolve_all({"A": "nash", "B": "nash"}, scenario)
    result = evaluate_drivers(drivers, scenario, episodes=1, reference=False)
    nash = load_baseline("nash").lap_times()
    for car in "AB":
        assert abs(result["cars"][car]["mean_lap_time_s"] - nash[car]) < 1e-3
        assert result["cars"][car]["finish_rate"] == 1.0
        assert result["cars"][car]["projected_steps"] == 0
    assert result["winners"] == ["A"]
    b = result["cars"]["B"]
    assert b["wake_share"] > 0.5 and b["final_gap_s"] == pytest.approx(0.5 + nash["B"] - nash["A"])
    # the battery target (charge-sustaining) is met; it is an inequality, E_b(S) >= E_b0
    assert b["energy"]["battery_change_MJ"] >= -1e-6


def test_metrics_of_scripted_drivers_with_reference(coarse) -> None:
    drivers = resolve_all({"A": "single", "B": "centerline"}, coarse)
    result = evaluate_drivers(drivers, coarse, episodes=3, seed=5)
    a, b = result["cars"]["A"], result["cars"]["B"]
    assert result["episodes"] == 3 and len(result["winners"]) == 3
    assert a["finish_rate"] == 1.0 and a["wins"] == 3
    # the solo optimum replayed from its own start, ahead of the car: its own lap
    assert a["mean_lap_time_s"] == pytest.approx(a["solo_lap_time_s"], abs=1e-3)
    assert b["mean_lap_time_s"] > b["solo_lap_time_s"] + 5.0  # the scripted driver is slow
    assert b["gap_to_solo_s"] == pytest.approx(b["mean_lap_time_s"] - b["solo_lap_time_s"])
    lo, hi = b["lap_time_ci95_s"]
    assert lo <= b["mean_lap_time_s"] <= hi
    assert b["energy"]["fuel_MJ"] > 0


def test_ci95_is_a_student_interval() -> None:
    assert ci95([1.0]) is None
    lo, hi = ci95([1.0, 2.0, 3.0])
    assert (lo + hi) / 2 == pytest.approx(2.0) and hi - 2.0 == pytest.approx(2.4841, abs=1e-3)


def test_open_loop_regret_of_a_slow_driver_is_large(coarse) -> None:
    drivers = resolve_all({"A": "single", "B": "centerline"}, coarse)
    result = open_loop_regret(drivers, "B", coarse)
    assert result["method"] == "nlp" and result["measure"] == "open_loop_regret"
    assert result["gain_s"] > 5.0
    assert result["gain_s"] == pytest.approx(result["driven_lap_s"] - result["best_response_lap_s"])


def test_open_loop_regret_refuses_an_unfinished_race(coarse) -> None:
    drivers = resolve_all({"A": "random:0", "B": "centerline"}, coarse)
    with pytest.raises(ExploitError, match="did not finish"):
        open_loop_regret(drivers, "B", coarse)


def test_cli_evaluate_json_interface(capsys) -> None:
    code = main(
        [
            "evaluate",
            "--policy",
            "A=nash",
            "--policy",
            "B=nash",
            "--episodes",
            "1",
            "--no-reference",
            "--quiet",
            "--json",
        ]
    )
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["episodes"] == 1
    for car in "AB":
        for key in ("finish_rate", "mean_lap_time_s", "wins", "collisions", "overtakes"):
            assert key in out["cars"][car]
    nash = load_baseline("nash").lap_times()
    assert math.isclose(out["cars"]["A"]["mean_lap_time_s"], nash["A"], abs_tol=1e-3)


def test_cli_evaluate_bad_spec_is_a_clear_error(capsys) -> None:
    code = main(["evaluate", "--policy", "A=nash", "--policy", "B=bogus", "--json"])
    assert code == 1
    assert "unknown kind 'bogus'" in capsys.readouterr().err


def test_open_loop_regret_of_the_nash_replay_is_below_a_millisecond() -> None:
    """The stored Nash pair on the full default mesh: B's best response to A's driven
    line, warm-started from B's equilibrium multipliers (the five-start version gives
    A 0.083 ms, B 0.002 ms: baselines/README.md)."""
    scenario = load_scenario("default")
    drivers = resolve_all({"A": "nash", "B": "nash"}, scenario)
    result = open_loop_regret(drivers, "B", scenario, starts=("multipliers",), restarts=0)
    assert result["best_response_status"] == "Solve_Succeeded"
    assert 0.0 <= result["gain_s"] < 1e-3
    assert result["driven_lap_s"] == pytest.approx(load_baseline("nash").lap_times()["B"], abs=1e-6)
