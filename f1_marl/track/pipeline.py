"""From a closed polyline to a :class:`~f1_marl.track.Track`: the one pipeline every
track goes through, whatever its source (TUMFTM CSV, the project's TOML layouts, raw
arrays): validate the values and the closed polyline, drop duplicate points, accept
bridges and refuse other self-crossings, fit the periodic smoothing spline, measure its
arc length and resample it uniformly in ``s`` (about 1 m). Bad data raises
TrackFormatError naming the source and the point, line or segment (docs/tracks.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from f1_marl._arrays import libm_arctan2, libm_power
from f1_marl.errors import TrackFormatError
from f1_marl.track.geometry import (
    DUPLICATE_TOL,
    arc_length_table,
    crossing_segments,
    fit_periodic_spline,
    winding_turns,
)
from f1_marl.track.limits import (
    MAX_CURVATURE,
    MAX_LAP_LENGTH,
    MAX_POINTS,
    MAX_WIDTH,
    MIN_LAP_LENGTH,
    MIN_WIDTH,
)
from f1_marl.track.model import Track

__all__ = [
    "CSV_SMOOTHING",
    "LAYOUT_SMOOTHING",
    "RESAMPLE_SPACING",
    "Where",
    "build_track",
    "track_from_points",
]

RESAMPLE_SPACING = 1.0
"""Target spacing [m] of the uniform arc-length samples stored in a Track."""
CSV_SMOOTHING = 5.0
"""Smoothing length [m] for measured centerlines (TUMFTM, raw arrays): wiggles shorter
than about 2*pi times this are filtered out (about 30 m), corners are kept."""
LAYOUT_SMOOTHING = 1.0
"""Smoothing length [m] for the project's exact segment layouts."""
_MIN_POINTS = 10
_MAX_VERTEX_TURN = 150.0  # [deg] a sharper turn at one point is a reversal, not a corner
_BRIDGE_MIN_ANGLE = 30.0  # [deg] a crossing at least this steep may be a bridge ...
_BRIDGE_MIN_SEPARATION = 100.0  # [m] ... between parts of the lap at least this far apart
_MAX_BRIDGES = 2


@dataclass(frozen=True)
class Where:
    """How to name a point in error messages: ``<source>: <unit> <label>``."""

    source: str
    unit: str
    labels: np.ndarray

    def at(self, index: int) -> str:
        return f"{self.source}: {self.unit} {self.labels[index]}"

    def subset(self, keep: np.ndarray) -> Where:
        return Where(self.source, self.unit, self.labels[keep])


def track_from_points(
    x: object,
    y: object,
    w_right: object,
    w_left: object,
    *,
    slope: object | None = None,
    name: str = "custom",
    source: str = "<arrays>",
    smoothing: float = CSV_SMOOTHING,
) -> Track:
    """A Track from a closed centerline polyline in metres (the last point joins the
    first; repeating the first point at the end is allowed), its widths [m] to the right
    and left of the driving direction, and optionally the slope [rad] at each point.
    ``smoothing`` [m] is the smoothing length of the centerline spline. Bad data raises
    TrackFormatError naming the point (``point i``, 0-based)."""
    if not (math.isfinite(smoothing) and smoothing > 0):
        raise ValueError(f"smoothing must be a length > 0 [m], got {smoothing!r}")
    arrays = [np.asarray(a, dtype=float) for a in (x, y, w_right, w_left)]
    n = arrays[0].size
    slope_arr = np.zeros(n) if slope is None else np.asarray(slope, dtype=float)
    for label, a in zip(
        ("x", "y", "w_right", "w_left", "slope"), [*arrays, slope_arr], strict=True
    ):
        if a.ndim != 1 or a.size != n:
            raise TrackFormatError(
                f"{source}: {label} must be a 1-D array of {n} values, got shape {a.shape}"
            )
    where = Where(source, "point", np.arange(n))
    return build_track(*arrays, slope_arr, name=name, where=where, smoothing=smoothing)


