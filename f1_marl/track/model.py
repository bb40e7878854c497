"""The track model: :class:`Track` (a closed centerline resampled about every metre,
with widths and slope) and :class:`Mesh` (the nodes every car is stepped on).

Conventions (docs/spec.md, "Conventions and units"): ``s`` is the arc length in ``[0, S)``;
``y`` is the lateral offset, positive to the RIGHT of the driving direction; the
curvature ``gamma`` is positive when the track turns RIGHT (towards +y), so that
``1 - y * gamma > 0`` holds on the inside of a corner. In world x-y coordinates
(counter-clockwise positive) a right turn is clockwise: ``gamma = -dpsi/ds`` with the
heading ``psi = atan2(dy, dx)``, and "right" of heading ``psi`` is ``(sin psi, -cos psi)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.interpolate import CubicHermiteSpline
from scipy.ndimage import gaussian_filter1d

from f1_marl._arrays import readonly
from f1_marl.errors import InvalidParameterError
from f1_marl.track.corners import Corner, Straight, find_corners, find_straights
from f1_marl.track.geometry import winding_turns
from f1_marl.track.limits import MAX_MESH_NODES, NLP_BYTES_PER_NODE

__all__ = ["Mesh", "Track", "default_mesh_size"]

_MESH_SMOOTHING = 30.0  # [m] Gaussian sigma applied to |gamma| for the mesh density
_MIN_MESH_NODES = 10


def _as_float_array(s: object) -> np.ndarray:
    return np.asarray(s, dtype=float)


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
    straight_zones: tuple[tuple[float, float], ...] | None = None
    """Explicit straight-mode (active aero) zones [s_start, s_end] [m] from the track
    file's ``[aero]`` table; None: derived by the rule (physics/aero_modes.py)."""
    _psi: CubicHermiteSpline = field(init=False, repr=False)
    _px: CubicHermiteSpline = field(init=False, repr=False)
    _py: CubicHermiteSpline = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("s", "x", "y", "heading", "curvature", "w_right", "w_left", "slope"):
            object.__setattr__(self, name, readonly(getattr(self, name), float))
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
        return -2.0 * np.pi * winding_turns(self.heading)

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
            raise InvalidParameterError(
                f"mesh size n must be an integer >= {_MIN_MESH_NODES}, got {n!r}"
            )
        if n > MAX_MESH_NODES:
            raise InvalidParameterError(
                f"mesh size n = {n} is above MAX_MESH_NODES = {MAX_MESH_NODES} "
                "(f1_marl.track.limits: building a two-car game NLP takes about "
                f"{NLP_BYTES_PER_NODE / 1e6:.1f} MB per node, "
                f"{n * NLP_BYTES_PER_NODE / 1e9:.3g} GB for this mesh)"
            )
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
            straight_zones=self.straight_zones,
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

    def corners(self, **thresholds: float) -> list[Corner]:
        """The corners of the lap on the ~1 m samples (:func:`find_corners`; keyword
        ``min_curvature`` [1/m] and ``min_turn_deg`` [deg] override the defaults)."""
        return find_corners(
            np.full(self.s.size, self.length / self.s.size), self.curvature, **thresholds
        )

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
            f"  length {self.length:.1f} m, {direction}, {len(self.corners())} corners"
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
    straight_zones: tuple[tuple[float, float], ...] | None = None
    """Explicit straight-mode zones [s_start, s_end] [m] (the track's or the scenario's);
    None: derived by the rule (physics/aero_modes.py, :func:`aero_mask`)."""

    def __post_init__(self) -> None:
        for name in ("s", "ds", "curvature", "slope", "w_right", "w_left"):
            object.__setattr__(self, name, readonly(getattr(self, name), float))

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

    def corners(self, **thresholds: float) -> list[Corner]:
        """The corners of the lap on the mesh's N-1 steps (:func:`find_corners`; keyword
        ``min_curvature`` [1/m] and ``min_turn_deg`` [deg] override the defaults);
        ``corner.nodes()`` are mesh node indices."""
        return find_corners(self.ds, self.curvature, **thresholds)

    def straights(self, **thresholds: float) -> list[Straight]:
        """The straights of the lap on the mesh's steps (:func:`find_straights`;
        keyword ``max_curvature`` [1/m] and ``min_length`` [m] override the defaults)."""
        return find_straights(self.ds, self.curvature, **thresholds)


def default_mesh_size(length_m: float) -> int:
    """Default number of mesh nodes for a lap of ``length_m`` [m]: one per 10 m,
    clipped to the paper's range 430-600 (Catalunya 4.65 km -> 465, Monza 5.79 km ->
    579; tracks under 4.3 km get 430, over 6 km get 600)."""
    return int(np.clip(round(length_m / 10.0), 430, 600))
