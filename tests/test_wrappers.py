"""The single-agent Gymnasium wrapper and the stable-baselines3 VecEnv."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import f1_marl.env  # noqa: F401  (registers f1_marl/SingleCar-v0)
from f1_marl import load_scenario
from f1_marl.drivers.policies import ModelPolicy, RandomPolicy
from f1_marl.env import SINGLE_CAR_ID, SingleCarEnv, parallel_env
from f1_marl.errors import EnvArgumentError, ResetNeededError

pytest.importorskip("stable_baselines3")
from stable_baselines3 import PPO  # noqa: E402
from stable_baselines3.common.env_checker import check_env as sb3_check_env  # noqa: E402
from stable_baselines3.common.vec_env import VecCheckNan, VecMonitor  # noqa: E402

from f1_marl.env import F1VecEnv  # noqa: E402  (the package exports it)
from f1_marl.env.vec_env import MAX_RACES  # noqa: E402

COARSE = {"mesh_n": 120}


def test_single_car_env_passes_gymnasium_and_sb3_checks() -> None:
    env = SingleCarEnv(**COARSE)
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(SingleCarEnv(**COARSE), warn=False)
    made = gymnasium.make(SINGLE_CAR_ID, agent="A", **COARSE)
    obs, info = made.reset(seed=0)
    assert made.observation_space.contains(obs) and made.unwrapped.agent == "A"
    obs, reward, terminated, truncated, info = made.step(made.action_space.sample())
    assert isinstance(reward, float) and info["state"]["v"] > 0


def test_single_car_episode_ends_with_the_learner_and_opponents_drive() -> None:
    env = SingleCarEnv(opponents={"A": RandomPolicy(seed=1)}, agent="B", **COARSE)
    obs, info = env.reset(seed=3)
    done, steps = False, 0
    while not done:
        obs, reward, terminated, truncated, info = env.step(np.array([-0.5, 0, -1, 0], np.float32))
        done = terminated or truncated
        steps += 1
    assert steps >= 1 and (info["finished"] or info["retired"] is not None)
    with pytest.raises(ResetNeededError, match="episode of 'B' is over.*call reset"):
        env.step(np.zeros(4, np.float32))
    env.reset(seed=3)
    env.step(np.zeros(4, np.float32))  # a new episode steps again
    with pytest.raises(ResetNeededError, match="call reset"):
        SingleCarEnv(**COARSE).step(np.zeros(4, np.float32))  # never started
    with pytest.raises(ValueError, match="policy for each"):
        SingleCarEnv(opponents={}, **COARSE)
    with pytest.raises(ValueError, match="not a car"):
        SingleCarEnv(agent="Z", **COARSE)


def _fixed_start_scenario():
    """The default scenario without start ranges (no randomness at reset)."""
    sc = load_scenario("default", **COARSE)
    for name in sc.car_names:
        sc = sc.with_car(name, t_init_range=None, y_init_range=None, E_b0_range=None)
    return sc


def test_vec_env_matches_the_parallel_env_step_by_step() -> None:
    sc = _fixed_start_scenario()
    venv = F1VecEnv(sc, n_races=3, track_limits="wall", seed=0)
    env = parallel_env(scenario=sc, track_limits="wall")
    obs_v = venv.reset()
    obs_p, _ = env.reset(seed=0)
    assert obs_v.shape == (6, 39) and obs_v.dtype == np.float32
    np.testing.assert_allclose(obs_v[:2], np.stack([obs_p["A"], obs_p["B"]]), rtol=1e-6, atol=1e-6)
    rng = np.random.default_rng(2)
    compared = 0
    for _ in range(40):
        if not env.agents:
            break
        compared += 1
        a = rng.uniform(-0.3, 0.3, (2, 4)).astype(np.float32)
        obs_p, rew_p, term_p, trunc_p, _ = env.step({"A": a[0], "B": a[1]})
        obs_v, rew_v, dones, infos = venv.step(np.concatenate([a, a, a]))
        np.testing.assert_allclose(rew_v[:2], [rew_p["A"], rew_p["B"]], rtol=1e-5, atol=1e-6)
        if dones[0]:
            np.testing.assert_allclose(
                infos[0]["terminal_observation"], obs_p["A"], rtol=1e-6, atol=1e-6
            )
            break
        np.testing.assert_allclose(
            obs_v[:2], np.stack([obs_p["A"], obs_p["B"]]), rtol=1e-5, atol=1e-5
        )
        np.testing.assert_array_equal(obs_v[:2], obs_v[2:4])
    assert compared >= 8


def test_vec_env_resets_ended_races_and_flags_truncation() -> None:
    venv = F1VecEnv(n_races=4, max_steps=5, seed=0, **COARSE)
    venv.reset()
    for _ in range(5):
        obs, rewards, dones, infos = venv.step(np.tile([-0.5, 0.0, -1.0, 0.0], (8, 1)))
    assert dones.all() and all(i["TimeLimit.truncated"] for i in infos)
    assert all(i["terminal_observation"].shape == (39,) for i in infos)
    assert np.all(venv.state.node == 0)  # reset at once
    # stopping one car ends its race: that car terminated, the other truncated
    venv = F1VecEnv(n_races=2, seed=0, **COARSE)
    venv.reset()
    wild = np.tile([0.0, 0.0, -1.0, 0.0], (4, 1))
    wild[0, 3] = 1.0  # car A of race 0 steers right, off the track
    for _ in range(30):
        obs, rewards, dones, infos = venv.step(wild)
        if dones[0]:
            break
    assert dones[0] and dones[1] and infos[0]["retired"] == "off_track"
    assert infos[0]["TimeLimit.truncated"] is False and infos[1]["TimeLimit.truncated"] is True
    with pytest.raises(ValueError, match="not finite"):
        venv.step(np.full((4, 4), np.nan))


def test_vec_env_seeding_is_reproducible() -> None:
    def first_obs(seed):
        venv = F1VecEnv(n_races=5, **COARSE)
        venv.seed(seed)
        return venv.reset()

    np.testing.assert_array_equal(first_obs(3), first_obs(3))
    assert not np.array_equal(first_obs(3), first_obs(4))


def test_ppo_learns_on_the_vec_env_without_nans() -> None:
    venv = VecCheckNan(VecMonitor(F1VecEnv(n_races=4, seed=0, **COARSE)), raise_exception=True)
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps >= 256
    action, _ = model.predict(venv.reset(), deterministic=True)
    assert action.shape == (8, 4)
    # the learned policy drives a car of the PettingZoo env through ModelPolicy
    policy = ModelPolicy(model)
    env = SingleCarEnv(**COARSE)
    obs, info = env.reset(seed=0)
    obs, reward, *_ = env.step(np.clip(policy(obs, info), -1.0, 1.0).astype(np.float32))
    assert np.isfinite(reward)


def test_single_car_env_checks_its_seed_and_options() -> None:
    env = SingleCarEnv(**COARSE)
    for seed in ("abc", 1.5, -1):
        with pytest.raises(EnvArgumentError, match="seed must be None or an integer >= 0"):
            env.reset(seed=seed)
    with pytest.raises(EnvArgumentError, match=r"options\['start'\] must be a dict agent"):
        env.reset(options={"start": ["A"]})
    with pytest.raises(EnvArgumentError, match=r"'phi' of agent 'A' is 3.0"):
        env.reset(options={"start": {"A": {"phi": 3.0}}})


def test_vec_env_checks_its_seeds_options_and_start_ranges() -> None:
    venv = F1VecEnv(n_races=2, **COARSE)
    for seed in ("abc", 1.5, -1):
        with pytest.raises(EnvArgumentError, match="seed must be None or an integer >= 0"):
            venv.seed(seed)
        with pytest.raises(EnvArgumentError, match="seed must be None"):
            F1VecEnv(n_races=1, seed=seed, **COARSE)
    assert venv.seed(5)[:2] == [5, 6]
    venv.set_options({"start": {"A": {"v": 50.0}}})
    with pytest.raises(EnvArgumentError, match=r"takes no reset options.*\['start'\]"):
        venv.reset()
    sc = load_scenario("default", start="fixed", **COARSE).with_car("B", phi_init=3.0)
    with pytest.raises(EnvArgumentError, match=r"'phi' of agent 'B' is 3.0 rad.*scenario"):
        F1VecEnv(sc, n_races=1)
    with pytest.raises(EnvArgumentError, match=r"'v' of agent 'A' is 1000000.0 m/s.*scenario"):
        parallel_env(scenario=sc.with_car("B", phi_init=0.0).with_car("A", v_init=1e6)).reset(seed=0)


def test_vec_env_checks_n_races() -> None:
    assert F1VecEnv(n_races=np.int64(2), **COARSE).n_races == 2
    assert type(F1VecEnv(n_races=np.int32(1), **COARSE).n_races) is int
    for bad in (True, np.bool_(True), 2.0, "2", None):
        with pytest.raises(EnvArgumentError, match=r"n_races must be an integer >= 1, got"):
            F1VecEnv(n_races=bad, **COARSE)
    for bad in (0, -3, MAX_RACES + 1, 10**7):
        with pytest.raises(EnvArgumentError, match=rf"n_races must be .* got {bad}$"):
            F1VecEnv(n_races=bad, **COARSE)  # refused before any allocation


def test_vec_env_raises_reset_needed_and_refuses_non_real_actions() -> None:
    import f1_marl.env.vec_env as vec_env_module

    assert F1VecEnv is vec_env_module.F1VecEnv
    venv = F1VecEnv(n_races=2, seed=0, **COARSE)
    with pytest.raises(ResetNeededError, match="never reset"):
        venv.step(np.zeros((4, 4)))
    venv.reset()
    with pytest.raises(ResetNeededError, match="step_async"):
        venv.step_wait()
    for bad in (np.zeros((4, 4)) + 1j, np.zeros((4, 4), dtype=object), np.full((4, 4), "x")):
        with pytest.raises(
            EnvArgumentError, match=r"actions of the F1VecEnv \(cars \['A', 'B'\]\) is"
        ):
            venv.step(bad)
    venv.step_async(np.zeros((4, 4)))
    venv.step_wait()
    with pytest.raises(ResetNeededError, match="step_async"):
        venv.step_wait()  # the actions were taken by the step before


def test_single_car_env_refuses_complex_actions() -> None:
    env = SingleCarEnv(**COARSE)
    env.reset(seed=0)
    with pytest.raises(EnvArgumentError, match="action of agent 'B' is complex"):
        env.step(np.array([0.0, 0.0, -1.0, 0.5j]))
