"""The simulator: the one physics model stepped in space, for n cars at once.

Knows nothing of PettingZoo or Gymnasium (those wrappers live in :mod:`f1_marl.env`).

* :func:`build_model` - the static data of a race (mesh, cars, options);
* batched numpy path: :class:`SimState`, :func:`initial_state`, :func:`wake`,
  :func:`step` -> (:class:`SimState`, :class:`StepReport`), arrays (n_envs, n_cars);
* scalar path for one environment: :class:`RaceState`, :func:`race_start`,
  :func:`race_wake`, :func:`step_race` -> (:class:`RaceState`, :class:`RaceReport`);
* the per-car core shared by both: :func:`project_controls`, :func:`advance_car`,
  :func:`controls_from_normalized`, the reported limits :data:`LIMITS`.
"""

from f1_marl.sim.core import (
    LIMITS,
    MATHX,
    NPX,
    CarOutcome,
    advance_car,
    controls_from_normalized,
    project_controls,
)
from f1_marl.sim.model import SimModel, Tolerances, build_model
from f1_marl.sim.scalar import (
    CarReport,
    RaceReport,
    RaceState,
    race_start,
    race_wake,
    retire_cars,
    step_race,
)
from f1_marl.sim.simulator import (
    SimState,
    StepReport,
    collisions,
    initial_state,
    of_others,
    put_envs,
    retire,
    step,
    wake,
)

__all__ = [
    "LIMITS",
    "MATHX",
    "NPX",
    "CarOutcome",
    "advance_car",
    "controls_from_normalized",
    "project_controls",
    "Tolerances",
    "SimModel",
    "build_model",
    "CarReport",
    "RaceReport",
    "RaceState",
    "race_start",
    "race_wake",
    "retire_cars",
    "step_race",
    "SimState",
    "StepReport",
    "collisions",
    "initial_state",
    "of_others",
    "put_envs",
    "retire",
    "step",
    "wake",
]
