"""The ``"plan"`` action map (f1_marl.rl.plan_map): residuals around each car's solo
optimum, tracked. On the default scenario at a coarse mesh (one solo solve per car,
cached in the module's folder: seconds)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from f1_marl.env.vec_env import F1VecEnv  # noqa: E402
from f1_marl.errors import EnvArgumentError  # noqa: E402
from f1_marl.rl.actions import LineLaw, env_action_mode, to_env_actions  # noqa: E402
from f1_marl.rl.plan_map import (  # noqa: E402
    PLAN_EDGE_BAND_M,
    offset_goal,
    plan_solutions,
    residual_freedom,
)
from f1_marl.scenario import load_scenario  # noqa: E402

N = 150


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("plans")


@pytest.fixture(autouse=True)
def _cache(cache, monkeypatch):
    monkeypatch.setenv("F1_MARL_CACHE", str(cache))


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("default", mesh_n=N)


def _race(scenario, law, n_races, residual, seed=1, noise=0.0):
    """Run ``n_races`` races of the plan map at a fixed residual (plus Gaussian noise);
    the (retired, race_time) of every learner row."""
    env = F1VecEnv(scenario, n_races, seed=seed, learner_mode="physical")
    obs = env.reset()
    rng = np.random.default_rng(0)
    out: dict[int, tuple] = {}
    for _ in range(5 * N):
        r = np.tile(residual, (obs.shape[0], 1)) + noise * rng.standard_normal((obs.shape[0], 3))
        obs, _, dones, infos = env.step(to_env_actions(r, "plan", obs, law))
        for row, (done, info) in enumerate(zip(dones, infos, strict=True)):
            if done and row not in out:
                out[row] = (info["retired"], info["race_time"], info["finished"])
        if len(out) == obs.shape[0]:
            break
    return [out[r] for r in sorted(out)]


def test_zero_residual_alone_laps_as_the_solver(scenario) -> None:
    alone = scenario.replace(cars=(scenario.car("A"),))
    law = LineLaw.for_scenario(alone, ["A"], mapping="plan")
    from f1_marl.drivers.solutions import replayed_solution

    optimum = replayed_solution("single", "", "A", alone).car("A").lap_time
    plan = plan_solutions(alone, ["A"])[0].car("A").lap_time
    results = _race(alone, law, 4, np.zeros(3))
    for retired, race_time, finished in results:
        assert finished and retired is None
        assert race_time == pytest.approx(plan, rel=2e-4)  # the tracker replays its plan
        assert race_time <= optimum * 1.001  # within 0.1 % of the solo optimum


def test_zero_residual_pair_finishes_every_start(scenario) -> None:
    law = LineLaw.for_scenario(scenario, ["A", "B"], mapping="plan")
    for seed in (1, 2):
        results = _race(scenario, law, 8, np.zeros(3), seed=seed)
        assert all(finished and retired is None for retired, _, finished in results), results


def test_exploration_noise_is_survivable(scenario) -> None:
    """PPO's first residuals (std 0.22 on every axis) do not take the cars off."""
    law = LineLaw.for_scenario(scenario, ["A", "B"], mapping="plan")
    results = _race(scenario, law, 8, np.zeros(3), noise=0.22)
    finished = sum(f for _, _, f in results)
    assert finished >= 0.9 * len(results), results


def test_plan_map_is_physical_and_the_env_checks_its_width(scenario) -> None:
    assert env_action_mode("plan") == "physical" and env_action_mode("racing") == "normalized"
    env = F1VecEnv(scenario, 2, seed=0, learner_mode="physical")
    env.reset()
    with pytest.raises(EnvArgumentError, match=r"physical actions must have shape \(4, 5\)"):
        env.step(np.zeros((4, 4)))
    with pytest.raises(EnvArgumentError, match="learner_mode"):
        F1VecEnv(scenario, 2, learner_mode="pedal")


@settings(max_examples=50, deadline=None)
@given(
    y=st.floats(-4.0, 4.0),
    offset=st.floats(-3.0, 3.0),
    half=st.floats(4.5, 8.0),
)
def test_offset_goal_stays_inside_the_band(y, offset, half) -> None:
    lo, hi = -half, half
    goal = float(offset_goal(np.array(y), np.array(offset), np.array(lo), np.array(hi)))
    # never nearer a limit than the band, unless the plan itself is; never past the plan
    # on the side away from the offset
    assert lo + PLAN_EDGE_BAND_M - 1e-9 <= goal or goal >= y - 1e-9
    assert goal <= hi - PLAN_EDGE_BAND_M + 1e-9 or goal <= y + 1e-9
    assert (goal - y) * offset >= -1e-12
    assert abs(goal - y) <= abs(offset) + 1e-12


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0.0, 1.2), min_size=5, max_size=40))
def test_residual_freedom_fades_before_the_limit(use) -> None:
    use = np.array(use)
    s = np.concatenate([[0.0], np.cumsum(np.full(use.size, 20.0))])
    edge = np.full(s.size, 10.0)
    free = residual_freedom(use, s, edge)
    assert free.shape == use.shape and np.all((free >= 0.0) & (free <= 1.0))
    assert free[-1] == 0.0  # a lap's plan ends free: no residual carried over the line
    assert np.all(free[use >= 1.0] == 0.0)  # none where the plan uses the whole ellipse


def test_an_opponent_that_retires_leaves_the_learners_racing(scenario) -> None:
    """With opponents in the VecEnv, a learner's race goes on when an opponent stops (as
    in the PettingZoo env): a replayed opponent cannot react to a learner off its
    equilibrium line, and its retirement is not the learner's."""

    class Wild:  # full lateral every step: off the track within a few steps
        action_mode = "normalized"
        start = None

        def act(self, observations, nodes):
            return np.tile([1.0, 0.0, -1.0, 1.0], (len(nodes), 1))

    law = LineLaw.for_scenario(scenario, ["B"], mapping="plan")
    env = F1VecEnv(scenario, 3, seed=4, opponents={"A": Wild()}, learner_mode="physical")
    obs = env.reset()
    a_out = None
    for step in range(3 * N):
        obs, _, dones, infos = env.step(to_env_actions(np.zeros((3, 3)), "plan", obs, law))
        if a_out is None and not env.state.active[:, 0].all():
            a_out = step
            assert not dones.any()  # A left the race; B races on
        if dones.all():
            break
    assert a_out is not None and a_out < N // 3
    assert all(info["finished"] and info["retired"] is None for info in infos), infos
