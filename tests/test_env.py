"""The PettingZoo environment: API, seeding, determinism, validation, ends, rewards,
laps, rendering."""

from __future__ import annotations

import functools
import math
import os
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test

import f1_marl
from f1_marl.drivers.policies import CenterlinePolicy
from f1_marl.env import F1RacingEnv, Penalties, parallel_env
from f1_marl.env.spaces import observe_batch, observe_race
from f1_marl.errors import EnvArgumentError, ResetNeededError
from f1_marl.physics import (
    MATH,
    STATE_NAMES,
    Control,
    State,
    envelope_cap,
    envelope_usage,
    propulsive_power,
    split_longitudinal_force,
)
from f1_marl.sim import initial_state, scalar

COARSE = {"mesh_n": 120}


def _env(**kwargs) -> F1RacingEnv:
    return parallel_env(**{**COARSE, **kwargs})


@functools.cache
def _shared_env() -> F1RacingEnv:
    return _env()


def _drive(env: F1RacingEnv, policy, seed: int = 0, options=None):
    """One episode: lists of (obs, rewards, terms, truncs, infos) per step."""
    obs, infos = env.reset(seed=seed, options=options)
    out = []
    while env.agents:
        result = env.step({a: policy(a, obs[a], infos[a]) for a in env.agents})
        obs, infos = result[0], result[4]
        out.append(result)
    return out


def _centerline(env: F1RacingEnv):
    pols = {a: CenterlinePolicy(env.scenario, a) for a in env.possible_agents}
    return lambda a, o, i: pols[a](o, i)


def test_pettingzoo_parallel_api() -> None:
    parallel_api_test(_env(), num_cycles=200)
    parallel_api_test(_env(track_limits="wall", laps=2), num_cycles=300)


def test_pettingzoo_parallel_seed() -> None:
    parallel_seed_test(lambda: _env())


def test_pettingzoo_aec_api() -> None:
    api_test(f1_marl.env(**COARSE), num_cycles=60)


def test_entry_points() -> None:
    assert isinstance(f1_marl.parallel_env(**COARSE), F1RacingEnv)
    assert f1_marl.env(**COARSE).unwrapped.metadata["name"] == "f1_marl_racing_v0"


def test_same_seed_same_actions_whole_episodes_identical() -> None:
    def run():
        env = _env(track_limits="wall")
        rng = np.random.default_rng(5)
        record = []
        for episode in range(3):
            obs, _ = env.reset(seed=11 + episode)
            record.append(np.concatenate(list(obs.values())))
            while env.agents:
                actions = {a: rng.uniform(-0.4, 0.4, 4).astype(np.float32) for a in env.agents}
                obs, rew, _, _, _ = env.step(actions)
                record.append(np.concatenate(list(obs.values()) + [np.array(list(rew.values()))]))
        return record

    first, second = run(), run()
    assert len(first) == len(second) > 10
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)


def test_reset_randomizes_the_start_within_the_scenarios_ranges() -> None:
    env = _env()
    starts = []
    for seed in range(12):
        _, infos = env.reset(seed=seed)
        starts.append([infos[a]["state"][k] for a in env.agents for k in ("t", "y", "E_b")])
    starts = np.array(starts)
    b = env.scenario.car("B")
    assert np.all((starts[:, 3] >= b.t_init_range[0]) & (starts[:, 3] <= b.t_init_range[1]))
    assert np.all(np.abs(starts[:, [1, 4]]) <= 1.0)
    assert np.all((starts[:, [2, 5]] >= 1.8e6) & (starts[:, [2, 5]] <= 2.2e6))
    assert np.all(starts[:, 0] == 0.0)  # A has no t_init range
    assert len({tuple(row) for row in starts.round(9)}) == 12
    _, again = env.reset(seed=3)
    assert [again[a]["state"]["t"] for a in env.agents] == starts[3, [0, 3]].tolist()
    _, fixed = env.reset(seed=3, options={"start": {"B": {"t": 0.6, "v": 50.0, "y": -0.5}}})
    assert (fixed["B"]["state"]["t"], fixed["B"]["state"]["v"], fixed["B"]["state"]["y"]) == (
        0.6,
        50.0,
        -0.5,
    )


