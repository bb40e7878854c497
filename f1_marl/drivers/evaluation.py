"""Policies raced against each other: :func:`evaluate_policies`, episodes of given
policies with their lap times, finishes, winners and gaps (for RL benchmarks)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from f1_marl.drivers.policies import Policy
from f1_marl.drivers.policy_eval import evaluate_drivers
from f1_marl.drivers.specs import Driver
from f1_marl.scenario import Scenario, load_scenario


def evaluate_policies(
    policies: Mapping[str, Policy],
    *,
    scenario: str | Scenario = "default",
    episodes: int = 10,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    reset_options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Race ``policies`` (one per car of the scenario) for ``episodes`` episodes (seeds
    ``seed``, ``seed + 1``, ...) in :class:`F1RacingEnv` (``env_kwargs`` passed on,
    ``reset_options["start"]`` fixing cars' starts, e.g. a replayed solution's).

    The metrics of :func:`f1_marl.drivers.policy_eval.evaluate_drivers` (per car
    ``finish_rate``, ``mean_lap_time_s``, ``wins``, ``mean_gap_to_leader_s``,
    ``mean_return``, ``retired``, ...; ``episodes`` and ``winners``), without the
    equilibrium reference.
    """

    scenario = load_scenario(scenario)
    if sorted(policies) != sorted(scenario.car_names):
        raise ValueError(
            f"need one policy per car {list(scenario.car_names)}, got {sorted(policies)}"
        )
    drivers = {car: Driver(type(p).__name__, car, p) for car, p in policies.items()}
    return evaluate_drivers(
        drivers,
        scenario,
        episodes=episodes,
        seed=seed,
        env_kwargs=env_kwargs,
        starts=dict(reset_options or {}).get("start"),
        reference=False,
    )
