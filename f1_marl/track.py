"""Track geometry: centerline, curvature, widths, slope, and the optimisation mesh.

Conventions (docs/model-spec.md, section 1): ``s`` is the centerline arc length in
``[0, S)``; ``y`` is the lateral offset, positive to the RIGHT of the driving direction;
the curvature ``gamma`` is positive when the track turns RIGHT (towards +y), so that
``1 - y * gamma > 0`` holds on the inside of a corner. In world x-y coordinates
(counter-clockwise positive) a right turn is clockwise: ``gamma = -dpsi/ds`` with the
heading ``psi = atan2(dy, dx)``, and "right" of heading ``psi`` is ``(sin psi, -cos psi)``.

Every track, whatever its source (a TUMFTM CSV file, the project's TOML layouts, raw
arrays), goes through one pipeline: validate the closed polyline, fit a periodic
smoothing spline, measure its arc length, resample it uniformly in ``s`` (about 1 m).
See docs/tracks.md for the file formats, the look-up order and the mesh.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.error import URLError
from urllib.request import urlopen

import numpy as np
import scipy.sparse as sparse
from scipy.interpolate import BSpline, CubicHermiteSpline
from scipy.ndimage import gaussian_filter1d
from scipy.sparse.linalg import spsolve
from scipy.spatial import cKDTree

from f1_marl._paths import data_dir
from f1_marl.errors import TrackFormatError, TrackNotFoundError

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

__all__ = [
    "Mesh",
    "Track",
    "builtin_track_names",
    "default_mesh_size",
    "download_track",
    "load_track",
    "read_project_track",
    "read_tumftm_csv",
    "track_from_points",
    "user_cache_dir",
]

# --- Geometry pipeline settings ------------------------------------------------------
RESAMPLE_SPACING = 1.0
"""Target spacing [m] of the uniform arc-length samples stored in a Track."""
CSV_SMOOTHING = 5.0
"""Smoothing length [m] for measured centerlines (TUMFTM, raw arrays): wiggles shorter
than about 2*pi times this are filtered out (about 30 m), corners are kept."""
LAYOUT_SMOOTHING = 1.0
"""Smoothing length [m] for the project's exact segment layouts."""
_KNOT_SPACING = 2.5  # [m] at most, between the knots of the smoothing spline
_MIN_POINTS = 10
_MIN_LENGTH = 50.0  # [m]
_DUPLICATE_TOL = 1e-6  # [m] consecutive points closer than this are one point
_MAX_VERTEX_TURN = 150.0  # [deg] a sharper turn at one point is a reversal, not a corner
_BRIDGE_MIN_ANGLE = 30.0  # [deg] a crossing at least this steep may be a bridge ...
_BRIDGE_MIN_SEPARATION = 100.0  # [m] ... between parts of the lap at least this far apart
_MAX_BRIDGES = 2

# --- Mesh settings -----------------------------------------------------------------
_MESH_SMOOTHING = 30.0  # [m] Gaussian sigma applied to |gamma| for the mesh density
_MIN_MESH_NODES = 10

# --- TUMFTM racetrack database -------------------------------------------------------
TUMFTM_COMMIT = "e59595d1f3573b30d1ded6a08984935b957688e0"
TUMFTM_URL = (
    "https://raw.githubusercontent.com/TUMFTM/racetrack-database/{commit}/tracks/{name}.csv"
)
_TUMFTM_COLUMNS = ("x_m", "y_m", "w_tr_right_m", "w_tr_left_m")
# SHA-256 of the files at TUMFTM_COMMIT (computed from the copies in ../shared/tracks).
_TUMFTM_SHA256 = {
    "Austin": "60d46180320177ba49bec61bad390872039222dbab225fe12781ca662becda55",
    "BrandsHatch": "9c69b09cef717d8abffc7c9450e59d7e339ac0dd0c7ed8121d73fe2f373145bb",
    "Budapest": "3c25a55841af6de1e78a366593108835738d78e75cedfb7acd11c9b36da53d5a",
    "Catalunya": "8d6dc9d50e98bdecd818cb880a4b12bb5cec25d699a6b774e0b593c0f8a9da5e",
    "Hockenheim": "5eb6b7d8ff7b9fc905b38caed9a65d8e76e4bd7af5af9ba82aecdf4a6e0eacc5",
    "IMS": "4254dc23f263bbe6c85c67e48d9a466e4f710da03f1370dff3fdc378de705471",
    "Melbourne": "f9ea4395a25dc4189d8b8c692ce9656682de62ad7b784dfd7c024ac8d4f245e9",
    "MexicoCity": "fc16f83e3e81308a47b8726439f0ff3bb7ce7593f0fdcea053d61e47a14c89f3",
    "Montreal": "0b27cf74193ea20ebab058a300cd935d2c07bb6003a898e108febcd63a3c42be",
    "Monza": "4b5993986e67950df1b89efa03a4df02127f07b7213985917f0bad27ad3d48b6",
    "MoscowRaceway": "843c0f47e7210b5c9bfb3bf2f55cfee02cced0970f9b711a951b650c5cad3753",
    "Norisring": "8857d3c362ad2923c1f93c8d257498f50459770b9021adcc7969b71085c31d9a",
    "Nuerburgring": "9fea2a9daa25311bb251be416140b6c55cb2e53bb4f69c28f512fbfce25a3f87",
    "Oschersleben": "9ce893ee1fde37cc0626d654b765e65cd7159ffca922496ab881d61cad6ab304",
    "Sakhir": "bc3c23da42f9474dbf5700341037bb45521acaa2ad1389bd0a48540fe179ee7a",
    "SaoPaulo": "7383caa2b7af9af6c321aa5442cc5b47b6cfe1a56f70b56f3216ba1a3c015a04",
    "Sepang": "89ee026fd439e9b41311fc742b44efb120c3c1148f55e5963b38b62971352eaf",
    "Shanghai": "3bef7580e6ec9f8e2daac23445c4c81ae23e13aa6b92e4204281e143eabee277",
    "Silverstone": "27c51454e81780a75c353d3e6c9f73dbbcd1e82139782e95bd722ade19736e39",
    "Sochi": "caf3f00d78a7b54aeab131d2a8f263131c33d5431292a05dcbaaad49a19c351c",
    "Spa": "952673dfa772427be8a9013b8c1cb5ff5935f85c0c21d2a223adb04c6d640c8a",
    "Spielberg": "277b2854c4323021b10b6b63ebfe6a6cc971f494c0728202e910d67d7d65dc8c",
    "Suzuka": "b4d3e325edd1e85e4e73765a80f7203b741e6dff5cceec4260390716c10eee67",
    "YasMarina": "befab5a3be5a6ab320ce16d5ac5ec9016d633c5d6e739b9483f4d6364f0fe017",
    "Zandvoort": "f3f2a82c9f41bcee8d7161a6ad6c0b8e6d4b902dd772459918c9fe7f7451bc59",
}

