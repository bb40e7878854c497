"""Performance envelope (docs/spec.md): two friction ellipses reduced by the wake's
downforce loss C_z. Forces in N, speeds in m/s.

How the loss reduces the grip is the vehicle field ``grip_loss``:

* ``"envelope"`` (the paper): both ellipses scaled as a whole, usage <= (1 - C_z)^2;
* ``"downforce"``: only the downforce's share of each semi-axis, the v^2 term of its
  grip polynomial, is scaled by (1 - C_z); the mechanical grip (the other terms) stays.
"""

from __future__ import annotations

from typing import Any

from f1_marl.physics.ops import NP
from f1_marl.vehicle import VehicleParams


def _on_downforce(p: Any) -> bool:
    """Whether the wake scales only the v^2 terms (``grip_loss = "downforce"``)."""
    return p.grip_loss == "downforce"


def lat_force_max(v: Any, p: VehicleParams, c_z: Any = 0.0) -> Any:
    """Lateral grip limit F_lat,max = alpha2 v^2 + alpha1 v + alpha0 [N]; with a wake loss
    c_z [-] under ``grip_loss = "downforce"`` the v^2 term is scaled by (1 - c_z)."""
    if _on_downforce(p):
        return ((1.0 - c_z) * p.alpha2 * v + p.alpha1) * v + p.alpha0
    return (p.alpha2 * v + p.alpha1) * v + p.alpha0


def acc_force_max(v: Any, p: VehicleParams, c_z: Any = 0.0) -> Any:
    """Traction limit F_acc,max = beta_acc2 v^2 + beta_acc1 v + beta_acc0 [N] (v^2 term
    scaled by (1 - c_z) under ``grip_loss = "downforce"``)."""
    if _on_downforce(p):
        return ((1.0 - c_z) * p.beta_acc2 * v + p.beta_acc1) * v + p.beta_acc0
    return (p.beta_acc2 * v + p.beta_acc1) * v + p.beta_acc0


def dec_force_max(v: Any, p: VehicleParams, c_z: Any = 0.0) -> Any:
    """Braking limit F_dec,max = beta_dec2 v^2 + beta_dec1 v + beta_dec0 [N] (magnitude;
    v^2 term scaled by (1 - c_z) under ``grip_loss = "downforce"``)."""
    if _on_downforce(p):
        return ((1.0 - c_z) * p.beta_dec2 * v + p.beta_dec1) * v + p.beta_dec0
    return (p.beta_dec2 * v + p.beta_dec1) * v + p.beta_dec0


def envelope_cap(c_z: Any, p: Any) -> Any:
    """Right-hand side [-] of both ellipses in the wake c_z [-]: (1 - c_z)^2 when the loss
    scales the whole envelope (``"envelope"``), 1 when it is in the limits already."""
    if _on_downforce(p):
        return 1.0
    return (1.0 - c_z) ** 2


def lateral_grip(v: Any, c_z: Any, p: Any) -> Any:
    """Lateral force [N] the grip allows at speed v [m/s] in the wake c_z [-] with no
    longitudinal force: sqrt(cap) F_lat,max, written for each grip-loss model."""
    if _on_downforce(p):
        return lat_force_max(v, p, c_z)
    return (1.0 - c_z) * lat_force_max(v, p)


def split_longitudinal_force(F_long: Any, ops: Any = NP) -> tuple[Any, Any]:
    """Natural split of F_long [N] into (F_acc >= 0, F_dec <= 0), used by the simulator.

    The NLP keeps F_acc as a variable instead (docs/spec.md: F_long = F_acc + F_dec); any other
    split only tightens both ellipses, so the optimum uses this one.
    """
    return ops.fmax(F_long, 0.0), ops.fmin(F_long, 0.0)


def lateral_usage(v: Any, a_lat: Any, p: VehicleParams, c_z: Any = 0.0) -> Any:
    """Lateral term of both ellipses, (m a_lat / F_lat,max(v))^2 [-], a_lat in m/s^2."""
    return (p.m * a_lat / lat_force_max(v, p, c_z)) ** 2


def envelope_usage(
    v: Any, a_lat: Any, F_acc: Any, F_dec: Any, p: VehicleParams, c_z: Any = 0.0
) -> tuple[Any, Any]:
    """Left-hand sides of the two ellipses [-]: (F_lat/F_lat,max)^2 + (F_acc/F_acc,max)^2
    and the same with F_dec; feasible when each is <= :func:`envelope_cap` (c_z [-]
    enters the limits under ``grip_loss = "downforce"`` only)."""
    lat = lateral_usage(v, a_lat, p, c_z)
    return (
        lat + (F_acc / acc_force_max(v, p, c_z)) ** 2,
        lat + (F_dec / dec_force_max(v, p, c_z)) ** 2,
    )


def envelope_margins(
    v: Any, a_lat: Any, F_acc: Any, F_dec: Any, c_z: Any, p: VehicleParams
) -> tuple[Any, Any]:
    """Constraint values g_acc, g_dec [-] of the two ellipses; feasible when <= 0."""
    use_acc, use_dec = envelope_usage(v, a_lat, F_acc, F_dec, p, c_z)
    cap = envelope_cap(c_z, p)
    return use_acc - cap, use_dec - cap
