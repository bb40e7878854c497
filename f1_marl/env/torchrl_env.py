"""A TorchRL environment over the batched simulator: ``n_races`` races in one batch,
one call of :func:`f1_marl.sim.step` per step for all of them (no processes).

Needs the optional extra ``f1_marl[torchrl]`` (torchrl, tensordict, torch): this is
the only module that imports them, and nothing imports it on ``import f1_marl``, so
the heavy optional dependency is deferred to the users of this env.
"""

from __future__ import annotations

from typing import Any

import numpy as np

# torch, tensordict and torchrl: the optional 'torchrl' extra, imported only here.
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from f1_marl.env.rules import check_seed
from f1_marl.env.vec_env import F1VecEnv
from f1_marl.errors import EnvArgumentError
from f1_marl.scenario import Scenario

GROUP = "agents"
"""The one agent group (every learning car, parameter sharing welcome)."""


class F1TorchRLEnv(EnvBase):
    """``n_races`` races of :class:`~f1_marl.env.vec_env.F1VecEnv` (same observations,
    normalized actions, rewards, penalties and ends) as a multi-agent TorchRL env with
    ``batch_size = (n_races,)`` and one group ``"agents"`` of the learning cars:

    * ``("agents", "observation")`` (n_races, n_cars, obs_size) float32, and
      ``("agents", "finished")`` (n_races, n_cars, 1) bool: the car finished the race on
      this step (not retired);
    * ``("agents", "action")`` (n_races, n_cars, 4) in [-1, 1] (throttle, mguk,
      brake, lateral; clipped; NaN, complex raise);
    * ``("agents", "reward")`` (n_races, n_cars, 1) [s-equivalent, minus the step's time
      and penalties];
    * ``("agents", "done" | "terminated" | "truncated")`` (n_races, n_cars, 1) and the
      race's ``done``/``terminated``/``truncated`` (n_races, 1): a race ends for all its
      cars at the finish (terminated), when any car stops racing (that car terminated,
      the others truncated) or at ``max_steps`` (truncated).

    Unlike the SB3 VecEnv an ended race is not restarted inside ``step``: TorchRL
    resets it (``"_reset"`` mask; collectors and ``rollout(...,
    break_when_any_done=False)`` do) with a new start drawn from the scenario's ranges.
    ``opponents={car: driver}`` drives cars inside the env as in F1VecEnv; the group is
    then the other cars. Other keywords go to :class:`F1VecEnv`. CPU tensors by
    default (the simulator is numpy).
    """

    def __init__(
        self,
        scenario: str | Scenario = "default",
        n_races: int = 64,
        *,
        seed: int | None = None,
        device: str | torch.device = "cpu",
        **vec_kwargs: Any,
    ) -> None:
        self.vec = F1VecEnv(scenario, n_races, seed=seed, **vec_kwargs)
        E, L = self.vec.n_races, len(self.vec.learners)
        super().__init__(batch_size=torch.Size([E]), device=device)
        self.n_races, self.n_agents = E, L
        self.agent_names = self.vec.learners
        obs_size = self.vec.layout.size
        self.observation_spec = Composite(
            {
                GROUP: Composite(
                    {
                        "observation": Unbounded((E, L, obs_size), dtype=torch.float32),
                        "finished": Categorical(2, (E, L, 1), dtype=torch.bool),
                    },
                    shape=(E, L),
                )
            },
            shape=(E,),
        )
        self.action_spec = Composite(
            {
                GROUP: Composite(
                    {"action": Bounded(-1.0, 1.0, (E, L, 4), dtype=torch.float32)},
                    shape=(E, L),
                )
            },
            shape=(E,),
        )
        self.reward_spec = Composite(
            {GROUP: Composite({"reward": Unbounded((E, L, 1), dtype=torch.float32)}, shape=(E, L))},
            shape=(E,),
        )
        flags = ("done", "terminated", "truncated")
        self.done_spec = Composite(
            {
                **{k: Categorical(2, (E, 1), dtype=torch.bool) for k in flags},
                GROUP: Composite(
                    {k: Categorical(2, (E, L, 1), dtype=torch.bool) for k in flags},
                    shape=(E, L),
                ),
            },
            shape=(E,),
        )

    # --- EnvBase ------------------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        """Start every race, or the races flagged in ``tensordict["_reset"]`` (n_races, 1)."""
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if self.vec.state is None or mask is None or bool(mask.all()):
            obs = self.vec.reset()
        else:
            races = np.flatnonzero(mask.reshape(self.n_races).cpu().numpy())
            self.vec.restart(races)
            obs = self.vec.learner_observations()
        E, L = self.n_races, self.n_agents
        false = torch.zeros((E, L, 1), dtype=torch.bool, device=self.device)
        agents = {"observation": self._tensor(obs.reshape(E, L, -1)), "finished": false}
        agents.update(done=false.clone(), terminated=false.clone(), truncated=false.clone())
        root = torch.zeros((E, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            {
                GROUP: TensorDict(agents, batch_size=(E, L)),
                "done": root,
                "terminated": root.clone(),
                "truncated": root.clone(),
            },
            batch_size=(E,),
            device=self.device,
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """One step of every race (``("agents", "action")``); ended races stay ended
        until reset."""
        E, L = self.n_races, self.n_agents
        action = tensordict.get((GROUP, "action"))
        if action.is_complex():
            raise EnvArgumentError(
                f"actions of the F1TorchRLEnv (cars {list(self.agent_names)}) are complex, "
                f"dtype {action.dtype}: only real numbers are actions"
            )
        out = self.vec.advance(action.detach().reshape(E * L, 4).cpu().numpy())
        rows = self.vec._rows
        obs = self.vec.learner_observations().reshape(E, L, -1)
        ended = torch.as_tensor(out.ended, device=self.device).reshape(E, 1)
        terminated = torch.as_tensor(out.terminated[:, rows], device=self.device)
        terminated = terminated.reshape(E, L, 1)
        done = ended.reshape(E, 1, 1).expand(E, L, 1).clone()
        finished = out.finished[:, None] & ~out.stopped[:, rows]
        agents = {
            "observation": self._tensor(obs),
            "finished": torch.as_tensor(finished, device=self.device).reshape(E, L, 1),
            "reward": self._tensor(out.rewards[:, rows].reshape(E, L, 1)),
            "done": done,
            "terminated": terminated,
            "truncated": done & ~terminated,
        }
        race_terminated = terminated.any(dim=1)  # a finish, or a car's own stop
        return TensorDict(
            {
                GROUP: TensorDict(agents, batch_size=(E, L)),
                "done": ended,
                "terminated": race_terminated,
                "truncated": ended & ~race_terminated,
            },
            batch_size=(E,),
            device=self.device,
        )

    def _set_seed(self, seed: int | None) -> None:
        """Seed the starts: the next full reset draws from ``seed`` (an integer >= 0)."""
        self.vec.seed(check_seed(seed))

    def _tensor(self, values: np.ndarray) -> torch.Tensor:
        # a copy: the simulator writes restarted races into its arrays in place
        return torch.tensor(np.asarray(values, dtype=np.float32), device=self.device)


__all__ = ["F1TorchRLEnv", "GROUP"]
