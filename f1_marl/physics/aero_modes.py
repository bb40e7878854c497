"""Active aerodynamics (2026 rules): a straight mode (low drag, less downforce) on the
designated zones of the lap and the corner mode elsewhere.

A mode is a blend of the vehicle's coefficients, written once: :func:`mode_params`
gives the parameter namespace of a car whose straight-mode share is ``straight``
(0 corner mode, 1 straight mode; a number, an array or a CasADi symbol), with

* the drag coefficient c_d1 scaled by ``straight_drag_ratio``;
* the v^2 terms of the three envelopes (alpha2, beta_acc2, beta_dec2: the downforce's
  share of the grip) scaled by ``straight_downforce_ratio``.

Where the zones are is a property of the track, resolved once per mesh by
:func:`aero_mask`: an explicit list of zones (arc-length intervals [s_start, s_end] [m]
from a scenario's or a track file's ``[aero] straight_zones``, :func:`zone_mask`) or,
without one, the rule of :func:`straight_mode_mask`. The solver's intervals and the
simulator's steps read the same mask. With both ratios 1 (the ``f1-2025`` default)
the feature is off and nothing of it is built.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from f1_marl.track.corners import find_straights  # the one straight finder
from f1_marl.track.zones import zone_mask

#: Coefficients that differ between the modes, and the ratio field scaling each.
MODE_FIELDS: dict[str, str] = {
    "c_d1": "straight_drag_ratio",
    "alpha2": "straight_downforce_ratio",
    "beta_acc2": "straight_downforce_ratio",
    "beta_dec2": "straight_downforce_ratio",
}


def aero_modes_active(p: Any) -> bool:
    """Whether the straight mode differs from the corner mode (a ratio other than 1)."""
    return bool(
        np.any(np.asarray(p.straight_drag_ratio) != 1.0)
        or np.any(np.asarray(p.straight_downforce_ratio) != 1.0)
    )


def mode_params(p: Any, straight: Any) -> SimpleNamespace:
    """Parameters of a car in mode ``straight`` (0: corner, 1: straight; see module
    docstring): every field of ``p`` (a VehicleParams or a simulator namespace), the
    coefficients of :data:`MODE_FIELDS` blended, c = c_corner (1 + straight (ratio - 1))."""
    values = p.as_dict() if hasattr(p, "as_dict") else dict(vars(p))
    for name, ratio in MODE_FIELDS.items():
        values[name] = values[name] * (1.0 + straight * (values[ratio] - 1.0))
    return SimpleNamespace(**values)


def straight_mode_mask(ds: np.ndarray, curvature: np.ndarray, p: Any) -> np.ndarray:
    """The straight-mode zones of a lap as a 0/1 mask over its intervals (ds [m] and
    curvature [1/m] per interval). The rule: a straight is a run of intervals with
    |curvature| <= aero_zone_curvature_max, joined across the start/finish line; one at
    least aero_zone_length_min long is a zone, less its last aero_zone_end_trim metres
    (the car is back in corner mode when it brakes for the next corner)."""
    ds = np.asarray(ds, dtype=float)
    mask = np.zeros(ds.size)
    if np.all(np.abs(np.asarray(curvature, dtype=float)) <= p.aero_zone_curvature_max):
        mask[:] = 1.0  # no bend at all: the whole lap, untrimmed
        return mask
    for run in find_straights(
        ds, curvature, max_curvature=p.aero_zone_curvature_max, min_length=p.aero_zone_length_min
    ):
        to_end = run.length - np.cumsum(ds[run.intervals])  # m from each interval to the end
        mask[run.intervals[to_end >= p.aero_zone_end_trim]] = 1.0
    return mask


def aero_mask(mesh: Any, p: Any) -> np.ndarray:
    """The straight-mode mask of car ``p`` on ``mesh`` (0/1 over its N-1 intervals): the
    mesh's explicit zones (``mesh.straight_zones``, from the scenario or the track file)
    where it has them, else the rule of :func:`straight_mode_mask` with ``p``'s
    thresholds. The one function the NLP and the simulator build their mask with."""
    zones = getattr(mesh, "straight_zones", None)
    if zones is not None:
        return zone_mask(mesh.s, zones)
    return straight_mode_mask(mesh.ds, mesh.curvature, p)
