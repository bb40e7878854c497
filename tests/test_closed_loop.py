"""The receding-horizon game and its drivers (docs/closed-loop.md), on a coarse mesh:
a window solves from a given state and replays in the env, the plan's costates are the
sensitivities they claim to be, the drivers finish a race, and a failed solve takes
the fallback and is counted."""

from __future__ import annotations

import time

import numpy as np
import pytest

from f1_marl.drivers.mpc import solo_plans
from f1_marl.drivers.policies import ReplayPolicy
from f1_marl.drivers.policy_eval import evaluate_drivers
from f1_marl.drivers.specs import PolicySpecError, resolve, resolve_all
from f1_marl.env.parallel import F1RacingEnv
from f1_marl.games import horizon
from f1_marl.games.horizon import (
    CarNow,
    absent,
    keep_clear,
    plan_guess,
    solve_window_nash,
    solve_window_single,
    window_at,
    window_builds,
)
from f1_marl.physics import STATE_NAMES
from f1_marl.scenario import load_scenario

N = 80


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("F1_MARL_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))


@pytest.fixture(scope="module")
def coarse():
    return load_scenario("default", mesh_n=N)


@pytest.fixture(scope="module")
def plans(coarse, tmp_path_factory):
    mp = pytest.MonkeyPatch()
    mp.setenv("F1_MARL_CACHE", str(tmp_path_factory.getbasetemp() / "cache"))
    try:
        return solo_plans(coarse)
    finally:
        mp.undo()


def _now(plan, k: int, dv: float = 0.0) -> CarNow:
    x = dict(zip(STATE_NAMES, plan.solution.states[:, k], strict=True))
    return CarNow(
        x["t"],
        x["v"] + dv,
        x["y"],
        x["phi"],
        x["E_b"],
        x["E_f"],
        x["E_K2ES"],
        float(plan.state("E_b")[0]),
    )


def test_window_from_the_plan_reproduces_the_plan_to_the_line(coarse, plans) -> None:
    """A car alone from its plan's state at a node, on a window to the line, finds its
    plan's lap again; and the plan's costate of v is the finite difference of it."""
    builds = window_builds(coarse)
    plan = plans["A"]
    k0 = 50
    window = window_at(k0, 200, coarse.mesh().n)
    assert window.k_end == coarse.mesh().n - 1
    ends = []
    for dv in (0.0, 0.2):
        now = _now(plan, k0, dv)
        result = solve_window_single(
            builds,
            "A",
            window,
            now,
            plan,
            {"B": absent(now, window)},
            plan_guess(plan, window, now),
        )
        assert result.success, result.status
        ends.append(result.cars["A"].states[STATE_NAMES.index("t"), -1])
    assert ends[0] == pytest.approx(plan.state("t")[-1], abs=1e-5)
    slope = (ends[1] - ends[0]) / 0.2
    assert slope == pytest.approx(plan.value["v"][k0], rel=0.05, abs=2e-4)


def test_window_nash_converges_and_replays_in_the_env(coarse, plans) -> None:
    """The window game from the race's start converges, and its controls replayed in
    the env from the same start give its states (the one model)."""
    builds = window_builds(coarse)
    mesh = coarse.mesh()
    window = window_at(0, 20, mesh.n)
    nows = {c: _now(plans[c], 0) for c in coarse.car_names}
    nows["B"] = CarNow(**{**nows["B"].__dict__, "t": nows["B"].t})
    guesses = {c: plan_guess(plans[c], window, nows[c]) for c in coarse.car_names}
    result = solve_window_nash(builds, window, nows, plans, guesses)
    assert result.success, result.status
    env = F1RacingEnv(coarse, action_mode="physical", track_limits="ignore", collisions="ignore")
    starts = {
        c: {"t": nows[c].t, "v": nows[c].v, "y": nows[c].y, "phi": nows[c].phi, "E_b": nows[c].E_b}
        for c in coarse.car_names
    }
    obs, infos = env.reset(options={"start": starts})
    policies = {c: ReplayPolicy(result.cars[c]) for c in coarse.car_names}
    for _ in range(window.n_nodes - 1):
        obs, _, _, _, infos = env.step({a: policies[a](obs[a], infos[a]) for a in env.agents})
    for c in coarse.car_names:
        solved = result.cars[c].states[:, -1]
        driven = np.array([infos[c]["state"][k] for k in STATE_NAMES])
        assert driven[STATE_NAMES.index("t")] == pytest.approx(
            solved[STATE_NAMES.index("t")], abs=1e-4
        )
        assert driven[STATE_NAMES.index("v")] == pytest.approx(
            solved[STATE_NAMES.index("v")], abs=1e-2
        )


def test_a_window_game_stops_at_its_deadline_with_the_last_responses(coarse, plans) -> None:
    """No best response starts after the deadline: one already past gives no
    responses, one that passes during the first response stops the sweeps there (timed
    out, not converged, the responses so far kept); sweeps that run out without the
    KKT stage leave every car's last response, not converged and not failed."""
    builds = window_builds(coarse)
    window = window_at(0, 20, coarse.mesh().n)
    nows = {"A": _now(plans["A"], 0), "B": CarNow(**{**_now(plans["B"], 0).__dict__, "t": 0.3})}
    guesses = {c: plan_guess(plans[c], window, nows[c]) for c in coarse.car_names}
    past = solve_window_nash(builds, window, nows, plans, guesses, deadline=0.0)
    assert past.timed_out and not past.success and past.cars == {}
    calls: list[str] = []
    solve = horizon.WindowResponse.solve
    deadline = [np.inf]

    def counted(self, *args, **kwargs):
        calls.append(self.car)
        out = solve(self, *args, **kwargs)
        time.sleep(max(0.0, deadline[0] - time.perf_counter()) if np.isfinite(deadline[0]) else 0)
        return out

    mp = pytest.MonkeyPatch()
    mp.setattr(horizon.WindowResponse, "solve", counted)
    mp.setattr(horizon, "_change", lambda old, new, tol: 2.0)  # never converges
    try:
        deadline[0] = time.perf_counter() + 0.2
        cut = solve_window_nash(builds, window, nows, plans, guesses, deadline=deadline[0])
        assert calls == ["A"]
        assert cut.timed_out and not cut.success and set(cut.cars) == {"A"}
        calls.clear()
        deadline[0] = np.inf
        out = solve_window_nash(builds, window, nows, plans, guesses, sweeps=2, kkt=False)
    finally:
        mp.undo()
    assert calls == ["A", "B", "A", "B"]
    assert not out.success and not out.timed_out and not out.response_failed
    assert set(out.cars) == {"A", "B"}


def test_the_car_behind_keeps_clear_of_the_car_ahead(coarse, plans) -> None:
    nows = {"A": _now(plans["A"], 0), "B": CarNow(**{**_now(plans["B"], 0).__dict__, "t": 0.5})}
    assert keep_clear("A", nows) == {"B": 0.0}
    assert keep_clear("B", nows) == {"A": 1.0}


@pytest.mark.parametrize(
    "spec",
    [
        "mpc-nash:H=abc",
        "mpc-nash:depth=3",
        "mpc:H=400,every=500",
        "mpc:H=1e6",
        "mpc-nash:every=-1",
        "mpc:sweeps=1.5",
        "mpc-nash:budget_s=-1",
        "mpc-nash:budget_s=nan",
    ],
)
def test_bad_options_are_spec_errors(coarse, spec) -> None:
    with pytest.raises(PolicySpecError, match="policy spec"):
        resolve(spec, "A", coarse)


def test_mpc_nash_finishes_a_race_and_reports_its_solves(coarse) -> None:
    drivers = resolve_all({"A": "mpc-nash:H=400", "B": "mpc-nash:H=400"}, coarse)
    out = evaluate_drivers(drivers, coarse, episodes=1, seed=3, reference=False)
    for car in ("A", "B"):
        entry = out["cars"][car]
        assert entry["finish_rate"] == 1.0, entry["retired"]
        assert entry["replans"] >= 2
        kinds = entry["fallback_kinds"]
        assert entry["fallbacks"] == sum(kinds.values())
        # an unconverged game's last best response may be driven; no solve failed
        assert kinds["previous"] == kinds["plan"] == 0, kinds
        times = entry["solve_s"]
        assert 0 < times["median"] <= times["p95"] <= times["max"]


def test_a_failed_solve_takes_the_fallback_and_is_counted(coarse, monkeypatch) -> None:
    driver = resolve("mpc:H=400,every=200", "A", coarse)

    def failing(builds, car, window, *args, **kwargs):
        return horizon.WindowResult(window, {}, False, "Forced_Failure", 0.0, 0)

    monkeypatch.setattr("f1_marl.drivers.mpc.solve_window_single", failing)
    drivers = {"A": driver, "B": resolve("centerline", "B", coarse)}
    out = evaluate_drivers(drivers, coarse, episodes=1, seed=3, reference=False)
    entry = out["cars"]["A"]
    assert entry["fallbacks"] == entry["replans"] > 0
    assert entry["fallback_kinds"]["plan"] == entry["fallbacks"]  # no window ever held


def test_the_closed_loop_drivers_are_not_batched_opponents(coarse) -> None:
    from f1_marl.drivers.specs import batched_drivers

    with pytest.raises(PolicySpecError, match="mpc-nash drives one race at a time"):
        batched_drivers({"A": "mpc-nash"}, coarse)
