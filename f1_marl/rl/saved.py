"""A trained model as a folder that can be reloaded and evaluated anywhere.

``model.zip`` (the SB3 model), ``normalization.npz`` (the VecNormalize observation
statistics, read without pickle), ``vecnormalize.pkl`` (the whole VecNormalize, for
resuming), ``scenario.json`` (the scenario it was trained on), ``config.toml`` (the
training config) and ``meta.json`` (package and library versions, steps, wall time,
last evaluation).

The plain readers of a folder (:func:`read_meta`, :func:`read_scenario`,
:func:`read_json`, :class:`ModelFolderError`) are those of the drivers layer
(:mod:`f1_marl.drivers.model_folders`), re-exported here. Importing this module
registers the loaders of the policy kinds ``ppo`` and ``sac``
(:func:`~f1_marl.drivers.model_folders.register_model_loader`): a spec
``ppo:PATH`` then builds a :class:`LearnedPolicy`.
"""

from __future__ import annotations

import json
from functools import partial
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from f1_marl.drivers.model_folders import (
    CONFIG_FILE,
    META_FILE,
    SCENARIO_FILE,
    ModelFolderError,
    read_json,
    read_meta,
    read_scenario,
    register_model_loader,
)
from f1_marl.drivers.model_folders import need as _need
from f1_marl.fileio import atomic_path, atomic_write_text
from f1_marl.rl.config import TrainConfig, config_to_toml, load_config
from f1_marl.scenario import Scenario, scenario_to_dict

MODEL_FILE = "model.zip"
NORM_FILE = "normalization.npz"
VECNORM_FILE = "vecnormalize.pkl"

__all__ = [
    "CONFIG_FILE",
    "META_FILE",
    "MODEL_FILE",
    "NORM_FILE",
    "SCENARIO_FILE",
    "VECNORM_FILE",
    "LearnedPolicy",
    "ModelFolderError",
    "load_model",
    "read_config",
    "read_json",
    "read_meta",
    "read_scenario",
    "save_folder",
    "versions",
    "write_common_files",
]


