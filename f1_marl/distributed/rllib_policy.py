"""A policy trained with RLlib, reloaded as a driver (policy spec ``rllib:PATH``).

The model folder ``PATH`` (written by :mod:`f1_marl.distributed.rllib_train`) holds
``meta.json`` (which RL module drives which car, the action map, versions),
``observation_scale.npz`` (the fixed observation scaling of training),
``modules/<module_id>/`` (each RL module, saved by RLlib), ``scenario.json`` and
``config.toml`` (as SB3 model folders), and ``checkpoint/`` (the whole algorithm, for
``--resume``). Loading needs Ray and torch (imported here, lazily).

Importing this module registers the loader of the policy kind ``rllib``
(:func:`~f1_marl.drivers.model_folders.register_model_loader`); the folder's
meta.json is read by the drivers layer's :func:`read_rllib_meta` (re-exported here).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from f1_marl.distributed.cluster import import_ray
from f1_marl.drivers.model_folders import (
    META_FILE,
    ModelFolderError,
    read_rllib_meta,
    register_model_loader,
)
from f1_marl.drivers.model_folders import RLLIB_ALGO as ALGO

SCALE_FILE = "observation_scale.npz"
MODULES_DIR = "modules"

__all__ = [
    "ALGO",
    "META_FILE",
    "MODULES_DIR",
    "SCALE_FILE",
    "ModelFolderError",
    "RLlibPolicy",
    "read_rllib_meta",
]


class RLlibPolicy:
    """The RL module that drove ``car`` in training, as a policy (normalized actions,
    deterministic: the mean of the action distribution). ``predict_batch(obs)`` for
    many rows, ``policy(observation, info)`` for one car of the PettingZoo env."""

    action_mode = "normalized"

    def __init__(self, folder: str | Path, car: str) -> None:
        folder = Path(folder)
        if not folder.is_dir():
            raise ModelFolderError(f"{folder}: no such model folder")
        self.meta = read_rllib_meta(folder)
        modules = self.meta["policies"]
        if car not in modules:
            raise ModelFolderError(
                f"{folder}: no policy for car {car!r}; it has policies for {sorted(modules)}"
            )
        self.folder, self.car, self.module_id = folder, car, modules[car]
        self.action_map = self.meta["action_map"]
        scale = folder / SCALE_FILE
        if not scale.is_file():
            raise ModelFolderError(f"{folder}: not an RLlib model folder (no {SCALE_FILE})")
        with np.load(scale) as s:
            self._mean, self._std = s["mean"], s["std"]
            self._clip = float(s["clip_obs"])
        path = folder / MODULES_DIR / self.module_id
        if not path.is_dir():
            raise ModelFolderError(f"{folder}: no RL module {MODULES_DIR}/{self.module_id}")

        import_ray()  # a clear error where the 'distributed' extra is missing
        from ray.rllib.core.rl_module.rl_module import RLModule

        self.module = RLModule.from_checkpoint(str(path.resolve()))
        self._dist = self.module.get_inference_action_dist_cls()

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Observations scaled as in training (float32)."""
        scaled = (np.asarray(obs, np.float64) - self._mean) / self._std
        return np.clip(scaled, -self._clip, self._clip).astype(np.float32)

    def predict_batch(self, obs: np.ndarray) -> np.ndarray:
        """The env's normalized actions (n, 4) for raw observations (n, obs_size)."""
        import torch

        from f1_marl.rl.actions import to_env_actions  # deferred: SB3 (rl.actions)

        with torch.no_grad():
            out = self.module.forward_inference({"obs": torch.from_numpy(self.normalize(obs))})
            dist = self._dist.from_logits(out["action_dist_inputs"]).to_deterministic()
            action = dist.sample().numpy()
        return to_env_actions(action, self.action_map)

    def __call__(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action of one car (4,) float32."""
        return self.predict_batch(np.asarray(observation)[None, :])[0].astype(np.float32)


register_model_loader("rllib", RLlibPolicy, module=__name__, replace=True)