def test_spaces_are_cached_and_agents_emptied_and_picklable() -> None:
    env = _env(track_limits="wall")
    assert env.observation_space("A") is env.observation_space("A")
    assert env.action_space("B") is env.action_space("B")
    obs, infos = env.reset(seed=0)
    assert set(obs) == set(infos) == {"A", "B"}
    for _ in range(5):
        env.step({a: np.full(4, 0.1, np.float32) for a in env.agents})
    clone = pickle.loads(pickle.dumps(env))
    actions = {a: np.array([0.3, 0.2, -1.0, 0.05], np.float32) for a in env.agents}
    o1, r1, *_ = env.step(actions)
    o2, r2, *_ = clone.step(actions)
    assert r1 == r2 and all(np.array_equal(o1[a], o2[a]) for a in o1)
    steps = _drive(env, _centerline_normalized(env))
    assert env.agents == [] and steps[-1][2] == {"A": True, "B": True}
    with pytest.raises(ResetNeededError, match="race is over"):
        env.step({a: np.zeros(4, np.float32) for a in env.possible_agents})
    with pytest.raises(ResetNeededError, match="call reset"):
        _env().step({"A": np.zeros(4, np.float32)})  # never started


def _centerline_normalized(env: F1RacingEnv):
    """Normalized actions that follow the centerline slowly (lateral 0)."""
    return lambda a, o, i: np.array([-0.6, 0.0, -1.0, 0.0], np.float32)


@pytest.mark.parametrize(
    ("actions", "match"),
    [
        ({"A": [0.0, 0.0, 0.0, float("nan")], "B": [0.0] * 4}, "'A' is not finite"),
        ({"A": [0.0] * 3, "B": [0.0] * 4}, r"'A' must have shape \(4,\)"),
        ({"A": [0.0] * 4, "B": [[0.0] * 4]}, r"'B' must have shape"),
        ({"A": [0.0] * 4, "B": [0.0, 1.5, 0.0, 0.0]}, r"'B' is outside \[-1, 1\] in \['mguk'\]"),
        ({"A": [0.0] * 4, "B": ["fast"] * 4}, "'B' is not numeric"),
        ({"A": [0.0] * 4}, r"no action for agent\(s\) \['B'\]"),
        ({"A": [0.0] * 4, "B": [0.0] * 4, "C": [0.0] * 4}, r"agent\(s\) \['C'\] that are not"),
    ],
)
def test_bad_actions_raise_naming_the_agent(actions, match) -> None:
    env = _env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(actions)


@settings(max_examples=60, deadline=None)
@given(
    action=st.lists(
        st.floats(allow_nan=True, allow_infinity=True, width=32), min_size=0, max_size=6
    )
)
def test_any_bad_action_raises_a_value_error_naming_the_agent(action) -> None:
    env = _shared_env()
    env.reset(seed=0)
    arr = np.array(action, dtype=np.float32)
    valid = arr.shape == (4,) and bool(np.all(np.isfinite(arr))) and bool(np.all(np.abs(arr) <= 1))
    if valid:
        env.step({"A": arr, "B": np.zeros(4, np.float32)})
    else:
        with pytest.raises(ValueError, match="agent 'B'"):
            env.step({"A": np.zeros(4, np.float32), "B": arr})


def test_clip_actions_option_and_physical_mode_projection() -> None:
    env = _env(clip_actions=True)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"A": np.array([2.0, 0.0, -1.0, 0.0]), "B": np.zeros(4)})
    assert infos["A"]["controls"]["P_f"] == pytest.approx(env.model.cars[0].P_f_max)
    env = _env(action_mode={"A": "physical"})
    assert env.action_space("A").shape == (5,) and env.action_space("B").shape == (4,)
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"A": np.array([2e6, 0.0, 0.0, 1e4, 0.0]), "B": np.zeros(4)})
    assert infos["A"]["projections"]["P_f"] == pytest.approx(2e6 - env.model.cars[0].P_f_max)
    assert "P_K2ES" in infos["A"]["projections"]
    assert infos["A"]["controls"]["P_K2ES"] == 0.0