# --- Project TOML format -------------------------------------------------------------
_LAYOUT_CLOSURE_DISTANCE = 0.5  # [m]
_LAYOUT_CLOSURE_HEADING = 0.5  # [deg]
_LAYOUT_CLOSURE_ELEVATION = 0.5  # [m]
_LAYOUT_SPACING = 1.0  # [m] between the generated centerline points
_MAX_GRADE = 0.5  # rise/run
_TRACK_KEYS = {"name", "description", "width_left", "width_right", "transition"}
_STRAIGHT_KEYS = {"kind", "length", "width_left", "width_right", "grade"}
_ARC_KEYS = _STRAIGHT_KEYS - {"length"} | {"radius", "angle", "direction", "transition"}


def _as_float_array(s: object) -> np.ndarray:
    return np.asarray(s, dtype=float)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class Track:
    """A closed race track, resampled uniformly in arc length (about 1 m).

    All ``*_at`` methods and ``position`` are vectorised over ``s`` [m] and periodic:
    ``s`` is taken modulo ``length``. Arrays are read-only.
    """

    name: str
    source: str
    """File path, or ``builtin:<name>`` for the project's own tracks."""
    length: float
    """S [m]: centerline arc length of the closed loop."""
    s: np.ndarray
    """[m] uniform samples, s[0] = 0, s[-1] < length (the last point is not repeated)."""
    x: np.ndarray
    """[m] centerline world x."""
    y: np.ndarray
    """[m] centerline world y."""
    heading: np.ndarray
    """psi [rad] = atan2(dy/ds, dx/ds), unwrapped along the lap."""
    curvature: np.ndarray
    """gamma [1/m], positive when the track turns right."""
    w_right: np.ndarray
    """[m] distance from the centerline to the right track edge, > 0."""
    w_left: np.ndarray
    """[m] distance from the centerline to the left track edge, > 0."""
    slope: np.ndarray
    """theta [rad], positive uphill in the driving direction; 0 where unknown."""
    description: str = ""
    crossings: tuple[float, ...] = ()
    """Arc lengths [m] where the centerline passes over (or under) another part of the
    lap: steep crossings of distant parts, accepted as bridges (e.g. Suzuka)."""
    _psi: CubicHermiteSpline = field(init=False, repr=False)
    _px: CubicHermiteSpline = field(init=False, repr=False)
    _py: CubicHermiteSpline = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("s", "x", "y", "heading", "curvature", "w_right", "w_left", "slope"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))
        s_ext = np.append(self.s, self.length)
        psi_ext = np.append(self.heading, self.heading[0] - self.total_turning)
        gamma_ext = np.append(self.curvature, self.curvature[0])
        cos_ext, sin_ext = np.cos(psi_ext), np.sin(psi_ext)
        object.__setattr__(self, "_psi", CubicHermiteSpline(s_ext, psi_ext, -gamma_ext))
        object.__setattr__(
            self, "_px", CubicHermiteSpline(s_ext, np.append(self.x, self.x[0]), cos_ext)
        )
        object.__setattr__(
            self, "_py", CubicHermiteSpline(s_ext, np.append(self.y, self.y[0]), sin_ext)
        )

    # --- pointwise queries ------------------------------------------------------------
    @property
    def total_turning(self) -> float:
        """Integral of gamma over one lap [rad]: +2*pi clockwise (right-hand), -2*pi
        counter-clockwise, 0 for a figure-eight with one bridge."""
        return -2.0 * np.pi * _turns(self.heading)

    def _wrap(self, s: object) -> tuple[np.ndarray, np.ndarray]:
        s = _as_float_array(s)
        laps = np.floor(s / self.length)
        return s - laps * self.length, laps

    def heading_at(self, s: object) -> np.ndarray:
        """Heading psi [rad] at arc length ``s`` [m], continuous in ``s``:
        ``heading_at(s + S) = heading_at(s) - total_turning`` (the same angle mod 2*pi)."""
        s_mod, laps = self._wrap(s)
        return self._psi(s_mod) - laps * self.total_turning

    def curvature_at(self, s: object) -> np.ndarray:
        """Curvature gamma [1/m] at ``s`` [m]: exactly ``-d heading_at / ds``."""
        s_mod, _ = self._wrap(s)
        return -self._psi(s_mod, 1)

    def mean_curvature(self, s0: object, s1: object) -> np.ndarray:
        """Exact mean curvature [1/m] over each interval ``[s0, s1]`` [m], ``s1 > s0``:
        ``-(heading(s1) - heading(s0)) / (s1 - s0)``, so Euler steps of the heading with
        it land exactly on the centerline heading."""
        s0, s1 = np.broadcast_arrays(_as_float_array(s0), _as_float_array(s1))
        if np.any(~(s1 > s0)):
            raise ValueError("mean_curvature needs s1 > s0 elementwise")
        return -(self.heading_at(s1) - self.heading_at(s0)) / (s1 - s0)

    def widths_at(self, s: object) -> tuple[np.ndarray, np.ndarray]:
        """Track widths ``(w_right, w_left)`` [m] at ``s`` [m]."""
        s = _as_float_array(s)
        return (
            np.interp(s, self.s, self.w_right, period=self.length),
            np.interp(s, self.s, self.w_left, period=self.length),
        )

    def slope_at(self, s: object) -> np.ndarray:
        """Road slope theta [rad] at ``s`` [m], positive uphill."""
        return np.interp(_as_float_array(s), self.s, self.slope, period=self.length)

    def position(self, s: object, y: object = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """World coordinates ``(X, Y)`` [m] of the point at arc length ``s`` [m] and
        lateral offset ``y`` [m] (positive to the right of the driving direction)."""
        s_mod, _ = self._wrap(s)
        psi = self._psi(s_mod)
        y = _as_float_array(y)
        return self._px(s_mod) + y * np.sin(psi), self._py(s_mod) - y * np.cos(psi)

    def boundaries(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Track edges for plotting: ``(x_right, y_right, x_left, y_left)`` [m] at the
        samples ``s``, closed (the first point repeated at the end)."""
        s = np.append(self.s, self.length)
        w_right, w_left = self.widths_at(s)
        x_right, y_right = self.position(s, w_right)
        x_left, y_left = self.position(s, -w_left)
        return x_right, y_right, x_left, y_left

    # --- mesh and description ------------------------------------------------------
    def mesh(self, n: int | None = None, *, refinement: float = 4.0) -> Mesh:
        """The optimisation mesh: ``n`` nodes from s = 0 to s = S (the finish line is the
        start), denser where the track curves.

        The node density is ``1 + refinement * g(s) / max(g)`` with ``g`` the |gamma|
        smoothed by a periodic Gaussian (sigma 30 m), so the longest step is at most
        about ``1 + refinement`` times the shortest; ``refinement=0`` gives a uniform
        mesh. ``n`` defaults to ``default_mesh_size(length)``.
        """
        n = default_mesh_size(self.length) if n is None else n
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < _MIN_MESH_NODES:
            raise ValueError(f"mesh size n must be an integer >= {_MIN_MESH_NODES}, got {n!r}")
        if not (np.isfinite(refinement) and refinement >= 0):
            raise ValueError(f"refinement must be finite and >= 0, got {refinement!r}")
        s_nodes = self._mesh_nodes(int(n), float(refinement))
        s0, s1 = s_nodes[:-1], s_nodes[1:]
        w_right, w_left = self.widths_at(s_nodes)
        return Mesh(
            track=self,
            s=s_nodes,
            ds=np.diff(s_nodes),
            curvature=self.mean_curvature(s0, s1),
            slope=(self._slope_integral(s1) - self._slope_integral(s0)) / (s1 - s0),
            w_right=w_right,
            w_left=w_left,
        )

    def _mesh_nodes(self, n: int, refinement: float) -> np.ndarray:
        h = self.length / self.s.size
        g = gaussian_filter1d(np.abs(self.curvature), _MESH_SMOOTHING / h, mode="wrap")
        density = 1.0 + refinement * g / g.max()
        density = np.append(density, density[0])
        cumulative = np.concatenate([[0.0], np.cumsum(0.5 * h * (density[1:] + density[:-1]))])
        s_ext = np.append(self.s, self.length)
        nodes = np.interp(np.linspace(0.0, cumulative[-1], n), cumulative, s_ext)
        nodes[0], nodes[-1] = 0.0, self.length
        return nodes

    def _slope_integral(self, s: np.ndarray) -> np.ndarray:
        """Integral of the piecewise-linear slope from 0 to ``s`` [rad m], s in [0, S]."""
        h = self.length / self.s.size
        ext = np.append(self.slope, self.slope[0])
        cumulative = np.concatenate([[0.0], np.cumsum(0.5 * h * (ext[1:] + ext[:-1]))])
        k = np.minimum((s / h).astype(int), self.s.size - 1)
        t = s - k * h
        return cumulative[k] + t * ext[k] + 0.5 * t * t * (ext[k + 1] - ext[k]) / h

    def _corners(self, min_curvature: float = 1.0 / 400.0, min_turn_deg: float = 15.0) -> int:
        """Number of corners: runs of |gamma| > min_curvature of one sign turning more
        than min_turn_deg."""
        h = self.length / self.s.size
        sign = np.where(self.curvature > min_curvature, 1, 0)
        sign = np.where(self.curvature < -min_curvature, -1, sign)
        start = int(np.argmin(np.abs(sign)))  # start in a straight so no run wraps
        sign, gamma = np.roll(sign, -start), np.roll(self.curvature, -start)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], sign, [0]])))
        turns = [abs(gamma[a:b].sum() * h) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        runs = [t for t, a in zip(turns, edges[:-1], strict=True) if sign[a] != 0]
        return sum(1 for t in runs if np.degrees(t) > min_turn_deg)

    def summary(self) -> str:
        """A few lines describing the track (for the CLI)."""
        k = int(np.argmax(np.abs(self.curvature)))
        direction = {1: "clockwise", -1: "counter-clockwise", 0: "figure-eight"}[
            int(np.sign(round(self.total_turning / (2 * np.pi))))
        ]
        mesh = self.mesh()
        width = self.w_right + self.w_left
        lines = [
            f"{self.name} ({self.source})",
            f"  length {self.length:.1f} m, {direction}, {self._corners()} corners"
            + (f", {len(self.crossings)} bridge crossing(s)" if self.crossings else ""),
            f"  min radius {1.0 / abs(self.curvature[k]):.1f} m at s = {self.s[k]:.0f} m",
            f"  width {width.min():.1f}-{width.max():.1f} m "
            f"(right {self.w_right.min():.1f}-{self.w_right.max():.1f}, "
            f"left {self.w_left.min():.1f}-{self.w_left.max():.1f})",
            f"  slope {np.degrees(self.slope.min()):+.1f} to "
            f"{np.degrees(self.slope.max()):+.1f} deg",
            f"  default mesh N = {mesh.n}, ds {mesh.ds.min():.1f}-{mesh.ds.max():.1f} m",
        ]
        if self.description:
            lines.insert(1, f"  {self.description}")
        return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class Mesh:
    """The nodes ``s^1 < ... < s^N`` that every car is stepped on (closed lap).

    Per-step arrays (``ds``, ``curvature``, ``slope``) have N-1 entries, the step k
    going from ``s[k]`` to ``s[k+1]``; node arrays (``s``, widths) have N.
    """

    track: Track
    s: np.ndarray
    """[m] N nodes: s[0] = 0, s[-1] = track.length, strictly increasing."""
    ds: np.ndarray
    """[m] N-1 step lengths."""
    curvature: np.ndarray
    """[1/m] N-1 exact mean curvatures over the steps (sum(curvature*ds) is the total
    turning), so an Euler step of the heading is exact on the centerline."""
    slope: np.ndarray
    """[rad] N-1 mean slopes over the steps."""
    w_right: np.ndarray
    """[m] N right widths at the nodes."""
    w_left: np.ndarray
    """[m] N left widths at the nodes."""

    def __post_init__(self) -> None:
        for name in ("s", "ds", "curvature", "slope", "w_right", "w_left"):
            object.__setattr__(self, name, _readonly(getattr(self, name)))

    @property
    def n(self) -> int:
        """N, the number of nodes."""
        return int(self.s.size)

    def y_bounds(self, w_car: float) -> tuple[np.ndarray, np.ndarray]:
        """Track limits of the car's centre ``(y_min, y_max)`` [m] at the N nodes for a
        car ``w_car`` [m] wide: ``(-(w_left - w_car/2), w_right - w_car/2)``."""
        y_min = -(self.w_left - 0.5 * w_car)
        y_max = self.w_right - 0.5 * w_car
        narrow = np.flatnonzero(y_max <= y_min)
        if narrow.size:
            k = narrow[0]
            raise ValueError(
                f"track {self.track.name!r} is narrower than the car (w_car = {w_car} m) at "
                f"{narrow.size} node(s), first at s = {self.s[k]:.1f} m "
                f"(width {self.w_left[k] + self.w_right[k]:.2f} m)"
            )
        return y_min, y_max

    def node_curvature(self) -> np.ndarray:
        """Curvature gamma [1/m] at the N nodes (for plots and observations)."""
        return self.track.curvature_at(self.s)


def default_mesh_size(length_m: float) -> int:
    """Default number of mesh nodes for a lap of ``length_m`` [m]: one per 10 m,
    clipped to the paper's range 430-600 (Catalunya 4.65 km -> 465, Monza 5.79 km ->
    579; tracks under 4.3 km get 430, over 6 km get 600)."""
    return int(np.clip(round(length_m / 10.0), 430, 600))


# --- Building a track from points ------------------------------------------------------


@dataclass(frozen=True)
class _Where:
    """How to name a point in error messages: ``<source>: <unit> <label>``."""

    source: str
    unit: str
    labels: np.ndarray

    def at(self, index: int) -> str:
        return f"{self.source}: {self.unit} {self.labels[index]}"

    def subset(self, keep: np.ndarray) -> _Where:
        return _Where(self.source, self.unit, self.labels[keep])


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
    where = _Where(source, "point", np.arange(n))
    return _build_track(*arrays, slope_arr, name=name, where=where, smoothing=smoothing)


def _build_track(
    x: np.ndarray,
    y: np.ndarray,
    w_right: np.ndarray,
    w_left: np.ndarray,
    slope: np.ndarray,
    *,
    name: str,
    where: _Where,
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

    spline, chord = _fit_periodic_spline(points, smoothing)
    c_table, s_table = _arc_length_table(spline, chord[-1])
    length = float(s_table[-1])
    m = max(int(round(length / RESAMPLE_SPACING)), 64)
    s = np.arange(m) * (length / m)
    c = np.interp(s, s_table, c_table)
    pos, d1, d2 = spline(c), spline(c, 1), spline(c, 2)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    curvature = -(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3
    heading = np.unwrap(np.arctan2(d1[:, 1], d1[:, 0]))
    _check_winding(heading, where)

    s_points = np.interp(chord[:-1], c_table, s_table)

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


def _turns(heading: np.ndarray) -> int:
    """Number of counter-clockwise turns of an unwrapped closed-loop heading [rad]."""
    closing = (heading[0] - heading[-1] + np.pi) % (2.0 * np.pi) - np.pi
    return round((heading[-1] + closing - heading[0]) / (2.0 * np.pi))


def _check_winding(heading: np.ndarray, where: _Where) -> None:
    turns = _turns(heading)
    if abs(turns) > 1:
        raise TrackFormatError(
            f"{where.source}: the centerline winds {abs(turns)} times around; a lap turns "
            "once (or zero times for a figure-eight)"
        )


def _check_values(
    x: np.ndarray,
    y: np.ndarray,
    w_right: np.ndarray,
    w_left: np.ndarray,
    slope: np.ndarray,
    where: _Where,
) -> None:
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
    keep = np.flatnonzero(step > _DUPLICATE_TOL)
    return keep if keep.size else np.array([0])


def _check_polyline(points: np.ndarray, where: _Where) -> None:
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
    if total < _MIN_LENGTH:
        raise TrackFormatError(
            f"{where.source}: the centerline is only {total:.3g} m long; "
            f"a track needs at least {_MIN_LENGTH:.0f} m"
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


def _check_crossings(points: np.ndarray, where: _Where) -> list[float]:
    """Raise on a self-intersecting centerline; return the chord positions [m] of the
    crossings accepted as bridges (steep crossings of parts of the lap far apart)."""
    i, j = _crossing_segments(points)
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
    positions = np.sort(chord[i])
    positions = positions[np.concatenate([[True], np.diff(positions) > 2.0 * seg_len.max()])]
    if positions.size > _MAX_BRIDGES:
        raise TrackFormatError(
            f"{where.source}: the centerline crosses itself {positions.size} times; at most "
            f"{_MAX_BRIDGES} crossings (bridges) are accepted"
        )
    return positions.tolist()


def _crossing_segments(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i, j), i < j, of non-adjacent segments of the closed polyline that cross or
    touch; segment k joins point k to point k+1 (mod n)."""
    n = len(points)
    ends = np.roll(points, -1, axis=0)
    seg = ends - points
    seg_len = np.linalg.norm(seg, axis=1)
    # Two segments can only meet if their midpoints are within the longest segment.
    tree = cKDTree(0.5 * (points + ends))
    pairs = tree.query_pairs(seg_len.max() * (1.0 + 1e-9), output_type="ndarray")
    if pairs.size == 0:
        return np.empty(0, int), np.empty(0, int)
    i, j = np.sort(pairs, axis=1).T
    far = (j - i > 1) & ~((i == 0) & (j == n - 1))
    i, j = i[far], j[far]
    u, v = seg[i] / seg_len[i, None], seg[j] / seg_len[j, None]
    a, b, c, d = points[i], ends[i], points[j], ends[j]

    def side(direction: np.ndarray, origin: np.ndarray, p: np.ndarray) -> np.ndarray:
        dist = direction[:, 0] * (p[:, 1] - origin[:, 1]) - direction[:, 1] * (
            p[:, 0] - origin[:, 0]
        )
        return np.where(np.abs(dist) <= _DUPLICATE_TOL, 0.0, np.sign(dist))

    def on(direction: np.ndarray, origin: np.ndarray, length: np.ndarray, p: np.ndarray):
        t = np.sum((p - origin) * direction, axis=1)
        return (t >= -_DUPLICATE_TOL) & (t <= length + _DUPLICATE_TOL)

    s1, s2 = side(u, a, c), side(u, a, d)
    s3, s4 = side(v, c, a), side(v, c, b)
    proper = (s1 * s2 < 0) & (s3 * s4 < 0)
    touch = (
        ((s1 == 0) & on(u, a, seg_len[i], c))
        | ((s2 == 0) & on(u, a, seg_len[i], d))
        | ((s3 == 0) & on(v, c, seg_len[j], a))
        | ((s4 == 0) & on(v, c, seg_len[j], b))
    )
    hit = proper | touch
    return i[hit], j[hit]


def _fit_periodic_spline(points: np.ndarray, smoothing: float) -> tuple[BSpline, np.ndarray]:
    """Periodic cubic smoothing spline r(c) of the closed polyline, c the chord length.

    Penalised least squares on uniform knots (a periodic P-spline): minimise
    ``sum_i w_i |r(c_i) - p_i|^2 + smoothing^4 * integral |r''(c)|^2 dc`` with ``w_i`` the
    local point spacing, i.e. a low-pass filter ``1 / (1 + (smoothing * omega)^4)``
    acting on the coordinates. Returns the spline (periodic in c with period C) and the
    chord positions of the points with C appended.
    """
    seg_len = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
    chord = np.concatenate([[0.0], np.cumsum(seg_len)])
    period = chord[-1]
    weights = 0.5 * (seg_len + np.roll(seg_len, 1))
    spacing = min(_KNOT_SPACING, max(float(np.median(seg_len)), smoothing / 4.0))
    n_knots = max(int(np.ceil(period / spacing)), 8)
    h = period / n_knots
    knots = h * np.arange(-3, n_knots + 4)
    # Coefficient j of the extended spline multiplies the same basis as j mod n_knots.
    design = BSpline.design_matrix(chord[:-1], knots, 3).tocoo()
    basis = sparse.csr_matrix(
        (design.data, (design.row, design.col % n_knots)), shape=(len(points), n_knots)
    )
    rows = np.repeat(np.arange(n_knots), 3)
    cols = (rows + np.tile([0, 1, 2], n_knots)) % n_knots
    second_diff = sparse.csr_matrix(
        (np.tile([1.0, -2.0, 1.0], n_knots), (rows, cols)), shape=(n_knots, n_knots)
    )
    lhs = basis.T @ sparse.diags(weights) @ basis + (smoothing**4 / h**3) * (
        second_diff.T @ second_diff
    )
    coef = spsolve(lhs.tocsc(), basis.T @ (weights[:, None] * points))
    spline = BSpline(knots, np.vstack([coef, coef[:3]]), 3, extrapolate="periodic")
    return spline, chord


def _arc_length_table(spline: BSpline, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Chord parameter c and arc length s(c) [m] on a fine grid (about 0.25 m), by
    Simpson's rule on the spline speed |r'(c)|."""
    n = max(int(np.ceil(period / 0.5)), 64)
    c = np.linspace(0.0, period, 2 * n + 1)
    d1 = spline(c, 1)
    speed = np.hypot(d1[:, 0], d1[:, 1])
    h = period / n
    pair = h / 6.0 * (speed[:-2:2] + 4.0 * speed[1:-1:2] + speed[2::2])
    s_even = np.concatenate([[0.0], np.cumsum(pair)])
    s_odd = s_even[:-1] + h / 24.0 * (5 * speed[:-2:2] + 8 * speed[1:-1:2] - speed[2::2])
    s = np.empty_like(c)
    s[::2], s[1::2] = s_even, s_odd
    return c, s


# --- TUMFTM CSV --------------------------------------------------------------------------


def read_tumftm_csv(path: str | os.PathLike) -> Track:
    """Read a TUMFTM racetrack-database CSV file: header ``# x_m,y_m,w_tr_right_m,
    w_tr_left_m``, one centerline point a line in metres, a closed loop in driving order.
    Bad data raises TrackFormatError naming the file and line."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackFormatError(f"{path}: cannot read the file: {exc}") from exc
    values, lines = _parse_tumftm(text, str(path))
    where = _Where(str(path), "line", lines)
    return _build_track(
        values[:, 0],
        values[:, 1],
        values[:, 2],
        values[:, 3],
        np.zeros(len(values)),
        name=path.stem,
        where=where,
        smoothing=CSV_SMOOTHING,
    )


def _parse_tumftm(text: str, source: str) -> tuple[np.ndarray, np.ndarray]:
    rows: list[list[float]] = []
    lines: list[int] = []
    header_seen = False
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if not header_seen:
            names = tuple(part.strip() for part in line.lstrip("#").split(","))
            if names != _TUMFTM_COLUMNS:
                raise TrackFormatError(
                    f"{source}: line {number}: expected the header "
                    f"'# {','.join(_TUMFTM_COLUMNS)}', got {line!r}"
                )
            header_seen = True
            continue
        if line.startswith("#"):
            continue
        fields = line.split(",")
        if len(fields) != len(_TUMFTM_COLUMNS):
            raise TrackFormatError(
                f"{source}: line {number}: expected {len(_TUMFTM_COLUMNS)} comma-separated "
                f"values ({', '.join(_TUMFTM_COLUMNS)}), got {len(fields)}"
            )
        row = []
        for column, (name, value) in enumerate(zip(_TUMFTM_COLUMNS, fields, strict=True), 1):
            try:
                row.append(float(value))
            except ValueError:
                raise TrackFormatError(
                    f"{source}: line {number}: column {column} ({name}): "
                    f"{value.strip()!r} is not a number"
                ) from None
        rows.append(row)
        lines.append(number)
    if not header_seen:
        raise TrackFormatError(f"{source}: empty file, expected '# {','.join(_TUMFTM_COLUMNS)}'")
    if not rows:
        raise TrackFormatError(f"{source}: no data lines after the header")
    return np.array(rows), np.array(lines)


# --- Project TOML format ---------------------------------------------------------------


@dataclass(frozen=True)
class _Piece:
    """A part of the layout with curvature varying linearly from k0 to k1 [1/m]."""

    length: float
    k0: float
    k1: float
    segment: int


@dataclass(frozen=True)
class _Segment:
    number: int
    length: float
    pieces: tuple[_Piece, ...]
    width_right: float
    width_left: float
    grade: float


def read_project_track(path: str | os.PathLike) -> Track:
    """Read a track in the project's TOML layout format (docs/tracks.md): straights and
    arcs with optional clothoid transitions, which must close. Bad data raises
    TrackFormatError naming the file and the segment/field."""
    path = Path(path)
    source = str(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise TrackFormatError(f"{source}: cannot read the file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise TrackFormatError(f"{source}: invalid TOML: {exc}") from exc
    header, segments = _parse_layout(doc, source)
    points, ends = _layout_points(segments)
    _check_layout_closure(segments, ends, source)
    builtin = path.resolve().parent == data_dir("tracks").resolve()
    return _build_track(
        points[:-1, 0],
        points[:-1, 1],
        points[:-1, 2],
        points[:-1, 3],
        points[:-1, 4],
        name=header["name"],
        where=_Where(source, "segment", points[:-1, 5].astype(int)),
        smoothing=LAYOUT_SMOOTHING,
        description=header.get("description", ""),
        source=f"builtin:{path.stem}" if builtin else source,
    )


def _parse_layout(doc: dict, source: str) -> tuple[dict, list[_Segment]]:
    unknown = set(doc) - {"track", "segment"}
    if unknown:
        raise TrackFormatError(f"{source}: unknown table(s) {sorted(unknown)}")
    if not isinstance(doc.get("track"), dict):
        raise TrackFormatError(f"{source}: missing [track] table")
    track = doc["track"]
    _check_keys(track, _TRACK_KEYS, f"{source}: [track]")
    name = _field(track, "name", str, f"{source}: [track]")
    if not name.strip():
        raise TrackFormatError(f"{source}: [track]: name must not be empty")
    if "description" in track:
        _field(track, "description", str, f"{source}: [track]")
    defaults = {
        key: _positive(track, key, f"{source}: [track]") for key in ("width_left", "width_right")
    }
    defaults["transition"] = (
        _non_negative(track, "transition", f"{source}: [track]") if "transition" in track else 0.0
    )
    raw_segments = doc.get("segment")
    if not isinstance(raw_segments, list) or not raw_segments:
        raise TrackFormatError(f"{source}: no [[segment]] entries")
    segments = [
        _parse_segment(raw, number, defaults, f"{source}: segment {number}")
        for number, raw in enumerate(raw_segments, start=1)
    ]
    return track, segments


def _parse_segment(raw: object, number: int, defaults: dict, where: str) -> _Segment:
    if not isinstance(raw, dict):
        raise TrackFormatError(f"{where}: must be a table")
    kind = _field(raw, "kind", str, where)
    if kind not in ("straight", "arc"):
        raise TrackFormatError(f"{where}: kind must be 'straight' or 'arc', got {kind!r}")
    _check_keys(raw, _STRAIGHT_KEYS if kind == "straight" else _ARC_KEYS, f"{where} ({kind})")
    widths = {
        key: _positive(raw, key, where) if key in raw else defaults[key]
        for key in ("width_left", "width_right")
    }
    grade = _field(raw, "grade", float, where) if "grade" in raw else 0.0
    if abs(grade) > _MAX_GRADE:
        raise TrackFormatError(f"{where}: grade must be within +-{_MAX_GRADE}, got {grade}")
    if kind == "straight":
        length = _positive(raw, "length", where)
        pieces: tuple[_Piece, ...] = (_Piece(length, 0.0, 0.0, number),)
    else:
        length, pieces = _arc_pieces(raw, number, defaults["transition"], where)
    return _Segment(number, length, pieces, widths["width_right"], widths["width_left"], grade)


def _arc_pieces(
    raw: dict, number: int, default_transition: float, where: str
) -> tuple[float, tuple[_Piece, ...]]:
    """An arc of radius R and angle theta, with optional clothoid entry and exit of
    length L_t each: curvature 0 -> 1/R over L_t, 1/R over R*theta - L_t, 1/R -> 0 over
    L_t. The heading changes by exactly theta; the segment is R*theta + L_t long."""
    radius = _positive(raw, "radius", where)
    angle = _positive(raw, "angle", where)
    if angle > 360.0:
        raise TrackFormatError(f"{where}: angle must be in (0, 360] deg, got {angle}")
    direction = _field(raw, "direction", str, where)
    if direction not in ("right", "left"):
        raise TrackFormatError(f"{where}: direction must be 'right' or 'left', got {direction!r}")
    transition = _non_negative(raw, "transition", where) if "transition" in raw else None
    transition = default_transition if transition is None else transition
    arc = radius * math.radians(angle)
    if transition > arc:
        raise TrackFormatError(
            f"{where}: transition {transition} m is longer than radius*angle = {arc:.2f} m"
        )
    k = (1.0 if direction == "right" else -1.0) / radius
    pieces = [
        _Piece(transition, 0.0, k, number),
        _Piece(arc - transition, k, k, number),
        _Piece(transition, k, 0.0, number),
    ]
    return arc + transition, tuple(p for p in pieces if p.length > 0)


def _check_keys(table: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise TrackFormatError(
            f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})"
        )


def _field(table: dict, key: str, kind: type, where: str) -> Any:
    if key not in table:
        raise TrackFormatError(f"{where}: missing field {key!r}")
    value = table[key]
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TrackFormatError(f"{where}: {key} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise TrackFormatError(f"{where}: {key} must be finite, got {value}")
        return float(value)
    if not isinstance(value, kind):
        raise TrackFormatError(f"{where}: {key} must be a {kind.__name__}, got {value!r}")
    return value


def _positive(table: dict, key: str, where: str) -> float:
    value = _field(table, key, float, where)
    if value <= 0:
        raise TrackFormatError(f"{where}: {key} must be > 0, got {value:g}")
    return value


def _non_negative(table: dict, key: str, where: str) -> float:
    value = _field(table, key, float, where)
    if value < 0:
        raise TrackFormatError(f"{where}: {key} must be >= 0, got {value:g}")
    return value


def _layout_points(segments: list[_Segment]) -> tuple[np.ndarray, tuple[float, float, float]]:
    """Centerline points about 1 m apart from the start (0, 0) heading +x, as rows
    ``(x, y, w_right, w_left, slope, segment)``, the end point (which should return to
    the start) included, and the end state ``(x, y, psi)``. Heading is integrated
    exactly; each step's chord is exact for constant curvature."""
    rows = []
    x = y = psi = 0.0
    for segment in segments:
        for piece in segment.pieces:
            n = max(int(np.ceil(piece.length / _LAYOUT_SPACING)), 1)
            h = piece.length / n
            kappa = np.linspace(piece.k0, piece.k1, n + 1)
            dpsi = -0.5 * h * (kappa[1:] + kappa[:-1])
            psi_nodes = psi + np.concatenate([[0.0], np.cumsum(dpsi)])
            chord = h * np.sinc(dpsi / (2.0 * np.pi))
            mid = psi_nodes[:-1] + 0.5 * dpsi
            xs = x + np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
            ys = y + np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
            rows.append(
                np.column_stack(
                    [
                        xs[:-1],
                        ys[:-1],
                        np.full(n, segment.width_right),
                        np.full(n, segment.width_left),
                        np.full(n, math.atan(segment.grade)),
                        np.full(n, segment.number),
                    ]
                )
            )
            x, y, psi = float(xs[-1]), float(ys[-1]), float(psi_nodes[-1])
    first = rows[0][0]
    rows.append(np.array([[x, y, *first[2:]]]))
    return np.vstack(rows), (x, y, psi)


def _check_layout_closure(
    segments: list[_Segment], ends: tuple[float, float, float], source: str
) -> None:
    x, y, psi = ends
    gap = math.hypot(x, y)
    heading_error = math.degrees((psi + math.pi) % (2.0 * math.pi) - math.pi)
    if gap > _LAYOUT_CLOSURE_DISTANCE or abs(heading_error) > _LAYOUT_CLOSURE_HEADING:
        raise TrackFormatError(
            f"{source}: the layout does not close: it ends {gap:.2f} m from the start "
            f"(dx = {x:+.2f} m, dy = {y:+.2f} m) with the heading off by "
            f"{heading_error:+.2f} deg (tolerance {_LAYOUT_CLOSURE_DISTANCE} m and "
            f"{_LAYOUT_CLOSURE_HEADING} deg)"
        )
    rise = sum(seg.grade * seg.length for seg in segments)
    if abs(rise) > _LAYOUT_CLOSURE_ELEVATION:
        raise TrackFormatError(
            f"{source}: the grades do not close: the lap climbs {rise:+.2f} m in total "
            "(sum of grade * length must be 0 within "
            f"{_LAYOUT_CLOSURE_ELEVATION} m)"
        )


# --- Looking tracks up --------------------------------------------------------------------


def builtin_track_names() -> list[str]:
    """Names of the project's own tracks (``tracks/*.toml``), sorted."""
    return sorted(p.stem for p in data_dir("tracks").glob("*.toml"))


def user_cache_dir() -> Path:
    """Folder for downloaded tracks: ``$F1_MARL_CACHE`` if set, else
    ``$XDG_CACHE_HOME/f1_marl/tracks``, else ``~/.cache/f1_marl/tracks``."""
    explicit = os.environ.get("F1_MARL_CACHE")
    if explicit:
        return Path(explicit).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "f1_marl" / "tracks"


def _find_in(folder: Path, name: str, suffixes: tuple[str, ...]) -> Path | None:
    if not folder.is_dir():
        return None
    for candidate in sorted(folder.iterdir()):
        if candidate.suffix.lower() in suffixes and candidate.stem.lower() == name.lower():
            if candidate.is_file():
                return candidate
    return None


def _read_any(path: Path) -> Track:
    return read_project_track(path) if path.suffix.lower() == ".toml" else read_tumftm_csv(path)


def load_track(name_or_path: str | os.PathLike) -> Track:
    """Load a track by name or path.

    A path (a PathLike, a string ending in .csv/.toml, containing a path separator, or
    naming an existing file) is read directly: ``.toml`` as the project format, anything
    else as TUMFTM CSV. A bare name is looked up, case-insensitively, in: the built-in
    tracks (``tracks/<name>.toml``), the folders of ``$F1_MARL_TRACKS`` (``<Name>.csv``
    or ``.toml``; several folders separated by os.pathsep), then the user cache
    (``user_cache_dir()/<Name>.csv``, filled by ``download_track``). Raises
    TrackNotFoundError listing every place looked in.
    """
    text = os.fspath(name_or_path)
    candidate = Path(text).expanduser()
    seps = {os.sep} | ({os.altsep} if os.altsep else set())
    if (
        isinstance(name_or_path, os.PathLike)
        or candidate.suffix.lower() in (".csv", ".toml")
        or any(sep in text for sep in seps)
        or candidate.is_file()
    ):
        if not candidate.is_file():
            raise TrackNotFoundError(f"track file {text!r} does not exist")
        return _read_any(candidate)

    looked: list[str] = []
    builtin = data_dir("tracks")
    found = _find_in(builtin, text, (".toml",))
    looked.append(f"built-in tracks: {builtin} (available: {', '.join(builtin_track_names())})")
    env = os.environ.get("F1_MARL_TRACKS", "")
    folders = [Path(p).expanduser() for p in env.split(os.pathsep) if p]
    for folder in folders:
        found = found or _find_in(folder, text, (".csv", ".toml"))
    looked.append(
        f"F1_MARL_TRACKS: {', '.join(map(str, folders))}" if folders else "F1_MARL_TRACKS: not set"
    )
    cache = user_cache_dir()
    found = found or _find_in(cache, text, (".csv",))
    looked.append(f"user cache: {cache}")
    if found is not None:
        return _read_any(found)
    known = ", ".join(_TUMFTM_SHA256)
    raise TrackNotFoundError(
        f"track {text!r} not found. Looked in:\n  - "
        + "\n  - ".join(looked)
        + "\nFor a circuit of the TUMFTM racetrack database, set F1_MARL_TRACKS to a folder "
        "of <Name>.csv files, or download it once with "
        f"f1_marl.track.download_track({text!r}) (known: {known})."
    )


def download_track(name: str, *, cache_dir: Path | None = None) -> Path:
    """Download the TUMFTM racetrack-database centerline ``name`` (pinned commit
    TUMFTM_COMMIT, SHA-256 checked) into ``cache_dir`` (default ``user_cache_dir()``) and
    return the file's path. A file already there with the right checksum is kept."""
    canonical = {key.lower(): key for key in _TUMFTM_SHA256}.get(name.lower())
    if canonical is None:
        raise TrackNotFoundError(
            f"{name!r} is not a circuit of the TUMFTM racetrack database "
            f"(known: {', '.join(_TUMFTM_SHA256)})"
        )
    expected = _TUMFTM_SHA256[canonical]
    folder = Path(cache_dir) if cache_dir is not None else user_cache_dir()
    target = folder / f"{canonical}.csv"
    if target.is_file() and hashlib.sha256(target.read_bytes()).hexdigest() == expected:
        return target
    url = TUMFTM_URL.format(commit=TUMFTM_COMMIT, name=canonical)
    try:
        with urlopen(url, timeout=30) as response:
            payload = response.read()
    except (URLError, OSError) as exc:
        raise TrackNotFoundError(
            f"could not download {url}: {exc}; set F1_MARL_TRACKS to a folder holding "
            f"{canonical}.csv instead"
        ) from exc
    digest = hashlib.sha256(payload).hexdigest()
    if digest != expected:
        raise TrackFormatError(
            f"{url}: SHA-256 mismatch (got {digest}, expected {expected}); nothing written"
        )
    folder.mkdir(parents=True, exist_ok=True)
    partial = folder / f".{canonical}.csv.part"
    partial.write_bytes(payload)
    os.replace(partial, target)
    return target
