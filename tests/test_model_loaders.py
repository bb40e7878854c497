"""The model-loader registry of the drivers layer: learned kinds load through the
loader their package registers, and the drivers layer imports no layer above it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from f1_marl.drivers import model_folders
from f1_marl.drivers.policies import RandomPolicy
from f1_marl.drivers.specs import PolicySpecError, resolve
from f1_marl.scenario import load_scenario


def test_drivers_import_no_learning_package() -> None:
    code = (
        "import sys, f1_marl.drivers.specs\n"
        "bad = sorted(m for m in sys.modules if m.startswith(('f1_marl.rl', "
        "'f1_marl.distributed', 'torch', 'stable_baselines3', 'ray')))\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_the_learning_packages_register_their_loaders() -> None:
    code = (
        "import sys, f1_marl.rl, f1_marl.distributed\n"
        "from f1_marl.drivers.model_folders import MODEL_LOADERS\n"
        "assert sorted(MODEL_LOADERS) == ['ppo', 'rllib', 'sac'], MODEL_LOADERS\n"
        "assert 'ray' not in sys.modules and 'torch' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_a_missing_loader_names_the_module_to_import(tmp_path, monkeypatch) -> None:
    monkeypatch.delitem(model_folders.MODEL_LOADERS, "rllib", raising=False)
    (tmp_path / "meta.json").write_text('{"algo": "rllib-ppo"}')
    with pytest.raises(PolicySpecError, match=r"import f1_marl\.distributed\.rllib_policy"):
        resolve(f"rllib:{tmp_path}", "A", load_scenario("default", mesh_n=40))


def test_a_registered_loader_drives(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(model_folders, "MODEL_LOADERS", {})
    model_folders.register_model_loader("rllib", lambda folder, car: RandomPolicy(3))
    with pytest.raises(model_folders.ModelFolderError, match="already registered"):
        model_folders.register_model_loader("rllib", lambda folder, car: RandomPolicy(3))
    (tmp_path / "meta.json").write_text('{"algo": "rllib-ppo"}')
    driver = resolve(f"rllib:{tmp_path}", "A", load_scenario("default", mesh_n=40))
    assert isinstance(driver.policy, RandomPolicy)
    assert driver.policy(np.zeros(3), {}).shape == (4,)