def test_time_reward_sums_to_minus_the_lap_time() -> None:
    env = _env(action_mode="physical", penalties=Penalties(battery_s_per_MJ=0.0))
    steps = _drive(env, _centerline(env), seed=2)
    final = steps[-1][4]
    for a in env.possible_agents:
        assert final[a]["finished"] and final[a]["retired"] is None
        total = sum(s[1][a] for s in steps)
        assert total == pytest.approx(-final[a]["lap_times"][0], abs=1e-9)
        assert sum(final[a]["sector_times"]) == pytest.approx(final[a]["lap_times"][0])
        assert len(final[a]["sector_times"]) == 3


def test_competitive_reward_is_zero_sum_for_two_cars() -> None:
    no_penalty = Penalties(battery_s_per_MJ=0.0)  # penalties are each car's own
    env = _env(action_mode="physical", reward="competitive", penalties=no_penalty)
    steps = _drive(env, _centerline(env), seed=2)
    for _, rewards, *_ in steps:
        assert sum(rewards.values()) == pytest.approx(0.0, abs=1e-12)


def test_two_laps_reset_the_budgets_and_time_each_lap() -> None:
    env = _env(action_mode="physical", laps=2, sectors=2)
    steps = _drive(env, _centerline(env), seed=0)
    assert len(steps) == 2 * env.model.steps_per_lap
    line = steps[env.model.steps_per_lap - 1][4]["A"]
    assert line["node"] == 0 and line["lap"] == 1 and line["state"]["E_f"] == 0.0
    final = steps[-1][4]["A"]
    assert len(final["lap_times"]) == 2 and len(final["sector_times"]) == 4
    assert final["lap_times"][1] < final["lap_times"][0] + 1.0


def test_battery_penalty_at_the_line() -> None:
    scenario = f1_marl.load_scenario("default", **COARSE).with_car("A", dE_b_target=1e6)
    env = F1RacingEnv(scenario, action_mode="physical", penalties=Penalties(battery_s_per_MJ=7.0))
    steps = _drive(env, _centerline(env), seed=0, options={"start": {"A": {"E_b": 2e6}}})
    info = steps[-1][4]["A"]
    short = 2e6 + 1e6 - info["state"]["E_b"]
    rewards = [s[1]["A"] for s in steps]
    assert short > 0.5e6
    assert sum(rewards) == pytest.approx(-info["lap_times"][0] - 7.0 * short / 1e6, abs=1e-9)


def test_leaving_the_track_ends_the_car_walls_keep_it() -> None:
    steer = lambda a, o, i: np.array([0.0, 0.0, -1.0, 1.0 if a == "A" else 0.0], np.float32)  # noqa: E731
    env = _env()
    steps = _drive(env, steer, seed=0)
    ends = {a: s[4][a] for s in steps for a in s[4] if s[2][a]}
    assert ends["A"]["retired"] == "off_track" and ends["A"]["off_track"]
    out_step = next(k for k, s in enumerate(steps) if s[2].get("A"))
    reward = steps[out_step][1]["A"]
    pen = env.penalties
    assert reward < -pen.retire_s
    assert "A" not in steps[out_step + 1][0]
    walls = _env(track_limits="wall")
    steps = _drive(walls, steer, seed=0)
    assert any(s[4]["A"]["wall"] for s in steps if "A" in s[4])
    assert all(s[4]["A"]["retired"] != "off_track" for s in steps if "A" in s[4])


