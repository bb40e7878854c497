"""Single-agent Gymnasium view of the race: one car learns, the others follow policies.

Registered as ``f1_marl/SingleCar-v0`` when :mod:`f1_marl.env` is imported::

    import gymnasium, f1_marl.env
    env = gymnasium.make("f1_marl/SingleCar-v0", scenario="default", agent="B")
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium
import numpy as np

from f1_marl.drivers.policies import CenterlinePolicy, Policy, ReplayPolicy, start_of
from f1_marl.env.numeric_infos import INFO_LAYOUTS
from f1_marl.env.parallel import F1RacingEnv
from f1_marl.env.rules import SCENARIO_KEYS, check_choice, check_reset_options, check_seed
from f1_marl.errors import ResetNeededError
from f1_marl.ocp.solution import Solution
from f1_marl.scenario import Scenario, load_scenario

SINGLE_CAR_ID = "f1_marl/SingleCar-v0"


class SingleCarEnv(gymnasium.Env):
    """## Description

    The race of :class:`~f1_marl.env.F1RacingEnv` seen by one car, ``agent`` (default:
    the scenario's last car, which starts behind), with every other car driven by a
    policy (:mod:`f1_marl.drivers.policies`). Observation, action space (normalized by
    default, ``action_mode="physical"`` for SI controls), reward and infos are that
    car's; the episode ends when that car's race ends (finish, retirement, or the
    ``max_steps`` truncation), whatever the others do; stepping after that (or before
    any reset) raises :class:`~f1_marl.errors.ResetNeededError`. ``reset``'s ``seed``
    and ``options`` are checked as by :meth:`F1RacingEnv.reset`.

    ## Opponents

    * ``"centerline"`` (default): :class:`~f1_marl.drivers.policies.CenterlinePolicy` for each
      other car (scripted, deterministic);
    * a :class:`~f1_marl.ocp.solution.Solution`: its controls replayed for each other
      car (:class:`~f1_marl.drivers.policies.ReplayPolicy`), started at the solution's start
      state; the scenario defaults to the solution's;
    * a mapping car -> policy.

    ## Arguments

    ``scenario``, ``agent``, ``opponents``, ``action_mode``, ``render_mode``, ``infos``
    (``"dict"`` or ``"numeric"``, the learner's info as in F1RacingEnv), and any
    keyword of :class:`~f1_marl.env.F1RacingEnv` (``laps``, ``reward``,
    ``track_limits``, ``max_steps``, ``track``, ``mesh_n``, ...).

    ## Version history

    * v0: first version.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(
        self,
        scenario: str | Scenario | None = None,
        *,
        agent: str | None = None,
        opponents: str | Solution | Mapping[str, Policy] = "centerline",
        action_mode: str = "normalized",
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        self.info_layout = env_kwargs.pop("infos", "dict")
        check_choice("infos", self.info_layout, INFO_LAYOUTS)
        solution = opponents if isinstance(opponents, Solution) else None
        if scenario is None:
            scenario = solution.scenario if solution is not None else "default"
        overrides = {k: env_kwargs.pop(k) for k in list(env_kwargs) if k in SCENARIO_KEYS}
        scenario = load_scenario(scenario, **overrides)
        names = list(scenario.car_names)
        self.agent = agent or names[-1]
        if self.agent not in names:
            raise ValueError(f"agent {self.agent!r} is not a car of the scenario; cars: {names}")
        others = [n for n in names if n != self.agent]
        self.opponents = self._opponents(opponents, scenario, others)
        self._start = start_of(solution, others) if solution is not None else {}
        modes = {name: pol.action_mode for name, pol in self.opponents.items()}
        modes[self.agent] = action_mode
        self.env = F1RacingEnv(scenario, action_mode=modes, render_mode=render_mode, **env_kwargs)
        self.render_mode = render_mode
        self.observation_space = self.env.observation_space(self.agent)
        self.action_space = self.env.action_space(self.agent)
        self._obs: dict[str, np.ndarray] = {}
        self._infos: dict[str, dict] = {}
        self._done = True  # no episode yet: reset() first

    @staticmethod
    def _opponents(opponents: Any, scenario: Scenario, others: list[str]) -> dict[str, Policy]:
        if isinstance(opponents, Solution):
            missing = [n for n in others if n not in opponents.cars]
            if missing:
                raise ValueError(f"the opponents' solution has no car(s) {missing}")
            return {n: ReplayPolicy(opponents, n) for n in others}
        if isinstance(opponents, str):
            if opponents != "centerline":
                raise ValueError(
                    f"opponents must be 'centerline', a Solution or a mapping "
                    f"car -> policy, got {opponents!r}"
                )
            return {n: CenterlinePolicy(scenario, n) for n in others}
        policies = dict(opponents)
        if sorted(policies) != sorted(others):
            raise ValueError(
                f"opponents must give a policy for each of {others}, got {sorted(policies)}"
            )
        for name, pol in policies.items():
            if not isinstance(pol, Policy):
                raise TypeError(
                    f"opponent {name!r} is not a policy (needs action_mode and "
                    "__call__(observation, info))"
                )
        return policies

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a race; returns the learning car's observation and info (``seed`` and
        ``options`` as for :meth:`F1RacingEnv.reset`)."""
        seed = check_seed(seed)
        fixed = check_reset_options(options, self.env.possible_agents)
        super().reset(seed=seed)
        opts = {"start": {**self._start, **fixed}} if self._start or fixed else {}
        self._obs, self._infos = self.env.reset(seed=seed, options=opts)
        self._done = False
        return self._obs[self.agent], self._own_info(self._infos[self.agent])

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step of every car: the learner's ``action``, the opponents' policies."""
        if self._done:
            raise ResetNeededError(
                f"the episode of {self.agent!r} is over (terminated or truncated): "
                "call reset() before step()"
            )
        actions = {self.agent: action}
        for name in self.env.agents:
            if name != self.agent:
                actions[name] = self.opponents[name](self._obs[name], self._infos[name])
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        self._obs, self._infos = obs, infos
        a = self.agent
        self._done = bool(terms[a]) or bool(truncs[a])
        return obs[a], float(rewards[a]), bool(terms[a]), bool(truncs[a]), self._own_info(infos[a])

    def _own_info(self, info: dict[str, Any]) -> dict[str, Any]:
        """The learner's info in the chosen layout (the race keeps dict infos: the
        opponents' policies read them)."""
        return info if self.info_layout == "dict" else self.env.numeric_infos.flatten(info)

    def render(self) -> np.ndarray | None:
        """The race's frame (see :meth:`F1RacingEnv.render`)."""
        return self.env.render()

    def close(self) -> None:
        """Close the renderer."""
        self.env.close()
