"""RL training, saved models, batched opponents and the RL exploitability (coarse
mesh, a few thousand steps: seconds)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from f1_marl.cli import main  # noqa: E402
from f1_marl.drivers.policies import ReplayPolicy, load_baseline, start_of  # noqa: E402
from f1_marl.drivers.policy_eval import evaluate_drivers  # noqa: E402
from f1_marl.drivers.specs import PolicySpecError, batched_drivers, resolve_all  # noqa: E402
from f1_marl.env.parallel import F1RacingEnv  # noqa: E402
from f1_marl.env.vec_env import F1VecEnv  # noqa: E402
from f1_marl.rl.actions import to_env_actions  # noqa: E402
from f1_marl.rl.config import (  # noqa: E402
    ConfigError,
    TrainConfig,
    config_to_toml,
    load_config,
)
from f1_marl.rl.exploit import approximate_exploitability, seed_gain  # noqa: E402
from f1_marl.rl.saved import LearnedPolicy, load_model, read_meta  # noqa: E402
from f1_marl.rl.train import CHECKPOINT, eval_score, train  # noqa: E402
from f1_marl.scenario import load_scenario  # noqa: E402

TINY = {"n_steps": 32, "batch_size": 128, "n_epochs": 1, "net_arch": [16, 16]}


@pytest.fixture(autouse=True)
def _cache(tmp_path, monkeypatch):
    monkeypatch.setenv("F1_MARL_CACHE", str(tmp_path / "cache"))


def tiny_config(**changes) -> TrainConfig:
    base = dict(
        mesh_n=60,
        n_races=4,
        total_steps=512,
        eval_every=256,
        eval_races=2,
        checkpoint_every=256,
        hyper=TINY,
    )
    return TrainConfig(**{**base, **changes})


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "ppo"
    summary = train(tiny_config(), out, progress=None)
    return out, summary


def test_config_round_trip_and_errors_name_the_field(tmp_path) -> None:
    cfg = tiny_config(opponents={"A": "nash"}, learners=("B",), max_wall_s=60.0)
    path = tmp_path / "c.toml"
    path.write_text(config_to_toml(cfg))
    assert load_config(path) == cfg
    path.write_text("[train]\nn_races = 0\n")
    with pytest.raises(ConfigError, match=r"c.toml: train.n_races must be an integer >= 1"):
        load_config(path)
    path.write_text('[train]\nalgo = "ppo"\n[ppo]\nlearning_rat = 1e-3\n')
    with pytest.raises(ConfigError, match="unknown key.*learning_rat"):
        load_config(path)
    path.write_text('[train]\nalgo = "sac"\n')
    with pytest.raises(ConfigError, match="single_car"):
        load_config(path)
    with pytest.raises(ConfigError, match="no such config"):
        load_config(tmp_path / "missing.toml")


def test_shipped_configs_load() -> None:
    from f1_marl._paths import data_dir

    paths = sorted((data_dir("baselines") / "configs").glob("*.toml"))
    assert len(paths) >= 3
    for path in paths:
        load_config(path)


def test_training_writes_a_complete_model_folder(trained) -> None:
    out, summary = trained
    for name in (
        "model.zip",
        "normalization.npz",
        "vecnormalize.pkl",
        "scenario.json",
        "config.toml",
        "meta.json",
        "eval.csv",
        "learning_curve.png",
    ):
        assert (out / name).is_file(), name
    meta = read_meta(out)
    assert meta["steps"] == summary["steps"] >= 512
    assert meta["versions"]["stable-baselines3"] != "unknown"
    assert meta["action_map"] == "pedal"
    rows = (out / "eval.csv").read_text().strip().splitlines()
    assert rows[0].startswith("steps,wall_s,clean_rate,lead_time_s") and len(rows) >= 3
    assert 0.0 < summary["sim_share"] < 1.0


def test_best_folder_holds_the_best_evaluation(trained) -> None:
    out, _ = trained
    best = read_meta(out / "best")
    rows = (out / "eval.csv").read_text().strip().splitlines()[1:]
    scores = []
    for row in rows:
        v = row.split(",")
        steps, rates, times = int(v[0]), [float(v[4]), float(v[6])], [float(v[5]), float(v[7])]
        scores.append((min(rates), -sum(times) if all(map(math.isfinite, times)) else -math.inf,
                       steps))
    top = max(scores, key=lambda t: (t[0], t[1]))
    first = next(t for t in scores if (t[0], t[1]) == (top[0], top[1]))
    assert best["steps"] == first[2]
    assert (out / "best" / "model.zip").is_file()
    load_model(out / "best", "ppo")


def test_eval_score_orders_finishing_first() -> None:
    fast_crash = {"cars": {"A": {"finish_rate": 0.5, "mean_race_time_s": 40.0}}}
    slow_all = {"cars": {"A": {"finish_rate": 1.0, "mean_race_time_s": 45.0}}}
    faster_all = {"cars": {"A": {"finish_rate": 1.0, "mean_race_time_s": 44.0}}}
    none = {"cars": {"A": {"finish_rate": 0.0, "mean_race_time_s": math.nan}}}
    ranked = sorted([fast_crash, slow_all, none, faster_all], key=lambda r: eval_score(r, ["A"]))
    assert ranked == [none, fast_crash, slow_all, faster_all]


def test_reloaded_model_gives_the_same_actions(trained) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    out, _ = trained
    policy = LearnedPolicy(out, "ppo")
    env = F1VecEnv(load_scenario("default", mesh_n=60), 3, seed=4)
    obs = env.reset()
    for _ in range(5):
        obs, *_ = env.step(policy.predict_batch(obs))
    norm = VecNormalize.load(str(out / "vecnormalize.pkl"), env)
    norm.training = False
    model = load_model(out, "ppo")
    direct, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
    np.testing.assert_array_equal(policy.predict_batch(obs), to_env_actions(direct, "pedal"))
    again = LearnedPolicy(out)
    np.testing.assert_array_equal(again.predict_batch(obs), policy.predict_batch(obs))
    single = policy(obs[1], {})
    assert single.shape == (4,) and np.allclose(single, policy.predict_batch(obs)[1], atol=1e-6)
    with pytest.raises(ValueError, match="trained with 'ppo', not 'sac'"):
        LearnedPolicy(out, "sac")


def test_resume_continues_from_the_checkpoint(tmp_path) -> None:
    out = tmp_path / "run"
    first = train(tiny_config(), out, progress=None)
    state = json.loads((out / CHECKPOINT / "state.json").read_text())
    assert state["steps"] == first["steps"]
    second = train(tiny_config(total_steps=1024), out, resume=True, progress=None)
    assert second["steps"] >= 1024 and second["wall_s"] > first["wall_s"]
    assert load_model(out, "ppo").num_timesteps == second["steps"]
    steps = [int(r.split(",")[0]) for r in (out / "eval.csv").read_text().splitlines()[1:]]
    assert steps == sorted(steps) and steps[-1] == second["steps"] and steps[0] < first["steps"]
    assert (out / "log_1").is_dir()
    with pytest.raises(ValueError, match="nothing to resume"):
        train(tiny_config(), tmp_path / "fresh", resume=True, progress=None)


def test_pedal_mapping() -> None:
    env = to_env_actions(np.array([[1.0, 0.2, 0.0], [-0.5, 0.0, 0.3], [0.0, 0.0, 0.0]]), "pedal")
    np.testing.assert_allclose(env[:, 0], [1.0, -1.0, -1.0])  # throttle
    np.testing.assert_allclose(env[:, 2], [-1.0, 0.0, -1.0])  # brake
    np.testing.assert_allclose(env[:, [1, 3]], [[0.2, 0.0], [0.0, 0.3], [0.0, 0.0]])


def test_vec_env_opponent_replay_matches_the_parallel_env() -> None:
    scenario = load_scenario("default")
    env = F1VecEnv(scenario, 3, seed=1, opponents=batched_drivers({"A": "nash"}, scenario))
    obs = env.reset()
    assert env.num_envs == 3 and env.learners == ("B",) and obs.shape == (3, 39)
    st = env.state
    start_b = {k: float(getattr(st, k)[0, 1]) for k in ("t", "v", "y", "phi", "E_b")}
    nash = load_baseline("nash")
    assert st.t[:, 0] == pytest.approx(nash.car("A").t_init)
    ref = F1RacingEnv(scenario, action_mode={"A": "physical", "B": "normalized"})
    o, infos = ref.reset(options={"start": {"A": start_of(nash, ["A"])["A"], "B": start_b}})
    replay = ReplayPolicy(nash, "A")
    action = np.array([0.3, 0.0, -1.0, 0.0])
    for _ in range(200):
        obs, rewards, dones, vinfos = env.step(np.tile(action, (3, 1)))
        o, r, _, _, infos = ref.step(
            {
                a: replay(o[a], infos[a]) if a == "A" else action.astype(np.float32)
                for a in ref.agents
            }
        )
        seen = vinfos[0]["terminal_observation"] if dones[0] else obs[0]
        np.testing.assert_allclose(seen, o["B"], atol=1e-6)
        assert rewards[0] == pytest.approx(r["B"], abs=1e-5)
        if dones[0]:
            break


def test_vec_env_opponent_errors() -> None:
    scenario = load_scenario("default", mesh_n=60)
    drivers = batched_drivers({"A": "random:1"}, scenario)
    with pytest.raises(ValueError, match="not cars of the scenario"):
        F1VecEnv(scenario, 2, opponents={"C": drivers["A"]})
    with pytest.raises(ValueError, match="at least one car must be a learner"):
        F1VecEnv(scenario, 2, opponents={"A": drivers["A"], "B": drivers["A"]})
    with pytest.raises(PolicySpecError, match="not batched"):
        batched_drivers({"A": "centerline"}, scenario)
    env = F1VecEnv(scenario, 2, opponents=drivers)
    env.reset()
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        env.step(np.zeros((4, 4)))


def test_learner_against_fixed_opponent_trains_evaluates_and_is_exploited(tmp_path) -> None:
    scenario = load_scenario("default", mesh_n=60)
    out = tmp_path / "vs"
    cfg = tiny_config(learners=("B",), opponents={"A": "single"})
    summary = train(cfg, out, progress=None, scenario=scenario)
    assert summary["eval"]["cars"].keys() == {"B"}
    specs = {"A": "single", "B": f"ppo:{out}"}
    drivers = resolve_all(specs, scenario)
    result = evaluate_drivers(drivers, scenario, episodes=2, reference=False)
    assert set(result["cars"]) == {"A", "B"} and result["episodes"] == 2
    exploit = approximate_exploitability(
        drivers,
        "B",
        scenario,
        specs=specs,
        steps=256,
        seeds=(0,),
        n_races=4,
        eval_races=2,
        out=str(tmp_path / "br"),
        hyper=TINY,
    )
    assert exploit["method"] == "rl" and exploit["measure"] == "approximate_exploitability"
    assert exploit["closed_loop_vs_open_loop"] is True
    assert len(exploit["seeds"]) == 1 and (tmp_path / "br" / "seed_0" / "model.zip").is_file()


def test_sac_single_car_trains(tmp_path) -> None:
    cfg = TrainConfig(
        algo="sac",
        single_car="A",
        mesh_n=60,
        n_races=2,
        total_steps=300,
        eval_every=0,
        checkpoint_every=0,
        hyper={"learning_starts": 100, "batch_size": 32, "net_arch": [16]},
    )
    summary = train(cfg, tmp_path / "sac", progress=None)
    policy = LearnedPolicy(tmp_path / "sac", "sac")
    assert summary["steps"] >= 300
    assert policy.predict_batch(np.zeros((2, 35), np.float32)).shape == (2, 4)


def test_cli_train_and_evaluate_a_saved_model(tmp_path, capsys) -> None:
    config = tmp_path / "tiny.toml"
    config.write_text(config_to_toml(tiny_config(eval_every=0)))
    assert main(["train", str(config), "--out", str(tmp_path / "m"), "--quiet", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["steps"] >= 512 and summary["out"] == str(tmp_path / "m")


def test_import_f1_marl_does_not_import_torch() -> None:
    code = (
        "import sys, f1_marl, f1_marl.cli, f1_marl.drivers.specs, f1_marl.drivers.policy_eval, "
        "f1_marl.drivers.exploit, f1_marl.rl.config; assert 'torch' not in sys.modules, 'torch'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_stored_selfplay_baseline_is_a_policy_spec(capsys) -> None:
    from f1_marl._paths import data_dir

    folder = data_dir("baselines") / "ppo-selfplay"
    code = main(
        [
            "evaluate",
            "--policy",
            f"A=ppo:{folder}",
            "--policy",
            f"B=ppo:{folder}",
            "--episodes",
            "1",
            "--no-reference",
            "--quiet",
            "--json",
        ]
    )
    assert code == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["policies"]["A"]["spec"] == f"ppo:{folder}"
    assert read_meta(folder)["steps"] > 1_000_000
    # the racing-map model races the default scenario's laps: slower than the solo
    # optimum (41.05 s), faster than the scripted racing-line pair (46.9 / 48.5 s) it
    # learned residuals of (baselines/README.md)
    for car in "AB":
        assert out["cars"][car]["finish_rate"] == 1.0
        assert 41.0 < out["cars"][car]["mean_lap_time_s"] < 48.5


def test_line_map_geometry_targets_reach_the_limits() -> None:
    from f1_marl.rl.actions import LineLaw

    scenario = load_scenario("default", mesh_n=60)
    law = LineLaw.for_scenario(scenario)
    env = F1VecEnv(scenario, 4, seed=2)
    obs = env.reset().astype(np.float64)
    obs[:, 2] = 0.0  # heading along the centerline: the law sees the offset error alone
    room_right = obs[:, law.room_index] * 10.0
    room_left = obs[:, law.room_index + 1] * 10.0
    v = obs[:, 0] * 100.0
    p = scenario.car("A").params
    grip = (1.0 - obs[:, 10]) * ((p.alpha2 * v + p.alpha1) * v + p.alpha0) / p.m
    L = law.lookahead_m[0]
    for target, error in (
        (1.0, room_right),
        (-1.0, -room_left),
        (0.0, (room_right - room_left) / 2),
    ):
        expected = np.clip(v * v * error / L / L / grip, -1.0, 1.0)
        np.testing.assert_allclose(law.lateral(np.full(len(obs), target), obs), expected)
    assert (law.lateral(np.ones(len(obs)), obs) > 0).all()  # +1: towards the right limit
    assert (law.lateral(-np.ones(len(obs)), obs) < 0).all()
    env_actions = to_env_actions(np.array([[1.0, 0.5, 1.0]] * len(obs)), "line", obs, law)
    np.testing.assert_allclose(env_actions[:, :3], [[1.0, 0.5, -1.0]] * len(obs))
    with pytest.raises(ValueError, match="needs the raw observations"):
        to_env_actions(np.zeros((2, 3)), "line")
    with pytest.raises(ValueError, match="one raw observation per action row"):
        law.lateral(np.zeros(3), obs)
    with pytest.raises(ValueError, match="action map must be one of"):
        to_env_actions(np.zeros((2, 3)), "steer")


def test_line_map_holds_a_target_offset_in_closed_loop() -> None:
    """Target +-0.8 held with the speed kept near 30 m/s: the car settles at 0.8 of the
    half-width on that side (no overshoot past the limits) all along the first 600 m."""
    from f1_marl.rl.actions import LineLaw

    scenario = load_scenario("default", mesh_n=430)  # 120 steps: the first 600 m
    law = LineLaw.for_scenario(scenario)
    env = F1VecEnv(scenario, 2, seed=3)
    obs = env.reset()
    target = np.array([0.8, -0.8, 0.8, -0.8])
    settled = []
    for step in range(120):
        pedal = np.clip(0.5 * (30.0 - obs[:, 0] * 100.0), -1.0, 1.0)
        act = np.stack([pedal, np.zeros(4), target], axis=1)
        obs, _, dones, infos = env.step(to_env_actions(act, "line", obs, law))
        assert not dones.any(), infos
        if step >= 60:
            settled.append(obs[:, 1].copy())  # position between the limits, -1 .. +1
    np.testing.assert_allclose(np.array(settled), np.broadcast_to(target, (60, 4)), atol=0.05)


@pytest.mark.parametrize("mapping", ["line", "racing"])
def test_line_map_is_the_same_in_training_and_evaluation(tmp_path, mapping) -> None:
    from stable_baselines3.common.vec_env import VecNormalize

    from f1_marl.rl.actions import ActionMapError, LineLaw, MappedActions

    out = tmp_path / mapping
    train(tiny_config(action_map=mapping, eval_every=0), out, progress=None)
    assert read_meta(out)["action_map"] == mapping
    policy = LearnedPolicy(out, "ppo")
    scenario = load_scenario("default", mesh_n=60)
    env = F1VecEnv(scenario, 3, seed=5)
    obs = env.reset()
    for _ in range(4):
        obs, *_ = env.step(policy.predict_batch(obs))
    norm = VecNormalize.load(str(out / "vecnormalize.pkl"), env)
    norm.training = False
    direct, _ = load_model(out, "ppo").predict(norm.normalize_obs(obs), deterministic=True)
    law = LineLaw.for_scenario(scenario, mapping=mapping)
    np.testing.assert_array_equal(
        policy.predict_batch(obs), to_env_actions(direct, mapping, obs, law)
    )

    class Recorder(F1VecEnv):
        def step_async(self, actions):
            self.sent = actions
            super().step_async(actions)

    rec = Recorder(scenario, 3, seed=5)
    wrapped = MappedActions(rec, mapping, law)
    raw = wrapped.reset()
    wrapped.step(direct)
    np.testing.assert_array_equal(rec.sent, to_env_actions(direct, mapping, raw, law))
    if mapping == "racing":  # a model of other map constants is refused, not misdriven
        meta = json.loads((out / "meta.json").read_text())
        meta["racing"]["speed_range"] = 0.5
        (out / "meta.json").write_text(json.dumps(meta))
        with pytest.raises(ActionMapError, match="'racing' map constants"):
            LearnedPolicy(out, "ppo")


def test_seed_gain_needs_the_response_to_finish_as_often() -> None:
    policy = {"finish_rate": 1.0, "mean_race_time_s": 42.0}
    assert seed_gain(policy, {"finish_rate": 1.0, "mean_race_time_s": 41.5}) == pytest.approx(0.5)
    assert math.isnan(seed_gain(policy, {"finish_rate": 0.9, "mean_race_time_s": 40.0}))
    assert math.isnan(seed_gain(policy, {"finish_rate": 0.0, "mean_race_time_s": math.nan}))
    slow = {"finish_rate": 0.5, "mean_race_time_s": 45.0}
    assert seed_gain(slow, {"finish_rate": 0.5, "mean_race_time_s": 46.0}) == pytest.approx(-1.0)