def test_collision_terminates_both_cars_or_is_penalized() -> None:
    start = {"A": {"t": 0.0, "y": 0.0}, "B": {"t": 0.06, "y": 0.0}}
    slow = lambda a, o, i: np.array([-0.5, 0.0, -1.0, 0.0], np.float32)  # noqa: E731
    env = _env()
    obs, infos = env.reset(seed=0, options={"start": start})
    _, rewards, terms, _, infos = env.step({a: slow(a, obs[a], infos[a]) for a in env.agents})
    assert terms == {"A": True, "B": True}
    assert infos["A"]["retired"] == infos["B"]["retired"] == "collision"
    env = _env(collisions="penalize", penalties=Penalties(collision_s=2.0))
    obs, infos = env.reset(seed=0, options={"start": start})
    _, rewards, terms, _, infos = env.step({a: slow(a, obs[a], infos[a]) for a in env.agents})
    assert terms == {"A": False, "B": False} and infos["B"]["collision"]
    assert rewards["B"] == pytest.approx(-infos["B"]["state"]["t"] + 0.06 - 2.0)


def test_truncation_by_step_limit() -> None:
    env = _env(max_steps=7)
    obs, _ = env.reset(seed=0)
    for _ in range(7):
        _, _, terms, truncs, _ = env.step(
            {a: np.array([-0.5, 0, -1, 0], np.float32) for a in env.agents}
        )
    assert truncs == {"A": True, "B": True} and not any(terms.values()) and env.agents == []


def test_scalar_and_batched_observations_agree() -> None:
    env = _env()
    _, _ = env.reset(seed=4)
    for _ in range(9):
        env.step({a: np.array([0.2, 0.3, -1.0, 0.0], np.float32) for a in env.agents})
    race = env._race
    wake_now = scalar.wake(env.model, race)
    one = observe_race(env.model, env.layout, race, wake_now, env._E_b_target)
    cols = dict(zip(STATE_NAMES, np.array(race.cars).T[:, None, :], strict=True))
    batch = initial_state(env.model, 1, **{k: cols[k] for k in ("v", "y", "phi", "t", "E_b")})
    batch = batch._replace(
        E_f=cols["E_f"], E_K2ES=cols["E_K2ES"], node=np.array([race.node]), lap=np.array([race.lap])
    )
    c = np.array(wake_now).T[:, None, :]
    batched = observe_batch(
        env.model, env.layout, batch, c[0], c[1], np.array(env._E_b_target)[None, :]
    )
    np.testing.assert_allclose(np.stack(one), batched[0], rtol=1e-6, atol=1e-6)
    assert len(env.layout.names) == env.observation_space("A").shape[0] == 39


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.floats(0.05, 1.0), walls=st.booleans())
def test_random_actions_keep_states_finite_and_within_their_limits(seed, scale, walls) -> None:
    env = _env(track_limits="wall" if walls else "terminate")
    rng = np.random.default_rng(seed)
    for episode in range(2):
        obs, infos = env.reset(seed=seed + episode)
        while env.agents:
            actions = {a: (scale * rng.uniform(-1, 1, 4)).astype(np.float32) for a in env.agents}
            prev = {a: infos[a] for a in env.agents}
            obs, rewards, terms, truncs, infos = env.step(actions)
            for a, info in infos.items():
                p = env.model.cars[env._index[a]]
                x = State(**info["state"])
                assert all(math.isfinite(v) for v in x) and math.isfinite(rewards[a])
                assert np.all(np.isfinite(obs[a])) and env.observation_space(a).contains(obs[a])
                assert -p.tol_E_b <= x.E_b <= p.E_b_max + p.tol_E_b
                assert x.E_f <= p.E_f_max + p.tol_E_f and x.E_K2ES <= p.E_K2ES_max + p.tol_E_K2ES
                assert x.v >= p.v_min and abs(x.phi) <= p.phi_max
                assert not info["infeasible"]
                u = Control(**info["controls"])
                x0 = State(**prev[a]["state"])
                F = propulsive_power(u.P_f, u.P_k, u.P_brk, p) / x0.v
                c_z = info["wake"]["C_z"]
                use = envelope_usage(x0.v, u.a_lat, *split_longitudinal_force(F, MATH), p, c_z)
                assert max(use) <= envelope_cap(c_z, p) + p.tol_envelope


