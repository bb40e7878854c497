"""The one physics model (spec sections 2, 3, 5), written once over an ``ops`` namespace.

Every function evaluates on numpy scalars and arrays (``ops.NP``, the default) and on
CasADi symbols (``ops.CA``): the simulator and the NLP transcription share this code.
"""

from f1_marl.physics.aero import (
    aero_power,
    collision_margin,
    combine_reductions,
    d_down_lat,
    d_down_long,
    d_drag_lat,
    d_drag_long,
    external_power,
    rolling_power,
    slope_power,
    wake_factors,
)
from f1_marl.physics.dynamics import (
    CONTROL_NAMES,
    STATE_NAMES,
    Control,
    State,
    centerline_speed,
    euler_step,
    space_derivatives,
    time_derivatives,
)
from f1_marl.physics.envelope import (
    acc_force_max,
    dec_force_max,
    envelope_margins,
    envelope_usage,
    lat_force_max,
    split_longitudinal_force,
)
from f1_marl.physics.ops import CA, MATH, NP, ops_for
from f1_marl.physics.powertrain import (
    battery_power,
    engine_power,
    gearbox_power,
    internal_battery_power,
    mguk_dc_power,
    mguk_mech_power,
    propulsive_power,
    pu_power,
)

__all__ = [
    "CA",
    "MATH",
    "NP",
    "ops_for",
    "State",
    "Control",
    "STATE_NAMES",
    "CONTROL_NAMES",
    "engine_power",
    "pu_power",
    "gearbox_power",
    "propulsive_power",
    "mguk_dc_power",
    "mguk_mech_power",
    "battery_power",
    "internal_battery_power",
    "aero_power",
    "rolling_power",
    "slope_power",
    "external_power",
    "wake_factors",
    "combine_reductions",
    "collision_margin",
    "d_drag_long",
    "d_down_long",
    "d_drag_lat",
    "d_down_lat",
    "lat_force_max",
    "acc_force_max",
    "dec_force_max",
    "envelope_usage",
    "envelope_margins",
    "split_longitudinal_force",
    "centerline_speed",
    "time_derivatives",
    "space_derivatives",
    "euler_step",
]
