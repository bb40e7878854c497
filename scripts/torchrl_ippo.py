"""IPPO (or MAPPO with ``--mappo``) with TorchRL on the batched F1 env: a short training
run in the shape of TorchRL's multi-agent PPO tutorial, printing its returns.

    pip install torch==2.13.0 && pip install -e ".[dev,torchrl]"
    python scripts/torchrl_ippo.py --seconds 60

Every car of every race is an agent of the group ``"agents"`` of
:class:`f1_marl.env.torchrl_env.F1TorchRLEnv` (default scenario, ``--races`` races in
one batch); the policy and the critic are shared by the cars (parameter sharing),
each car acting on its own observation; the critic sees all cars' observations with
``--mappo``. Each iteration prints the mean return of the episodes (one car's race)
that ended in it [s-equivalent: minus the race time and penalties], their mean length
[steps], the share of them that finished the lap, and the mean reward per step.
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data.replay_buffers import ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.data.replay_buffers.storages import LazyTensorStorage
from torchrl.envs import Compose, InitTracker, RewardSum, StepCounter, TransformedEnv
from torchrl.modules import MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from f1_marl.env.torchrl_env import GROUP, F1TorchRLEnv


def main(argv: list[str] | None = None) -> None:
    """Train for ``--seconds`` of wall time [s] and print one line per iteration."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--races", type=int, default=32, help="races in the batch")
    ap.add_argument("--steps", type=int, default=64, help="steps per race per iteration")
    ap.add_argument("--seconds", type=float, default=60.0, help="wall-time budget [s]")
    ap.add_argument("--epochs", type=int, default=4)
    ap.add_argument("--minibatch", type=int, default=512)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--mappo", action="store_true", help="centralised critic (MAPPO)")
    ap.add_argument(
        "--init-scale", type=float, default=0.2, help="the policy's initial scale (pre-tanh)"
    )
    ap.add_argument("--print-every", type=int, default=1, help="iterations per printed line")
    ap.add_argument(
        "--track-limits", default="terminate", choices=("terminate", "wall"), help="as the env's"
    )
    args = ap.parse_args(argv)
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)

    env = F1TorchRLEnv(args.scenario, args.races, seed=args.seed, track_limits=args.track_limits)
    env = TransformedEnv(
        env,
        Compose(
            RewardSum(in_keys=[(GROUP, "reward")], out_keys=[(GROUP, "episode_reward")]),
            StepCounter(),
            InitTracker(),
        ),
    )
    n_agents = env.base_env.n_agents
    n_obs = env.observation_spec[GROUP, "observation"].shape[-1]
    n_act = env.full_action_spec[GROUP, "action"].shape[-1]

    actor_net = nn.Sequential(
        MultiAgentMLP(
            n_agent_inputs=n_obs,
            n_agent_outputs=2 * n_act,
            n_agents=n_agents,
            centralised=False,
            share_params=True,
            depth=2,
            num_cells=128,
            activation_class=nn.Tanh,
        ),
        NormalParamExtractor(scale_mapping=f"biased_softplus_{args.init_scale}"),
    )
    policy_module = TensorDictModule(
        actor_net, in_keys=[(GROUP, "observation")], out_keys=[(GROUP, "loc"), (GROUP, "scale")]
    )
    policy = ProbabilisticActor(
        module=policy_module,
        spec=env.full_action_spec_unbatched[GROUP, "action"],
        in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": -1.0, "high": 1.0},
        return_log_prob=True,
        log_prob_key=(GROUP, "sample_log_prob"),
    )
    critic = TensorDictModule(
        MultiAgentMLP(
            n_agent_inputs=n_obs,
            n_agent_outputs=1,
            n_agents=n_agents,
            centralised=args.mappo,
            share_params=True,
            depth=2,
            num_cells=128,
            activation_class=nn.Tanh,
        ),
        in_keys=[(GROUP, "observation")],
        out_keys=[(GROUP, "state_value")],
    )

    frames = args.races * args.steps
    collector = Collector(env, policy, frames_per_batch=frames, total_frames=-1, device="cpu")
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(frames),
        sampler=SamplerWithoutReplacement(),
        batch_size=args.minibatch,
    )
    loss = ClipPPOLoss(
        actor_network=policy,
        critic_network=critic,
        clip_epsilon=0.2,
        entropy_coeff=1e-4,
        normalize_advantage=False,
    )
    loss.set_keys(
        reward=(GROUP, "reward"),
        action=(GROUP, "action"),
        sample_log_prob=(GROUP, "sample_log_prob"),
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.95)
    optim = torch.optim.Adam(loss.parameters(), args.lr)

    kind = "MAPPO" if args.mappo else "IPPO"
    print(
        f"{kind} on {args.scenario!r}: {args.races} races x {n_agents} cars, "
        f"track limits {args.track_limits!r}, {frames} race-steps per iteration, "
        f"budget {args.seconds:.0f} s"
    )
    t0 = time.perf_counter()
    for it, data in enumerate(collector):
        with torch.no_grad():
            loss.value_estimator(
                data,
                params=loss.critic_network_params,
                target_params=loss.target_critic_network_params,
            )
        buffer.extend(data.reshape(-1))
        for _ in range(args.epochs):
            for _ in range(frames // args.minibatch):
                out = loss(buffer.sample())
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                optim.zero_grad()
                total.backward()
                nn.utils.clip_grad_norm_(loss.parameters(), 1.0)
                optim.step()
        collector.update_policy_weights_()
        done = data["next", GROUP, "done"]
        returns = data["next", GROUP, "episode_reward"][done]
        finished = data["next", GROUP, "finished"][done]
        lengths = data["next", "step_count"][data["next", "done"]].float()
        elapsed = time.perf_counter() - t0
        ended = f"{returns.mean():8.2f}" if returns.numel() else "     n/a"
        share = f"{finished.float().mean():4.0%}" if returns.numel() else " n/a"
        length = f"{lengths.mean():5.1f}" if lengths.numel() else "  n/a"
        last = elapsed >= args.seconds
        if it % args.print_every == 0 or last:
            print(
                f"iter {it:3d}  {elapsed:5.1f} s  episodes {returns.numel():4d}  "
                f"mean return {ended}  length {length}  finished {share}  "
                f"reward/step {data['next', GROUP, 'reward'].mean():7.4f}"
            )
        if last:
            break
    collector.shutdown()


if __name__ == "__main__":
    main()