def test_render_rgb_array_and_lazy_matplotlib() -> None:
    env = _env(render_mode="rgb_array", action_mode="physical")
    pols = _centerline(env)
    obs, infos = env.reset(seed=0)
    for _ in range(30):
        obs, _, _, _, infos = env.step({a: pols(a, obs[a], infos[a]) for a in env.agents})
    frame = env.render()
    assert frame.shape == (675, 1200, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # not blank
    env.close()
    with pytest.raises(ValueError, match="render_mode"):
        _env().render()
    code = (
        "import sys, numpy as np, f1_marl.env as E; e = E.parallel_env(mesh_n=120); "
        "e.reset(seed=0); e.step({a: np.zeros(4, np.float32) for a in e.agents}); "
        "print('matplotlib' in sys.modules, 'stable_baselines3' in sys.modules)"
    )
    root = Path(__file__).resolve().parents[1]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]),
    }
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env, cwd=root
    )
    assert out.stdout.split() == ["False", "False"]


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="reward"):
        _env(reward="fastest")
    with pytest.raises(ValueError, match="action_mode"):
        _env(action_mode="joystick")
    with pytest.raises(TypeError, match="unknown argument"):
        _env(lapz=2)
    with pytest.raises(ValueError, match="unknown agent"):
        _env().reset(options={"start": {"Z": {"t": 0.0}}})


def test_lossless_gearbox_solves_a_lap_and_runs_in_the_env() -> None:
    """a_g = 0 (a valid model: no gearbox loss) passes through the solver's guess, the
    scripted policy and the simulator (the guess used to divide by -4 a_g)."""
    from f1_marl.env.replay import replay_solution
    from f1_marl.games.single import solve_single

    lossy = f1_marl.load_scenario("default", mesh_n=60)
    scenario = lossy
    for car in scenario.car_names:
        scenario = scenario.with_car(car, a_g=0.0)
    solo = solve_single(scenario)
    assert solo.converged
    assert solo.lap_times()["A"] < solve_single(lossy).lap_times()["A"]  # no loss: faster
    report = replay_solution(solo)
    assert abs(report["lap_time_error_s"]) < 1e-3 and report["projections"] == 0
    # the scripted driver needs the finer mesh of these tests to stay on the track
    env = _env(scenario=scenario, action_mode="physical")
    steps = _drive(env, _centerline(env), seed=0)
    last = steps[-1][4]
    assert all(info["finished"] for info in last.values()), last


@pytest.mark.parametrize(
    "start, match",
    [
        ({"A": {"phi": 3.0}}, r"'phi' of agent 'A' is 3.0 rad .*\[-1, 1\]"),
        ({"B": {"y": 1000.0}}, r"'y' of agent 'B' is 1000.0 m .*track limits"),
        ({"A": {"y": -9.0}}, r"'y' of agent 'A'"),
        ({"A": {"v": 5.0}}, r"'v' of agent 'A' is 5.0 m/s .*\(5, 150\]"),
        ({"A": {"v": 1e6}}, r"'v' of agent 'A' is 1000000.0"),
        ({"A": {"v": -3.0}}, r"'v' of agent 'A'"),
        ({"B": {"E_b": 1e9}}, r"'E_b' of agent 'B' is 1000000000.0 J .*\[0, 4e\+06\]"),
        ({"B": {"E_b": -1.0}}, r"'E_b' of agent 'B'"),
        ({"A": {"t": math.nan}}, r"'t' of agent 'A' is nan s .*finite"),
        ({"A": {"t": math.inf}}, r"'t' of agent 'A' is inf"),
        ({"A": {"phi": math.nan}}, r"'phi' of agent 'A' is nan"),
    ],
)
def test_start_values_are_checked_against_the_models_limits(start, match) -> None:
    with pytest.raises(EnvArgumentError, match=match) as err:
        _shared_env().reset(seed=0, options={"start": start})
    assert "options['start']" in str(err.value)  # names where the value came from


def test_start_values_within_the_limits_are_taken_exactly() -> None:
    env = _shared_env()
    p = env.model.vehicles[0]
    start = {"A": {"v": p.v_min + 0.5, "phi": -p.phi_max, "E_b": 0.0, "t": -3.0}}
    _, infos = env.reset(seed=0, options={"start": start})
    state = infos["A"]["state"]
    assert (state["v"], state["phi"], state["E_b"], state["t"]) == (
        p.v_min + 0.5,
        -p.phi_max,
        0.0,
        -3.0,
    )


