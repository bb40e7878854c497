"""Reinforcement learning on the F1 environments (needs the ``rl`` extra: torch and
stable-baselines3; the only package of f1_marl that imports them).

* :mod:`f1_marl.rl.config` - training configs (TOML);
* :mod:`f1_marl.rl.train` - PPO self-play / against fixed drivers, SAC single car;
* :mod:`f1_marl.rl.saved` - model folders and :class:`LearnedPolicy`;
* :mod:`f1_marl.rl.vec_eval` - batched deterministic evaluation;
* :mod:`f1_marl.rl.curves` - the learning-curve figure.

Importing the package registers the model loaders of the policy kinds ``ppo`` and
``sac`` (:mod:`f1_marl.rl.saved`, which imports neither torch nor SB3 at import time).
"""

from f1_marl.rl import saved as saved  # registers the ppo/sac model loaders
