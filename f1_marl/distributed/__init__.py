"""Scale-out on Ray (the optional extra ``f1_marl[distributed]``).

* :mod:`f1_marl.distributed.cluster` - connect to a Ray cluster (or start a local one);
* :mod:`f1_marl.distributed.sweep` - ``f1-marl sweep SPEC --engine ray``: every case a
  Ray task, the local runner's files, records and resume;
* :mod:`f1_marl.distributed.rllib_env` - the batched races as an RLlib multi-agent env;
* :mod:`f1_marl.distributed.rllib_train` - ``f1-marl train CONFIG --engine rllib``;
* :mod:`f1_marl.distributed.rllib_policy` - a trained RLlib policy as a driver
  (``rllib:PATH``).

Ray is imported inside these modules' functions only: importing this package, or any
other part of :mod:`f1_marl`, never imports Ray.

Importing the package registers the model loader of the policy kind ``rllib``
(:mod:`f1_marl.distributed.rllib_policy`, Ray still not imported).
"""

from f1_marl.distributed import rllib_policy as rllib_policy  # registers the rllib loader