@pytest.mark.parametrize(
    "options, match",
    [
        ({"strat": {"A": {}}}, r"unknown reset option 'strat'; accepted: \['start'\] .*'start'\?"),
        ([("start", {})], r"options must be None or a dict"),
        ({"start": [1.0, 2.0]}, r"options\['start'\] must be a dict agent"),
        ({"start": {"A": 3.0}}, r"options\['start'\]\['A'\] must be a dict key -> value"),
        ({"start": {"A": {"v": "fast"}}}, r"\['A'\]\['v'\] must be a real number \(m/s\)"),
        ({"start": {"A": {"v": None}}}, r"\['A'\]\['v'\] must be a real number"),
        ({"start": {"A": {"speed": 50.0}}}, r"unknown key\(s\) \['speed'\]; known"),
        ({"start": {"Z": {"t": 0.0}}}, r"unknown agent\(s\) \['Z'\]"),
    ],
)
def test_bad_reset_options_name_what_is_wrong(options, match) -> None:
    with pytest.raises(EnvArgumentError, match=match):
        _shared_env().reset(seed=0, options=options)


def test_a_foreign_reset_option_is_ignored_with_a_warning() -> None:
    with pytest.warns(UserWarning, match=r"unknown reset option 'render_fps'.*ignored"):
        _shared_env().reset(seed=0, options={"render_fps": 30})


@pytest.mark.parametrize("seed", ["abc", 1.5, -1, True, [1, 2]])
def test_bad_seeds_raise_a_clear_error(seed) -> None:
    with pytest.raises(EnvArgumentError, match=r"seed must be None or an integer >= 0"):
        _shared_env().reset(seed=seed)
    _shared_env().reset(seed=np.int64(7))  # numpy integers are seeds too


@pytest.mark.parametrize(
    "kwargs",
    [{"reward": "speed"}, {"track_limits": "bounce"}, {"collisions": "x"}, {"max_steps": 0}],
)
def test_bad_env_arguments_are_domain_errors(kwargs):
    from f1_marl.env import parallel_env
    from f1_marl.env.vec_env import F1VecEnv
    from f1_marl.errors import EnvArgumentError

    name = next(iter(kwargs))
    with pytest.raises(EnvArgumentError, match=name):
        parallel_env(**kwargs)
    with pytest.raises(EnvArgumentError, match=name):
        F1VecEnv(n_races=2, **kwargs)


NON_REAL_ACTIONS = [
    np.array([0.0, 0.0, 0.5j, 0.0]),  # complex: numpy would drop the imaginary part
    [0.0, 0.0, 1j, 0.0],
    np.array([0.1, 0.0, -1.0, 0.0], dtype=object),
    np.array(["0.1", "0", "-1", "0"]),
    np.array([True, False, False, False]),
]


@pytest.mark.parametrize("action", NON_REAL_ACTIONS, ids=["complex", "list", "object", "str", "b"])
def test_non_real_actions_are_refused_naming_the_agent(action) -> None:
    env = _shared_env()
    env.reset(seed=0)
    with pytest.raises(EnvArgumentError, match=r"action of agent 'B' is (complex|not numeric)"):
        env.step({"A": np.zeros(4, np.float32), "B": action})
    aec = f1_marl.env(**COARSE)
    aec.reset(seed=0)
    with pytest.raises(EnvArgumentError, match="action of agent 'A'"):
        aec.step(action)  # on A's own turn, not when the last car acts