def versions() -> dict[str, str]:
    """Versions of the package and the learning libraries."""
    out = {}
    for dist in ("f1_marl", "stable-baselines3", "torch", "numpy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "unknown"
    return out


def save_folder(
    folder: Path,
    model: Any,
    vecnorm: Any,
    scenario: Scenario,
    cfg: TrainConfig,
    meta: dict[str, Any],
) -> Path:
    """Write a model folder (see the module docstring); returns the folder. Every file
    is written atomically, ``meta.json`` last: an interrupted save leaves each file
    whole (the previous or the new one)."""
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(folder / MODEL_FILE) as tmp:
        model.save(tmp)
    with atomic_path(folder / VECNORM_FILE) as tmp:
        vecnorm.save(str(tmp))
    rms = vecnorm.obs_rms
    with atomic_path(folder / NORM_FILE) as tmp:
        np.savez(
            tmp,
            mean=rms.mean,
            var=rms.var,
            clip_obs=np.float64(vecnorm.clip_obs),
            epsilon=np.float64(vecnorm.epsilon),
        )
    write_common_files(folder, scenario, config_to_toml(cfg), cfg.algo, versions(), meta)
    return folder


def write_common_files(
    folder: Path,
    scenario: Scenario,
    config_text: str,
    algo: str,
    versions_: dict[str, str],
    meta: dict[str, Any],
    *,
    default: Any = None,
) -> None:
    """The files every model folder has (an SB3 one here, an RLlib one in
    :mod:`f1_marl.distributed.rllib_train`), each atomically and ``meta.json`` last
    (its commit): ``scenario.json``, ``config.toml`` (``config_text``) and
    ``meta.json`` (``algo``, ``versions_``, then ``meta``; ``default`` turns other
    values into JSON, numpy ones by default)."""
    atomic_write_text(folder / SCENARIO_FILE, json.dumps(scenario_to_dict(scenario), indent=1))
    atomic_write_text(folder / CONFIG_FILE, config_text)
    full = {"algo": algo, "versions": versions_, **meta}
    atomic_write_text(
        folder / META_FILE, json.dumps(full, indent=1, default=default or _plain)
    )


def read_config(folder: str | Path) -> TrainConfig:
    """The training config of the model."""
    return load_config(_need(Path(folder), CONFIG_FILE))


class LearnedPolicy:
    """A saved model as a policy (normalized actions, or physical ones for a physical
    action map such as ``"plan"``: ``action_mode``): ``predict_batch(obs)`` for many
    rows at once, ``policy(observation, info)`` for one car of the PettingZoo env.
    ``car``: the car it drives (a ``"plan"`` model then drives that car's plan; by
    default the rows cycle over the model's learners).

    Observations are normalized with the training statistics (``normalization.npz``)
    exactly as VecNormalize does; actions are the deterministic (mean) ones by default.
    """

    action_mode = "normalized"

    def __init__(
        self,
        folder: str | Path,
        algo: str | None = None,
        deterministic: bool = True,
        car: str | None = None,
    ):
        folder = Path(folder)
        if not folder.is_dir():
            raise ModelFolderError(f"{folder}: no such model folder")
        meta = read_meta(folder)
        if algo is not None and meta.get("algo") != algo:
            raise ModelFolderError(
                f"{folder}: the model was trained with {meta.get('algo')!r}, not {algo!r}"
            )
        self.folder = folder
        self.algo = meta.get("algo", algo)
        self.meta = meta
        self.deterministic = deterministic
        with np.load(_need(folder, NORM_FILE)) as norm:
            self._mean = norm["mean"]
            self._std = np.sqrt(norm["var"] + float(norm["epsilon"]))
            self._clip = float(norm["clip_obs"])
        self.action_map = meta.get("action_map", "env")
        self.line = None
        # deferred: SB3 (rl.actions, the action-map registry)
        from f1_marl.rl.actions import ACTION_MAPS, LINE_LOOKAHEAD_M, LineLaw, check_settings

        entry = ACTION_MAPS.get(self.action_map)  # an unknown one fails on predicting
        if entry is not None:
            check_settings(entry.name, meta.get(entry.name), str(folder))
        self.action_mode = "physical" if entry is not None and entry.physical else "normalized"
        if entry is not None and entry.law:
            learners = meta.get("learners")
            if self.action_map == "plan" and car is not None:
                learners = [car]  # its rows are this car's: its own plan
            self.line = LineLaw.for_scenario(
                read_scenario(folder),
                learners,
                float(meta.get("line_lookahead_m", LINE_LOOKAHEAD_M)),
                mapping=self.action_map,
                plan_folder=str(folder),
            )
            if self.line.phi_max.size > 1:  # rows of one car would cycle over the cars
                raise ModelFolderError(
                    f"{folder}: the {self.action_map!r} map of cars with different vehicle "
                    "constants "
                    "cannot drive a batch of one car's rows"
                )
        self.model = load_model(folder, self.algo)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Observations scaled as in training (float32)."""
        scaled = np.clip(
            (np.asarray(obs, np.float64) - self._mean) / self._std, -self._clip, self._clip
        )
        return scaled.astype(np.float32)

    def predict_batch(self, obs: np.ndarray) -> np.ndarray:
        """The env's normalized actions (n, 4) for raw observations (n, obs_size)."""
        from f1_marl.rl.actions import to_env_actions  # deferred: SB3 (rl.actions)

        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[1] != self._mean.shape[0]:
            raise ModelFolderError(
                f"{self.folder}: the model takes observations of {self._mean.shape[0]} values "
                f"(its training scenario: {SCENARIO_FILE}), got shape {obs.shape}: a "
                "scenario with another number of cars or other rules"
            )
        action, _ = self.model.predict(self.normalize(obs), deterministic=self.deterministic)
        return to_env_actions(action, self.action_map, obs, self.line)

    def __call__(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action of one car: normalized (4,) float32, or SI controls (5,) float64
        for a physical map (``action_mode``)."""
        action = self.predict_batch(np.asarray(observation)[None, :])[0]
        return action if self.action_mode == "physical" else action.astype(np.float32)


def load_model(folder: str | Path, algo: str, env: Any = None) -> Any:
    """The SB3 model of ``folder`` (on the CPU), attached to ``env`` when given."""
    from stable_baselines3 import PPO, SAC

    cls = {"ppo": PPO, "sac": SAC}.get(algo)
    if cls is None:
        raise ModelFolderError(f"{folder}: unknown algorithm {algo!r}")
    path = _need(Path(folder), MODEL_FILE)
    _check_model_zip(path)
    try:
        return cls.load(path, env=env, device="cpu")
    except ValueError as exc:  # SB3: spaces of the env and the model differ
        raise ModelFolderError(f"{path}: cannot drive this env ({exc})") from None
    except (KeyError, EOFError, RuntimeError, OSError) as exc:
        raise ModelFolderError(f"{path}: damaged SB3 model file ({type(exc).__name__}: "
                               f"{exc})") from None


def _check_model_zip(path: Path) -> None:
    """``path`` is an SB3 model archive: a zip holding ``data`` and ``policy.pth``
    (ModelFolderError naming the file and what is missing)."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            names = set(archive.namelist())
    except (zipfile.BadZipFile, OSError) as exc:
        raise ModelFolderError(f"{path}: not a readable SB3 model archive ({exc})") from None
    missing = sorted({"data", "policy.pth"} - names)
    if missing:
        raise ModelFolderError(f"{path}: not a complete SB3 model archive (no "
                               f"{', '.join(missing)} in it)")


def _plain(value: Any) -> Any:
    if hasattr(value, "item"):
        return value.item()
    if isinstance(value, tuple | set):
        return list(value)
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


def _load_learned(algo: str, folder: Path, car: str) -> LearnedPolicy:
    """The loader of the policy kind ``algo`` (``ppo:PATH``, ``sac:PATH``)."""
    return LearnedPolicy(folder, algo, car=car)


for _algo in ("ppo", "sac"):
    register_model_loader(_algo, partial(_load_learned, _algo), module=__name__, replace=True)
