"""Model folders as the drivers layer sees them: the plain readers of a folder's
metadata, and the registry of the loaders that turn a folder into a policy.

A learned driver (policy spec ``ppo:PATH``, ``sac:PATH``, ``rllib:PATH``) is built in
two steps. The readers here check the folder and read its ``meta.json`` and
``scenario.json`` (plain JSON: no torch, SB3 or Ray); the policy itself is made by the
kind's *model loader*, which the package that trains such models registers when it is
imported (:func:`register_model_loader`): :mod:`f1_marl.rl.saved` the SB3 kinds
``ppo`` and ``sac``, :mod:`f1_marl.distributed.rllib_policy` the kind ``rllib``. The
drivers layer never imports them (they sit above it); the command line and every
module that trains or evaluates learned drivers import them, and where none is
registered the error names the module to import (:data:`LOADER_MODULES`).

This module imports only the ground floor and the scenario, so that the learning
packages can read and register through it without loading the games.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from f1_marl import fileio
from f1_marl.errors import F1MarlError
from f1_marl.scenario import Scenario, scenario_from_dict

if TYPE_CHECKING:  # the driving primitives load the OCP layer: for the types only
    from f1_marl.drivers.policies import Policy

SCENARIO_FILE = "scenario.json"
CONFIG_FILE = "config.toml"
META_FILE = "meta.json"
#: the ``algo`` of an RLlib model folder's meta.json
RLLIB_ALGO = "rllib-ppo"


class ModelFolderError(F1MarlError, ValueError):
    """A saved model folder is missing a file or was made by another algorithm; the
    message names the folder and the file."""


def need(folder: Path, name: str) -> Path:
    """``folder / name``, a ModelFolderError when it is not a file."""
    path = folder / name
    if not path.is_file():
        raise ModelFolderError(f"{folder}: not a saved model folder (no {name})")
    return path


def read_json(path: str | Path) -> Any:
    """The JSON content of ``path`` (a model folder's meta.json or scenario.json, a
    checkpoint's state.json); a torn or unreadable file is a ModelFolderError naming
    it."""
    return fileio.read_json(path, ModelFolderError)


def read_meta(folder: str | Path) -> dict[str, Any]:
    """The folder's meta.json (ModelFolderError naming it when it is not a JSON object)."""
    path = need(Path(folder), META_FILE)
    meta = read_json(path)
    if not isinstance(meta, dict):
        raise ModelFolderError(f"{path}: not a JSON object (a model folder's meta.json)")
    return meta


def read_scenario(folder: str | Path) -> Scenario:
    """The scenario the model was trained on."""
    path = need(Path(folder), SCENARIO_FILE)
    data = read_json(path)
    try:
        return scenario_from_dict(data)
    except (KeyError, TypeError, AttributeError) as exc:
        raise ModelFolderError(f"{path}: not a scenario file (missing or bad {exc})") from None


def read_rllib_meta(folder: str | Path) -> dict[str, Any]:
    """The folder's meta.json, checked to be an RLlib model folder."""
    path = Path(folder) / META_FILE
    if not path.is_file():
        raise ModelFolderError(f"{folder}: not an RLlib model folder (no {META_FILE})")
    meta = json.loads(path.read_text())
    if meta.get("algo") != RLLIB_ALGO:
        raise ModelFolderError(
            f"{folder}: the model was trained with {meta.get('algo')!r}, not {RLLIB_ALGO!r} "
            "(use ppo:PATH / sac:PATH for SB3 models)"
        )
    return meta


@dataclass(frozen=True)
class ModelLoader:
    """How the policy kind ``kind`` loads a model folder: ``load(folder, car) ->
    Policy``; ``module`` is the module that registered it."""

    kind: str
    load: Callable[[Path, str], Policy]
    module: str = ""


#: the registered model loaders by policy kind
MODEL_LOADERS: dict[str, ModelLoader] = {}

#: the modules that register the built-in kinds' loaders when imported (named in the
#: error when a kind has none; not imported from here: they sit above this layer)
LOADER_MODULES = {
    "ppo": "f1_marl.rl.saved",
    "sac": "f1_marl.rl.saved",
    "rllib": "f1_marl.distributed.rllib_policy",
}


def register_model_loader(
    kind: str, load: Callable[[Path, str], Policy], *, module: str = "", replace: bool = False
) -> ModelLoader:
    """Make ``load(folder, car)`` the loader of the policy kind ``kind``'s model
    folders (a learning package calls it when imported; ``module``: its name)."""
    key = str(kind).strip().lower()
    if key in MODEL_LOADERS and not replace:
        raise ModelFolderError(f"model loader {key!r} is already registered (replace=True)")
    entry = ModelLoader(key, load, module)
    MODEL_LOADERS[key] = entry
    return entry


def model_loader(kind: str) -> ModelLoader | None:
    """The registered loader of ``kind`` (None when no module registered one)."""
    return MODEL_LOADERS.get(kind)


def missing_loader_hint(kind: str) -> str:
    """What to import so that ``kind`` has a loader."""
    module = LOADER_MODULES.get(kind)
    if module is None:
        return (
            "register one with "
            f"f1_marl.drivers.model_folders.register_model_loader({kind!r}, ...)"
        )
    return f"import {module} first (it registers the loader; the command line does)"
