"""Every stored learned model in baselines/ is a driver: a short evaluation (2 episodes
on its own scenario, the starts drawn from its ranges) finishes every race."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from f1_marl.drivers.policy_eval import evaluate_drivers  # noqa: E402
from f1_marl.drivers.specs import resolve_all  # noqa: E402
from f1_marl.rl.saved import read_meta, read_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted(
    p.parent for p in (ROOT / "baselines").glob("*/meta.json") if (p.parent / "model.zip").is_file()
)


def _specs(folder: Path) -> dict[str, str]:
    """The pair a stored model drives in: its learners, and the opponents it trained with."""
    meta = read_meta(folder)
    cfg = (folder / "config.toml").read_text()
    scenario = read_scenario(folder)
    algo = meta["algo"]
    learners = meta.get("learners") or list(scenario.car_names)
    specs = {car: f"{algo}:{folder}" for car in learners}
    if "[opponents]" in cfg:
        for line in cfg.split("[opponents]", 1)[1].splitlines():
            car, sep, spec = line.partition("=")
            if sep and not line.lstrip().startswith(("#", "[")):
                specs[car.strip()] = spec.strip().strip('"')
    return specs


def test_models_are_stored() -> None:
    assert {m.name for m in MODELS} >= {"ppo-plan-selfplay", "ppo-plan-vs-nash"}


@pytest.mark.parametrize("folder", MODELS, ids=[m.name for m in MODELS])
def test_stored_model_finishes_its_races(folder: Path) -> None:
    scenario = read_scenario(folder)
    specs = _specs(folder)
    drivers = resolve_all(specs, scenario)
    result = evaluate_drivers(drivers, scenario, episodes=2, seed=500, reference=False)
    for car, spec in specs.items():
        if spec.startswith(("ppo:", "sac:")):
            assert result["cars"][car]["finish_rate"] == 1.0, (car, result["cars"][car])