def test_aec_env_raises_reset_needed_out_of_turn() -> None:
    aec = f1_marl.env(**COARSE)
    with pytest.raises(ResetNeededError, match="never reset"):
        aec.step(np.zeros(4, np.float32))
    aec.reset(seed=0)
    wild = np.array([0.0, 0.0, -1.0, 1.0], np.float32)  # both cars steer off the track
    while aec.agents:
        agent = aec.agent_selection
        done = aec.terminations[agent] or aec.truncations[agent]
        if done:
            with pytest.raises(EnvArgumentError, match=f"agent {agent!r} is done"):
                aec.step(wild)
        aec.step(None if done else wild)
    with pytest.raises(ResetNeededError, match="race is over"):
        aec.step(None)
    with pytest.raises(ResetNeededError, match="race is over"):
        aec.step(wild)
    aec.reset(seed=1)  # a new race steps again
    aec.step(np.zeros(4, np.float32))


def test_numeric_infos_hold_the_dict_infos_content_as_flat_numbers() -> None:
    from f1_marl.env.numeric_infos import NumericInfos

    kwargs = {"track_limits": "wall", "laps": 2, "action_mode": "physical"}
    rich, flat = _env(**kwargs), _env(infos="numeric", **kwargs)
    assert rich.info_layout == "dict" and flat.info_layout == "numeric"
    drivers = {a: CenterlinePolicy(rich.scenario, a) for a in rich.possible_agents}
    options = {"start": {"B": {"t": 0.4}}}
    (_, infos), (_, numbers) = (
        rich.reset(seed=3, options=options),
        flat.reset(seed=3, options=options),
    )
    keys = flat.numeric_infos.keys
    assert len(keys) == len(set(keys))
    while rich.agents:
        for a, info in infos.items():
            n = numbers[a]
            assert tuple(n) == keys  # the same keys, in order, for every agent and step
            assert all(type(v) in (float, int, bool) for v in n.values())
            assert [n[f"state_{x}"] for x in STATE_NAMES] == list(info["state"].values())
            assert (n["s"], n["node"], n["lap"]) == (info["s"], info["node"], info["lap"])
            assert (n["wake_C_x"], n["wake_C_z"]) == (info["wake"]["C_x"], info["wake"]["C_z"])
            assert all(n[f"controls_{u}"] == v for u, v in info["controls"].items())
            assert all(n[f"projection_{k}"] == v for k, v in info["projections"].items())
            assert n["retired"] == (info["retired"] is not None)
            assert n["laps_timed"] == len(info["lap_times"])
            assert [n[f"lap_time_{k + 1}"] for k in range(n["laps_timed"])] == list(
                info["lap_times"]
            )
            for car in rich.possible_agents:
                assert n[f"gap_racing_{car}"] == (car in info["gaps"])
                if car in info["gaps"]:
                    assert (n[f"gap_t_{car}"], n[f"gap_y_{car}"]) == info["gaps"][car]
            for flag in ("infeasible", "off_track", "wall", "collision", "finished"):
                assert n[flag] == info[flag]
        actions = {a: drivers[a](None, infos[a]) for a in rich.agents}
        *_, infos = rich.step(actions)
        *_, numbers = flat.step(actions)
    assert all(
        n["finished"] and n["laps_timed"] == 2 and n["sectors_timed"] == 6 for n in numbers.values()
    )
    assert all(n["lap_time_2"] > 0 for n in numbers.values())
    with pytest.raises(KeyError, match="'surprise' has no numeric form"):
        NumericInfos(("A",), 1, 3, False).flatten({"surprise": 1})


def test_numeric_infos_in_every_view_and_a_bad_layout_is_named() -> None:
    from f1_marl.env import SingleCarEnv

    with pytest.raises(
        EnvArgumentError, match=r"infos must be one of \['dict', 'numeric'\], got 'flat'"
    ):
        _env(infos="flat")
    with pytest.raises(EnvArgumentError, match="infos must be one of"):
        SingleCarEnv(infos=None, **COARSE)
    api_test(f1_marl.env(infos="numeric", **COARSE), num_cycles=20)
    single = SingleCarEnv(infos="numeric", **COARSE)
    _, info = single.reset(seed=0)
    assert tuple(info) == single.env.numeric_infos.keys
    *_, info = single.step(np.zeros(4, np.float32))  # the centerline opponent reads dict infos
    assert info["node"] == 1 and info["gap_racing_A"] is True
