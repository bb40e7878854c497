"""The reinforcement-learning side: PettingZoo and Gymnasium environments over the
simulator (:mod:`f1_marl.sim`). The only package that imports pettingzoo/gymnasium.

* :func:`parallel_env` - the PettingZoo ParallelEnv (:class:`F1RacingEnv`);
* :func:`env` - the same as an AEC env (``parallel_to_aec``); the package itself is
  callable the same way, so ``f1_marl.env(...)`` works although ``f1_marl.env`` is
  this package;
* :class:`SingleCarEnv` - one car learns, the others follow given policies; registered
  with Gymnasium as ``f1_marl/SingleCar-v0`` on import of this package;
* :class:`F1VecEnv` (:mod:`f1_marl.env.vec_env`, needs stable-baselines3, imported
  on first access of ``f1_marl.env.F1VecEnv``) - many races in one batch for
  parameter-sharing training.
"""

from __future__ import annotations

import sys
import types
from typing import Any

import gymnasium

from f1_marl.env.aec import F1AECEnv
from f1_marl.env.parallel import F1RacingEnv, Penalties
from f1_marl.env.wrappers import SINGLE_CAR_ID, SingleCarEnv


def parallel_env(**kwargs: Any) -> F1RacingEnv:
    """The PettingZoo parallel environment (arguments: see :class:`F1RacingEnv`)."""
    return F1RacingEnv(**kwargs)


def env(**kwargs: Any) -> F1AECEnv:
    """The AEC form of :func:`parallel_env` (PettingZoo's parallel_to_aec, with its
    order checks raising :class:`~f1_marl.errors.ResetNeededError`)."""
    return F1AECEnv(F1RacingEnv(**kwargs))


def __getattr__(name: str) -> Any:
    # F1VecEnv needs stable-baselines3 (the 'rl' extra): imported on first access only.
    if name in ("F1VecEnv", "BatchedDriver"):
        from f1_marl.env import vec_env

        return getattr(vec_env, name)
    raise AttributeError(f"module 'f1_marl.env' has no attribute {name!r}")


class _CallableModule(types.ModuleType):
    """This package, callable as the AEC constructor: ``f1_marl.env(...)`` (the
    package's name is also the conventional PettingZoo entry point)."""

    def __call__(self, **kwargs: Any):
        return env(**kwargs)


sys.modules[__name__].__class__ = _CallableModule

if SINGLE_CAR_ID not in gymnasium.registry:
    gymnasium.register(id=SINGLE_CAR_ID, entry_point="f1_marl.env.wrappers:SingleCarEnv")

__all__ = [
    "F1RacingEnv",
    "F1AECEnv",
    "F1VecEnv",
    "Penalties",
    "SingleCarEnv",
    "SINGLE_CAR_ID",
    "parallel_env",
    "env",
]
