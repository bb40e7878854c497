"""The project's TOML track format: layouts of straights and arcs (with optional
clothoid transitions and grades) that must close; integrated into points 1 m apart and
built by the same pipeline as a CSV file (docs/tracks.md, "Project TOML format").
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from f1_marl._paths import data_dir
from f1_marl.errors import TrackFormatError
from f1_marl.track.files import read_track_text
from f1_marl.track.limits import MAX_CURVATURE, MAX_LAP_LENGTH
from f1_marl.track.model import Track
from f1_marl.track.pipeline import LAYOUT_SMOOTHING, Where, build_track
from f1_marl.track.zones import check_straight_zones

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

__all__ = ["read_project_track"]

_LAYOUT_CLOSURE_DISTANCE = 0.5  # [m]
_LAYOUT_CLOSURE_HEADING = 0.5  # [deg]
_LAYOUT_CLOSURE_ELEVATION = 0.5  # [m]
_LAYOUT_SPACING = 1.0  # [m] between the generated centerline points
_MAX_GRADE = 0.5  # rise/run
_TRACK_KEYS = {"name", "description", "width_left", "width_right", "transition"}
_STRAIGHT_KEYS = {"kind", "length", "width_left", "width_right", "grade"}
_ARC_KEYS = _STRAIGHT_KEYS - {"length"} | {"radius", "angle", "direction", "transition"}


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
    text = read_track_text(path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TrackFormatError(f"{source}: invalid TOML: {exc}") from exc
    header, segments = parse_layout(doc, source)
    points, ends = layout_points(segments)
    _check_layout_closure(segments, ends, source)
    builtin = path.resolve().parent == data_dir("tracks").resolve()
    track = build_track(
        points[:-1, 0],
        points[:-1, 1],
        points[:-1, 2],
        points[:-1, 3],
        points[:-1, 4],
        name=header["name"],
        where=Where(source, "segment", points[:-1, 5].astype(int)),
        smoothing=LAYOUT_SMOOTHING,
        description=header.get("description", ""),
        source=f"builtin:{path.stem}" if builtin else source,
    )
    if "straight_zones" not in doc.get("aero", {}):
        return track
    try:
        zones = check_straight_zones(doc["aero"]["straight_zones"], track.length)
    except ValueError as exc:
        raise TrackFormatError(f"{source}: [aero]: field 'straight_zones' {exc}") from None
    return dataclasses.replace(track, straight_zones=zones)


def parse_layout(doc: dict, source: str) -> tuple[dict, list[_Segment]]:
    unknown = set(doc) - {"track", "segment", "aero"}
    if unknown:
        raise TrackFormatError(f"{source}: unknown table(s) {sorted(unknown)}")
    if "aero" in doc and (
        not isinstance(doc["aero"], dict) or set(doc["aero"]) - {"straight_zones"}
    ):
        raise TrackFormatError(
            f"{source}: [aero] must be a table with the one field 'straight_zones'"
        )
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
    total = sum(segment.length for segment in segments)
    if total > MAX_LAP_LENGTH:  # checked before the points 1 m apart are generated
        raise TrackFormatError(
            f"{source}: the segments add up to {total:.4g} m; at most MAX_LAP_LENGTH = "
            f"{MAX_LAP_LENGTH:.0f} m is accepted"
        )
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
    if radius < 1.0 / MAX_CURVATURE:
        raise TrackFormatError(
            f"{where}: radius must be >= 1 / MAX_CURVATURE = {1.0 / MAX_CURVATURE:g} m, "
            f"got {radius:g}"
        )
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


def layout_points(segments: list[_Segment]) -> tuple[np.ndarray, tuple[float, float, float]]:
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
