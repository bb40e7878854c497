"""The environment in TorchRL: the PettingZoo env wrapped by TorchRL's PettingZooWrapper
(numeric infos) and the batched F1TorchRLEnv, both through TorchRL's spec checks.
Needs the 'torchrl' extra (skipped where torchrl is not installed)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torchrl")
import torch  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import MarlGroupMapType, check_env_specs  # noqa: E402

import f1_marl  # noqa: E402
from f1_marl.env.torchrl_env import F1TorchRLEnv  # noqa: E402
from f1_marl.env.vec_env import F1VecEnv  # noqa: E402
from f1_marl.errors import EnvArgumentError  # noqa: E402

pytestmark = pytest.mark.torchrl
COARSE = {"mesh_n": 120}


@pytest.mark.parametrize("group_map", [None, MarlGroupMapType.ALL_IN_ONE_GROUP])
def test_pettingzoo_wrapper_takes_the_numeric_infos(group_map) -> None:
    env = PettingZooWrapper(
        env=f1_marl.parallel_env(infos="numeric", **COARSE),
        use_mask=True,
        categorical_actions=False,
        group_map=group_map,
        seed=0,
    )
    check_env_specs(env)
    td = env.rollout(40, break_when_any_done=False)
    assert td.batch_size == (40,)
    group = "agents" if group_map is not None else "A"
    info = td["next", group, "info"]
    keys = f1_marl.parallel_env(infos="numeric", **COARSE).numeric_infos.keys
    assert set(info.keys()) == set(keys)
    assert torch.isfinite(td["next", group, "reward"]).all()


def test_batched_torchrl_env_passes_the_spec_checks_and_matches_the_vec_env() -> None:
    env = F1TorchRLEnv(n_races=3, seed=0, **COARSE)
    check_env_specs(env)
    assert env.batch_size == (3,) and env.agent_names == ("A", "B")
    # the same starts and actions as the SB3 VecEnv give the same numbers
    env = F1TorchRLEnv(n_races=3, seed=7, **COARSE)
    vec = F1VecEnv(n_races=3, seed=7, **COARSE)
    td = env.reset()
    np.testing.assert_array_equal(td["agents", "observation"].reshape(6, -1).numpy(), vec.reset())
    action = np.tile(np.array([-0.6, 0.0, -1.0, 0.0], np.float32), (3, 2, 1))
    for _ in range(5):
        td["agents", "action"] = torch.as_tensor(action)
        td = env.step(td)["next"]
        obs, rewards, dones, _ = vec.step(action.reshape(6, 4))
        np.testing.assert_allclose(td["agents", "observation"].reshape(6, -1).numpy(), obs)
        np.testing.assert_allclose(td["agents", "reward"].reshape(6).numpy(), rewards, rtol=1e-6)
        assert not dones.any() and not td["done"].any()


def test_batched_torchrl_env_with_an_opponent_driven_inside() -> None:
    from f1_marl import load_scenario
    from f1_marl.drivers.specs import batched_drivers

    scenario = load_scenario("default", **COARSE)
    env = F1TorchRLEnv(scenario, 2, seed=0, opponents=batched_drivers({"A": "random:1"}, scenario))
    assert env.agent_names == ("B",)
    check_env_specs(env)
    td = env.rollout(30, break_when_any_done=False)
    assert td["next", "agents", "observation"].shape == (2, 30, 1, 39)


def test_batched_torchrl_env_ends_and_resets_races_one_by_one() -> None:
    env = F1TorchRLEnv(n_races=2, seed=0, **COARSE)
    td = env.reset()
    action = torch.zeros((2, 2, 4))
    action[0, 0, 3] = 1.0  # car A of race 0 steers right, off the track
    action[..., 2] = -1.0
    for _ in range(40):
        td["agents", "action"] = action
        out, td = env.step_and_maybe_reset(td)
        if out["next", "done"][0]:
            break
    nxt = out["next"]
    assert nxt["done"].tolist() == [[True], [False]]
    assert nxt["agents", "terminated"][0].flatten().tolist() == [True, False]  # A went off
    assert nxt["agents", "truncated"][0].flatten().tolist() == [False, True]  # B's race ended
    assert env.vec.state.node[0] == 0 and env.vec.state.node[1] > 0  # only race 0 restarted
    td["agents", "action"] = torch.full((2, 2, 4), 0.5j)
    with pytest.raises(EnvArgumentError, match="complex"):
        env.step(td)
