"""Explicit straight-mode zones of a lap: a zone list checked, and its 0/1 mask over
the intervals of a mesh (the rule that finds zones itself is f1_marl.physics.aero_modes)."""

from __future__ import annotations

from typing import Any

import numpy as np


def check_straight_zones(
    value: Any, length: float | None = None
) -> tuple[tuple[float, float], ...]:
    """An explicit zone list checked: pairs [s_start, s_end] [m] of finite numbers with
    0 <= s_start < s_end (<= ``length``, the lap length S [m], when given), in increasing
    order without overlap. Raises ValueError saying what is wrong (callers add the file
    and field); a zone over the line is given as two, [s_a, S] and [0, s_b]."""
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"must be a list of [s_start, s_end] pairs in m, got {value!r}")
    zones: list[tuple[float, float]] = []
    for i, pair in enumerate(value):
        if (
            not isinstance(pair, (list, tuple))
            or len(pair) != 2
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in pair)
            or not all(np.isfinite(pair))
        ):
            raise ValueError(
                f"zone {i} must be a pair [s_start, s_end] of finite numbers, got {pair!r}"
            )
        a, b = float(pair[0]), float(pair[1])
        if not 0.0 <= a < b:
            raise ValueError(f"zone {i} [{a:g}, {b:g}] must have 0 <= s_start < s_end")
        if length is not None and b > length:
            raise ValueError(f"zone {i} [{a:g}, {b:g}] ends beyond the lap length S = {length:g} m")
        if zones and a < zones[-1][1]:
            raise ValueError(
                f"zone {i} [{a:g}, {b:g}] starts before zone {i - 1} ends ({zones[-1][1]:g} m):"
                " zones must be in increasing order without overlap"
            )
        zones.append((a, b))
    return tuple(zones)


def zone_mask(s: np.ndarray, zones: Any) -> np.ndarray:
    """The 0/1 straight-mode mask over the N-1 intervals of the nodes ``s`` [m] from
    explicit zones [s_start, s_end] [m]: 1 on an interval whose midpoint lies in a zone."""
    s = np.asarray(s, dtype=float)
    mid = 0.5 * (s[:-1] + s[1:])
    mask = np.zeros(mid.size)
    for a, b in zones:
        mask[(mid >= a) & (mid <= b)] = 1.0
    return mask