def build_track(
    x: np.ndarray,
    y: np.ndarray,
    w_right: np.ndarray,
    w_left: np.ndarray,
    slope: np.ndarray,
    *,
    name: str,
    where: Where,
    smoothing: float,
    description: str = "",
    source: str | None = None,
) -> Track:
    _check_values(x, y, w_right, w_left, slope, where)
    points = np.column_stack([x, y])
    keep = _distinct_points(points)
    points, where = points[keep], where.subset(keep)
    w_right, w_left, slope = w_right[keep], w_left[keep], slope[keep]
    _check_polyline(points, where)
    bridges = _check_crossings(points, where)

    spline, chord = fit_periodic_spline(points, smoothing)
    c_table, s_table = arc_length_table(spline, chord[-1])
    length = float(s_table[-1])
    m = max(int(round(length / RESAMPLE_SPACING)), 64)
    s = np.arange(m) * (length / m)
    c = np.interp(s, s_table, c_table)
    pos, d1, d2 = spline(c), spline(c, 1), spline(c, 2)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    # arctan2 and power through the C library: numpy's kernels for them differ by CPU
    # (AVX-512 or not) in the last bits, and every NLP is built from these two arrays
    curvature = -(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / libm_power(speed, 3.0)
    heading = np.unwrap(libm_arctan2(d1[:, 1], d1[:, 0]))
    _check_winding(heading, where)

    s_points = np.interp(chord[:-1], c_table, s_table)
    _check_curvature(curvature, s, s_points, length, where)

    def resample(values: np.ndarray) -> np.ndarray:
        return np.interp(s, s_points, values, period=length)

    return Track(
        name=name,
        source=where.source if source is None else source,
        length=length,
        s=s,
        x=pos[:, 0],
        y=pos[:, 1],
        heading=heading,
        curvature=curvature,
        w_right=resample(w_right),
        w_left=resample(w_left),
        slope=resample(slope),
        description=description,
        crossings=tuple(float(np.interp(b, c_table, s_table)) for b in bridges),
    )


def _check_winding(heading: np.ndarray, where: Where) -> None:
    turns = winding_turns(heading)
    if abs(turns) > 1:
        raise TrackFormatError(
            f"{where.source}: the centerline winds {abs(turns)} times around; a lap turns "
            "once (or zero times for a figure-eight)"
        )


def _check_curvature(
    curvature: np.ndarray, s: np.ndarray, s_points: np.ndarray, length: float, where: Where
) -> None:
    k = int(np.argmax(np.abs(curvature)))
    if abs(curvature[k]) > MAX_CURVATURE:
        offset = np.abs(s_points - s[k])
        nearest = int(np.argmin(np.minimum(offset, length - offset)))
        raise TrackFormatError(
            f"{where.at(nearest)}: the centerline curves with a radius of "
            f"{1.0 / abs(curvature[k]):.3g} m near s = {s[k]:.0f} m; the tightest accepted "
            f"is 1 / MAX_CURVATURE = {1.0 / MAX_CURVATURE:g} m"
        )


def _check_values(
    x: np.ndarray,
    y: np.ndarray,
    w_right: np.ndarray,
    w_left: np.ndarray,
    slope: np.ndarray,
    where: Where,
) -> None:
    if x.size > MAX_POINTS:
        raise TrackFormatError(
            f"{where.source}: {x.size} centerline points; at most MAX_POINTS = {MAX_POINTS} "
            "are read"
        )
    columns = {"x": x, "y": y, "w_right": w_right, "w_left": w_left, "slope": slope}
    for label, values in columns.items():
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            k = bad[0]
            raise TrackFormatError(f"{where.at(k)}: {label} is not finite ({values[k]})")
    for label in ("w_right", "w_left"):
        bad = np.flatnonzero(columns[label] <= 0)
        if bad.size:
            k = bad[0]
            raise TrackFormatError(f"{where.at(k)}: {label} must be > 0, got {columns[label][k]}")
    width = w_right + w_left
    bad = np.flatnonzero((width < MIN_WIDTH) | (width > MAX_WIDTH))
    if bad.size:
        k = bad[0]
        raise TrackFormatError(
            f"{where.at(k)}: the track width w_right + w_left = {width[k]:.4g} m is outside "
            f"MIN_WIDTH-MAX_WIDTH = {MIN_WIDTH:g}-{MAX_WIDTH:g} m"
        )
    bad = np.flatnonzero(np.abs(slope) >= np.pi / 4)
    if bad.size:
        k = bad[0]
        raise TrackFormatError(f"{where.at(k)}: slope must be within +-45 deg, got {slope[k]} rad")


def _distinct_points(points: np.ndarray) -> np.ndarray:
    """Indices of the points that differ from their successor (cyclically): drops
    repeated points, including a last point that repeats the first."""
    if len(points) < 2:
        return np.arange(len(points))
    step = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
    keep = np.flatnonzero(step > DUPLICATE_TOL)
    return keep if keep.size else np.array([0])


def _check_polyline(points: np.ndarray, where: Where) -> None:
    n = len(points)
    if n == 1:
        raise TrackFormatError(f"{where.source}: the polyline collapses to a single point")
    if n < _MIN_POINTS:
        raise TrackFormatError(
            f"{where.source}: only {n} distinct points; a track needs at least {_MIN_POINTS}"
        )
    seg = np.roll(points, -1, axis=0) - points
    seg_len = np.linalg.norm(seg, axis=1)
    total = seg_len.sum()
    if total < MIN_LAP_LENGTH:
        raise TrackFormatError(
            f"{where.source}: the centerline is only {total:.3g} m long; a track needs at "
            f"least MIN_LAP_LENGTH = {MIN_LAP_LENGTH:.0f} m (coordinates in kilometres?)"
        )
    if total > MAX_LAP_LENGTH:
        raise TrackFormatError(
            f"{where.source}: the centerline is {total:.4g} m long; at most MAX_LAP_LENGTH = "
            f"{MAX_LAP_LENGTH:.0f} m is accepted (coordinates in millimetres or scaled?)"
        )
    typical = float(np.median(seg_len))
    gap = seg_len[-1]
    if gap > 5.0 * typical and gap > 50.0:
        raise TrackFormatError(
            f"{where.source}: the polyline is not closed: its last point "
            f"({where.unit} {where.labels[-1]}) is {gap:.1f} m from its first "
            f"({where.unit} {where.labels[0]}), the typical spacing is {typical:.1f} m"
        )
    unit = seg / seg_len[:, None]
    cos_turn = np.sum(unit * np.roll(unit, 1, axis=0), axis=1)
    sharp = np.flatnonzero(cos_turn < np.cos(np.radians(_MAX_VERTEX_TURN)))
    if sharp.size:
        k = sharp[0]
        turn = np.degrees(np.arccos(np.clip(cos_turn[k], -1.0, 1.0)))
        raise TrackFormatError(
            f"{where.at(k)}: the centerline reverses direction (turns {turn:.0f} deg at this "
            "point): an out-of-order or stray point?"
        )


def _distinct_crossings(
    first: np.ndarray, second: np.ndarray, length: float, tol: float
) -> np.ndarray:
    """The chord positions [m] of the distinct crossings among segment pairs that meet at
    chord positions (``first[k]``, ``second[k]``) of a closed polyline of ``length`` [m]:
    pairs whose two positions both lie within ``tol`` [m] of another pair's (either way
    round, and periodic over the lap) are one crossing, where the line passes through a
    vertex on it, the lap's first point included. Each crossing is reported at its
    smallest chord position."""

    def near(a: float, b: float) -> bool:
        d = abs(a - b) % length
        return min(d, length - d) <= tol

    clusters: list[list[tuple[float, float]]] = []
    for a, b in zip(first.tolist(), second.tolist(), strict=True):
        for cluster in clusters:
            x, y = cluster[0]
            if (near(a, x) and near(b, y)) or (near(a, y) and near(b, x)):
                cluster.append((a, b))
                break
        else:
            clusters.append([(a, b)])
    return np.sort([min(p for pair in c for p in pair) for c in clusters])


def _check_crossings(points: np.ndarray, where: Where) -> list[float]:
    """Raise on a self-intersecting centerline; return the chord positions [m] of the
    crossings accepted as bridges (steep crossings of parts of the lap far apart)."""
    i, j = crossing_segments(points)
    if i.size == 0:
        return []
    seg = np.roll(points, -1, axis=0) - points
    seg_len = np.linalg.norm(seg, axis=1)
    chord = np.concatenate([[0.0], np.cumsum(seg_len)])
    separation = np.abs(chord[j] - chord[i])
    separation = np.minimum(separation, chord[-1] - separation)
    cos_angle = np.abs(np.sum(seg[i] * seg[j], axis=1)) / (seg_len[i] * seg_len[j])
    angle = np.degrees(np.arccos(np.clip(cos_angle, 0.0, 1.0)))
    bridge = (angle >= _BRIDGE_MIN_ANGLE) & (
        separation >= max(_BRIDGE_MIN_SEPARATION, 20.0 * np.median(seg_len))
    )
    if not bridge.all():
        k = int(np.flatnonzero(~bridge)[0])
        a, b = i[k], j[k]
        raise TrackFormatError(
            f"{where.source}: the centerline crosses itself: the part at {where.unit} "
            f"{where.labels[a]} crosses the part at {where.unit} {where.labels[b]} near "
            f"(x, y) = ({points[a, 0]:.1f}, {points[a, 1]:.1f}) m, at {angle[k]:.0f} deg, "
            f"{separation[k]:.0f} m apart along the lap (only steep crossings of distant "
            "parts are accepted, as bridges)"
        )
    positions = _distinct_crossings(chord[i], chord[j], chord[-1], 2.0 * seg_len.max())
    if positions.size > _MAX_BRIDGES:
        raise TrackFormatError(
            f"{where.source}: the centerline crosses itself {positions.size} times; at most "
            f"{_MAX_BRIDGES} crossings (bridges) are accepted"
        )
    return positions.tolist()
