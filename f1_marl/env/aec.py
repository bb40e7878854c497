"""The AEC view of the race: PettingZoo's ``parallel_to_aec`` with its order checks
raised as this project's typed errors instead of assertions and warnings."""

from __future__ import annotations

from typing import Any

from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from f1_marl.env.parallel import F1RacingEnv
from f1_marl.env.spaces import check_action
from f1_marl.errors import EnvArgumentError, ResetNeededError


class F1AECEnv(OrderEnforcingWrapper):
    """:class:`~f1_marl.env.F1RacingEnv` as an AEC env (cars act in turn, the race
    advances when the last racing car has acted). ``step`` before any ``reset`` or
    after every car is done raises :class:`~f1_marl.errors.ResetNeededError` (PettingZoo
    raises an AssertionError, or only warns); an action other than None for a car that
    is done (out of turn: its only step is the None that removes it) raises
    :class:`~f1_marl.errors.EnvArgumentError` naming the car, and so does a bad action
    (the ParallelEnv's own check, on the car's turn)."""

    def __init__(self, env: F1RacingEnv) -> None:
        super().__init__(parallel_to_aec_wrapper(env))
        self._race_env = env

    def step(self, action: Any) -> None:
        """Act for ``agent_selection`` (None for a car that is done)."""
        if not self._has_reset:
            raise ResetNeededError("the AEC env was never reset: call reset() before step()")
        if not self.agents:
            raise ResetNeededError(
                "the race is over (every car terminated or truncated): call reset() before step()"
            )
        agent = self.agent_selection
        if (self.terminations[agent] or self.truncations[agent]) and action is not None:
            raise EnvArgumentError(
                f"agent {agent!r} is done (terminated or truncated): its only valid action "
                f"is None, got {action!r}"
            )
        if action is not None:  # checked on the car's own turn, not at the last car's
            race = self._race_env
            check_action(agent, action, race.action_modes[agent], race.clip_actions)
        super().step(action)


__all__ = ["F1AECEnv"]
