"""Every way to drive a car, and how drivers are compared.

* :mod:`~f1_marl.drivers.policies` - the policy interface, scripted, replayed, random
  and model drivers (below the environments: their SingleCarEnv drives opponents with
  them);
* :mod:`~f1_marl.drivers.specs` - drivers by name (``nash``, ``stackelberg:A``,
  ``ppo:PATH``, ...);
* :mod:`~f1_marl.drivers.model_folders` - model folders' plain readers and the registry
  of the loaders that the learning packages register (``ppo``, ``sac``, ``rllib``);
* :mod:`~f1_marl.drivers.policy_eval` - races of drivers with their metrics and the
  equilibrium reference;
* :mod:`~f1_marl.drivers.evaluation` - races of given policy objects;
* :mod:`~f1_marl.drivers.exploit` - open-loop regret of a driver.

The package imports nothing itself, so that the environments can import
:mod:`~f1_marl.drivers.policies` without loading the layers above them.
"""
