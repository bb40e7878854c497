"""Tests of f1_marl.track: loaders, geometry, sign conventions, mesh, errors, look-up."""

from __future__ import annotations

import hashlib
import io
import math
import os
import pickle
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl import track as trk
from f1_marl._paths import data_dir
from f1_marl.errors import InvalidParameterError, TrackFormatError, TrackNotFoundError
from f1_marl.track import (
    Mesh,
    Track,
    builtin_track_names,
    default_mesh_size,
    download_track,
    find_corners,
    layout,
    limits,
    load_track,
    read_project_track,
    read_tumftm_csv,
    registry,
    track_from_points,
    tumftm,
    user_cache_dir,
)

CIRCUITS = sorted(tumftm.TUMFTM_SHA256)
HEADER = "# x_m,y_m,w_tr_right_m,w_tr_left_m"


# --- helpers -------------------------------------------------------------------------


def circle_points(radius=100.0, spacing=5.0, clockwise=False, centre=(0.0, 0.0)):
    """Points of a circle [m] in driving order, the first point not repeated."""
    n = int(round(2 * math.pi * radius / spacing))
    t = 2 * math.pi * np.arange(n) / n
    t = -t if clockwise else t
    return centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t)


def integrate(pieces, spacing=1.0):
    """Points of a path from (0, 0) heading +x made of (length [m], curvature [1/m],
    right-positive) pieces; the end point is included."""
    x, y, psi = [0.0], [0.0], 0.0
    for length, kappa in pieces:
        n = max(int(math.ceil(length / spacing)), 1)
        h = length / n
        for _ in range(n):
            dpsi = -kappa * h
            chord = h * np.sinc(dpsi / (2 * math.pi))
            x.append(x[-1] + chord * math.cos(psi + dpsi / 2))
            y.append(y[-1] + chord * math.sin(psi + dpsi / 2))
            psi += dpsi
    return np.array(x), np.array(y)


def figure_eight(alpha_deg, radius=100.0):
    """A figure-eight: two loops of ``radius`` joined by straights crossing at
    2*alpha_deg, as (length, curvature) pieces; it closes exactly."""
    alpha = math.radians(alpha_deg)
    straight = 2 * radius / math.tan(alpha)
    arc = radius * (math.pi + 2 * alpha)
    return [(straight, 0.0), (arc, 1 / radius), (straight, 0.0), (arc, -1 / radius)]


def write_csv(path: Path, x, y, w_right=5.0, w_left=5.0) -> Path:
    w_right = np.broadcast_to(w_right, np.shape(x))
    w_left = np.broadcast_to(w_left, np.shape(x))
    rows = [
        f"{a:.6f},{b:.6f},{c:.3f},{d:.3f}" for a, b, c, d in zip(x, y, w_right, w_left, strict=True)
    ]
    path.write_text("\n".join([HEADER, *rows]) + "\n")
    return path


def polyline_length(x, y) -> float:
    return float(np.sum(np.hypot(np.diff(x, append=x[0]), np.diff(y, append=y[0]))))


def raw_turns(x, y) -> int:
    """Turning number of the closed polygon (counter-clockwise positive)."""
    dx, dy = np.diff(x, append=x[0]), np.diff(y, append=y[0])
    psi = np.arctan2(dy, dx)
    turn = (np.diff(psi, append=psi[0]) + np.pi) % (2 * np.pi) - np.pi
    return round(turn.sum() / (2 * np.pi))


def window_curvature(x, y, window=15.0):
    """Arc length [m] of the polygon's points and the curvature [1/m] the raw geometry
    explains there: heading change across a ``window`` [m] centred on the point, divided
    by the window (right turns positive)."""
    seg = np.hypot(np.diff(x, append=x[0]), np.diff(y, append=y[0]))
    c = np.concatenate([[0.0], np.cumsum(seg)])
    period = c[-1]
    psi = np.unwrap(np.arctan2(np.diff(y, append=y[0]), np.diff(x, append=x[0])))
    total = 2 * np.pi * raw_turns(x, y)

    def heading(s):
        laps = np.floor(s / period)
        k = np.searchsorted(c, s - laps * period, side="right") - 1
        return psi[np.minimum(k, len(psi) - 1)] + laps * total

    s = c[:-1]
    return s, -(heading(s + window / 2) - heading(s - window / 2)) / window


def nearby_max(s_data, values, s, period, half_width):
    """Max of ``values`` (at ``s_data``) within +-half_width [m] of each ``s`` (periodic)."""
    offset = (s_data[None, :] - s[:, None] + period / 2) % period - period / 2
    return np.where(np.abs(offset) <= half_width, values[None, :], 0.0).max(axis=1)


def segment_edges(path: Path) -> tuple[np.ndarray, list[dict]]:
    """Arc lengths [m] of the segment boundaries of a project TOML file, from the file's
    numbers alone (straight: length; arc: R * angle + transition)."""
    doc = layout.tomllib.loads(path.read_text())
    default_transition = doc["track"].get("transition", 0.0)
    lengths = []
    for seg in doc["segment"]:
        if seg["kind"] == "straight":
            lengths.append(seg["length"])
        else:
            transition = seg.get("transition", default_transition)
            lengths.append(seg["radius"] * math.radians(seg["angle"]) + transition)
    return np.cumsum([0.0, *lengths]), doc["segment"]


TOML_OK = """
[track]
name = "square"
width_left = 5.0
width_right = 5.0
"""


def square_layout(overrides: dict[int, dict] | None = None, **override) -> str:
    """A closing TOML layout: four 200 m straights (segments 1, 3, 5, 7) and four 90 deg
    right arcs of R = 30 m (2, 4, 6, 8); ``override`` replaces fields of segment 4,
    ``overrides`` those of any segment (1-based; a value None removes the field)."""
    segments = []
    for _ in range(4):
        segments.append({"kind": '"straight"', "length": "200.0"})
        segments.append(
            {"kind": '"arc"', "radius": "30.0", "angle": "90.0", "direction": '"right"'}
        )
    for number, fields in {4: override, **(overrides or {})}.items():
        segments[number - 1].update(fields)
    body = [TOML_OK]
    for seg in segments:
        body.append("[[segment]]")
        body += [f"{k} = {v}" for k, v in seg.items() if v is not None]
    return "\n".join(body) + "\n"


# --- built-in tracks -------------------------------------------------------------------


def test_builtin_names_and_case_insensitive_lookup():
    assert {"compact", "oval"} <= set(builtin_track_names())
    track = load_track("COMPACT")
    assert track.name == "compact"
    assert track.source == "builtin:compact"


@pytest.mark.parametrize("name", ["compact", "oval"])
def test_builtin_length_matches_segment_sum(name):
    track = load_track(name)
    edges, _ = segment_edges(data_dir("tracks") / f"{name}.toml")
    assert track.length == pytest.approx(edges[-1], rel=5e-3)
    assert track.length == pytest.approx(polyline_length(track.x, track.y), rel=5e-3)


@pytest.mark.parametrize("name", ["compact", "oval"])
def test_builtin_arc_curvature_is_one_over_radius_mid_arc(name):
    track = load_track(name)
    edges, segments = segment_edges(data_dir("tracks") / f"{name}.toml")
    arcs = [(k, seg) for k, seg in enumerate(segments) if seg["kind"] == "arc"]
    assert arcs
    for k, seg in arcs:
        sign = 1.0 if seg["direction"] == "right" else -1.0
        mid = 0.5 * (edges[k] + edges[k + 1])
        assert track.curvature_at(mid) == pytest.approx(sign / seg["radius"], rel=0.02)


def test_compact_contains_the_three_situations():
    track = load_track("compact")
    edges, segments = segment_edges(data_dir("tracks") / "compact.toml")
    assert 2500 <= track.length <= 3500
    width = track.w_left + track.w_right
    assert 10 <= width.min() and width.max() <= 14
    straights = [edges[k + 1] - edges[k] for k, s in enumerate(segments) if s["kind"] == "straight"]
    assert 800 <= max(straights) <= 1100
    radii = [s["radius"] for s in segments if s["kind"] == "arc"]
    assert any(15 <= r <= 25 for r in radii)  # hairpin
    assert any(150 <= r <= 300 for r in radii)  # high-speed corner
    assert track.crossings == ()
    assert track.total_turning == pytest.approx(2 * np.pi)  # clockwise


def test_oval_turns_left():
    track = load_track("oval")
    assert track.total_turning == pytest.approx(-2 * np.pi)
    assert track.curvature.max() < 1e-3


# --- sign conventions and consistency ---------------------------------------------------


@pytest.mark.parametrize("clockwise", [True, False])
def test_circle_signs(clockwise):
    radius = 150.0
    x, y = circle_points(radius, clockwise=clockwise, centre=(300.0, -200.0))
    track = track_from_points(x, y, 5.0 * np.ones_like(x), 4.0 * np.ones_like(x))
    sign = 1.0 if clockwise else -1.0
    np.testing.assert_allclose(track.curvature, sign / radius, rtol=0.01)
    assert track.total_turning == pytest.approx(sign * 2 * np.pi)
    # Right of the driving direction is the inside of a clockwise circle.
    s = np.linspace(0, track.length, 50, endpoint=False)
    px, py = track.position(s, 3.0)
    r_right = np.hypot(px - 300.0, py + 200.0)
    np.testing.assert_allclose(r_right, radius - sign * 3.0, atol=0.05)
    # 1 - y*gamma is the ratio of the lateral line's length to the centerline's.
    assert 1 - 3.0 * track.curvature_at(0.0) == pytest.approx((radius - sign * 3.0) / radius, 1e-3)


def test_right_is_sin_minus_cos_of_heading():
    track = load_track("compact")  # starts at (0, 0) heading +x on the main straight
    assert track.heading_at(100.0) == pytest.approx(0.0, abs=1e-6)
    x, y = track.position(100.0, 2.5)
    assert (float(x), float(y)) == pytest.approx((100.0, -2.5), abs=1e-3)
    s = np.linspace(0, track.length, 400)
    psi = track.heading_at(s)
    px, py = track.position(s, 1.0)
    cx, cy = track.position(s)
    np.testing.assert_allclose(px - cx, np.sin(psi), atol=1e-9)
    np.testing.assert_allclose(py - cy, -np.cos(psi), atol=1e-9)


def test_hairpin_turns_right_around_a_fixed_centre():
    track = load_track("compact")
    edges, segments = segment_edges(data_dir("tracks") / "compact.toml")
    hairpin = segments[1]
    assert hairpin["direction"] == "right" and hairpin["radius"] == 20.0
    # Over the constant-radius part, the point at y = +R (to the right) is the centre.
    s = np.linspace(edges[1] + 25, edges[2] - 25, 20)
    cx, cy = track.position(s, track.curvature_at(s) ** -1)
    assert np.ptp(cx) < 0.5 and np.ptp(cy) < 0.5
    assert np.all(track.curvature_at(s) > 0)


def test_heading_curvature_position_consistency():
    track = load_track("compact")
    s = np.linspace(0, track.length, 3001)
    h = 1e-3
    dpsi = (track.heading_at(s + h) - track.heading_at(s - h)) / (2 * h)
    np.testing.assert_allclose(-dpsi, track.curvature_at(s), atol=1e-5)
    dx = (track.position(s + h)[0] - track.position(s - h)[0]) / (2 * h)
    dy = (track.position(s + h)[1] - track.position(s - h)[1]) / (2 * h)
    np.testing.assert_allclose(np.hypot(dx, dy), 1.0, atol=2e-3)  # s is arc length
    mismatch = np.angle(np.exp(1j * (np.arctan2(dy, dx) - track.heading_at(s))))
    np.testing.assert_allclose(mismatch, 0.0, atol=3e-3)
    # Periodic, with the heading continuous across the finish line.
    assert track.curvature_at(s[5] + track.length) == pytest.approx(track.curvature_at(s[5]))
    shift = track.heading_at(s[5] + track.length) - track.heading_at(s[5])
    assert shift == pytest.approx(-track.total_turning)
    np.testing.assert_allclose(track.position(s[:5] - track.length), track.position(s[:5]))


def test_mean_curvature_is_exact_interval_mean():
    track = load_track("compact")
    a = np.array([0.0, 990.0, 2800.0, 2860.0])
    b = np.array([10.0, 1080.0, 2866.0, 2900.0])  # the last interval crosses the finish
    fine = [np.linspace(lo, hi, 20001) for lo, hi in zip(a, b, strict=True)]
    expected = [np.trapezoid(track.curvature_at(f), f) / (f[-1] - f[0]) for f in fine]
    np.testing.assert_allclose(track.mean_curvature(a, b), expected, rtol=1e-6, atol=1e-9)
    with pytest.raises(ValueError, match="s1 > s0"):
        track.mean_curvature(5.0, 5.0)


def test_track_is_immutable_and_picklable():
    track = load_track("oval")
    with pytest.raises(ValueError):
        track.curvature[0] = 1.0
    clone = pickle.loads(pickle.dumps(track))
    assert clone.curvature_at(123.0) == pytest.approx(track.curvature_at(123.0))
    assert "oval" in track.summary() and "1794.0 m" in track.summary()


def test_widths_and_slope_queries():
    track = load_track("oval")
    w_right, w_left = track.widths_at([0.0, 900.0])
    np.testing.assert_allclose(w_right, 6.0)
    np.testing.assert_allclose(w_left, 6.0)
    np.testing.assert_allclose(track.slope_at([0.0, 1500.0]), 0.0)
    xr, yr, xl, yl = track.boundaries()
    assert xr.size == track.s.size + 1 and xr[0] == pytest.approx(xr[-1])
    # The oval turns left: its left edge is the inner one, so shorter.
    assert polyline_length(xl, yl) < polyline_length(xr, yr)


def test_grade_gives_slope_and_mesh_mean_slope(tmp_path):
    path = tmp_path / "hill.toml"
    path.write_text(square_layout({1: {"grade": "0.05"}, 5: {"grade": "-0.05"}}))
    track = read_project_track(path)
    assert track.slope_at(100.0) == pytest.approx(math.atan(0.05))
    assert track.slope.min() == pytest.approx(-math.atan(0.05))
    mesh = track.mesh(100)
    inside = (mesh.s[1:] > 20) & (mesh.s[:-1] < 180)
    assert inside.sum() > 5
    np.testing.assert_allclose(mesh.slope[inside], math.atan(0.05), rtol=1e-9)
    hill = 200 * math.atan(0.05)
    assert abs(np.sum(mesh.slope * mesh.ds)) < 0.01 * hill


# --- mesh ----------------------------------------------------------------------------


def test_mesh_nodes_steps_and_exact_turning():
    track = load_track("compact")
    mesh = track.mesh(450)
    assert isinstance(mesh, Mesh) and mesh.n == 450
    assert mesh.s[0] == 0.0 and mesh.s[-1] == track.length
    assert np.all(mesh.ds > 0) and mesh.ds.sum() == pytest.approx(track.length, rel=1e-12)
    assert mesh.curvature.shape == mesh.slope.shape == (449,)
    assert mesh.w_right.shape == mesh.w_left.shape == (450,)
    assert np.sum(mesh.curvature * mesh.ds) == pytest.approx(track.total_turning, abs=1e-9)
    np.testing.assert_allclose(mesh.curvature, track.mean_curvature(mesh.s[:-1], mesh.s[1:]))
    np.testing.assert_allclose(mesh.node_curvature(), track.curvature_at(mesh.s))
    # Euler steps of the heading with the mesh curvature land on the centerline heading.
    psi = track.heading_at(0.0) - np.concatenate([[0.0], np.cumsum(mesh.curvature * mesh.ds)])
    np.testing.assert_allclose(psi, track.heading_at(mesh.s), atol=1e-9)


def test_mesh_is_finer_in_the_hairpin_than_on_the_straight():
    track = load_track("compact")
    edges, _ = segment_edges(data_dir("tracks") / "compact.toml")
    mesh = track.mesh()
    mid = 0.5 * (mesh.s[1:] + mesh.s[:-1])
    hairpin = (mid > edges[1]) & (mid < edges[2])
    straight = (mid > 100) & (mid < 800)
    assert np.median(mesh.ds[hairpin]) < np.median(mesh.ds[straight]) / 2
    assert 3 <= mesh.ds.max() / mesh.ds.min() <= 8
    uniform = track.mesh(200, refinement=0.0)
    np.testing.assert_allclose(uniform.ds, track.length / 199, rtol=1e-9)


def test_mesh_y_bounds():
    mesh = load_track("oval").mesh(50)
    y_min, y_max = mesh.y_bounds(2.0)
    np.testing.assert_allclose(y_min, -5.0)
    np.testing.assert_allclose(y_max, 5.0)
    with pytest.raises(ValueError, match="narrower than the car"):
        mesh.y_bounds(12.5)


@pytest.mark.parametrize("n", [5, 9, 10.5, True, "20"])
def test_mesh_size_validation(n):
    with pytest.raises(ValueError, match="integer >= 10"):
        load_track("oval").mesh(n)


def test_default_mesh_size():
    assert default_mesh_size(4650.0) == 465
    assert default_mesh_size(5790.0) == 579
    assert default_mesh_size(2000.0) == 430
    assert default_mesh_size(7004.0) == 600
    assert load_track("compact").mesh().n == 430


# --- the real circuits (TUMFTM, read in place) -----------------------------------------


@pytest.mark.needs_shared_tracks
@pytest.mark.parametrize("name", CIRCUITS)
def test_real_circuit(name, shared_tracks):
    raw = np.loadtxt(shared_tracks / f"{name}.csv", delimiter=",", comments="#")
    x, y = raw[:, 0], raw[:, 1]
    start = time.perf_counter()
    track = load_track(name.lower())
    assert time.perf_counter() - start < 1.0
    assert track.name == name
    # Length within 0.5 % of the closed polygon's.
    assert track.length == pytest.approx(polyline_length(x, y), rel=5e-3)
    # Total turning = 2 pi times the polygon's turning number (right-positive), which
    # is +-1, or 0 for the figure-eight of Suzuka with its one bridge.
    turns = raw_turns(x, y)
    assert track.total_turning == pytest.approx(-2 * np.pi * turns, abs=1e-9)
    assert np.trapezoid(np.append(track.curvature, track.curvature[0]), dx=track.s[1]) == (
        pytest.approx(track.total_turning, abs=0.01)
    )
    if name == "Suzuka":
        assert turns == 0 and len(track.crossings) == 1
    else:
        assert abs(turns) == 1 and track.crossings == ()
    # No curvature spikes: nowhere more than the raw geometry explains nearby (heading
    # change over 15 m windows, max over +-15 m), and no radius under 5 m.
    s_raw, explained = window_curvature(x, y)
    s_raw = s_raw * track.length / polyline_length(x, y)
    near = nearby_max(s_raw, np.abs(explained), track.s[::5], track.length, 15.0)
    assert np.all(np.abs(track.curvature[::5]) <= 1.3 * near + 0.003)
    assert np.abs(track.curvature).max() < 1 / 5
    # Mesh: default size, graded steps.
    mesh = track.mesh()
    assert 430 <= mesh.n <= 600 and mesh.n == default_mesh_size(track.length)
    assert 3 <= mesh.ds.max() / mesh.ds.min() <= 8
    assert np.sum(mesh.curvature * mesh.ds) == pytest.approx(track.total_turning, abs=1e-9)


@pytest.mark.needs_shared_tracks
def test_default_mesh_sizes_of_the_paper(shared_tracks):
    assert load_track("Catalunya").mesh().n == 465
    assert load_track("Monza").mesh().n == 579


@pytest.mark.needs_shared_tracks
def test_pinned_checksums_match_the_shared_copies(shared_tracks):
    for name in CIRCUITS:
        digest = hashlib.sha256((shared_tracks / f"{name}.csv").read_bytes()).hexdigest()
        assert digest == tumftm.TUMFTM_SHA256[name], name


# --- property tests -----------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(
    a=st.floats(60.0, 600.0),
    aspect=st.floats(0.25, 1.0),
    exponent=st.floats(2.0, 4.0),
    spacing=st.floats(0.5, 8.0),
    rotation=st.floats(0.0, 2 * np.pi),
    offset=st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)),
    clockwise=st.booleans(),
    width=st.floats(2.0, 10.0),
)
def test_superellipse_property(a, aspect, exponent, spacing, rotation, offset, clockwise, width):
    dense = np.linspace(0, 2 * np.pi, 20001)[:-1]

    def shape(t):
        c, s = np.cos(t), np.sin(t)
        return a * np.sign(c) * np.abs(c) ** (2 / exponent), aspect * a * np.sign(s) * np.abs(
            s
        ) ** (2 / exponent)

    # Scale so that the tightest radius is at least 15 m, and space points <= R/4.
    xd, yd = shape(dense)
    dx, dy = np.gradient(xd), np.gradient(yd)
    ddx, ddy = np.gradient(dx), np.gradient(dy)
    kappa = np.abs(dx * ddy - dy * ddx) / np.hypot(dx, dy) ** 3
    scale = max(1.0, 15.0 * kappa.max())
    spacing = min(spacing, 0.25 / (kappa.max() / scale))
    perimeter = polyline_length(xd, yd) * scale
    # Points equally spaced along the curve (the parameter t crowds them near the axes
    # for exponents above 2, leaving gaps that look like an open polyline).
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(xd), np.diff(yd)))])
    n_points = max(int(perimeter / spacing), 40)
    t = np.interp(np.linspace(0, arc[-1], n_points, endpoint=False), arc, dense)
    t = -t if clockwise else t
    x, y = shape(t)
    x, y = x * scale, y * scale
    c, s = np.cos(rotation), np.sin(rotation)
    x, y = c * x - s * y + offset[0], s * x + c * y + offset[1]
    track = track_from_points(x, y, np.full_like(x, width), np.full_like(x, width))
    assert track.length == pytest.approx(polyline_length(x, y), rel=5e-3)
    assert track.total_turning == pytest.approx((2 * np.pi) if clockwise else (-2 * np.pi))
    assert np.sum(track.mesh(60).curvature * track.mesh(60).ds) == pytest.approx(
        track.total_turning
    )


@settings(max_examples=30, deadline=None)
@given(
    radius=st.floats(35.0, 1000.0),  # laps of 220 m (MIN_LAP_LENGTH) and more
    spacing=st.floats(0.5, 8.0),
    start=st.floats(0.0, 2 * np.pi),
    clockwise=st.booleans(),
)
def test_circle_property(radius, spacing, start, clockwise):
    spacing = min(spacing, radius / 5)
    n = int(round(2 * math.pi * radius / spacing))
    t = start + (-1 if clockwise else 1) * 2 * math.pi * np.arange(n) / n
    x, y = radius * np.cos(t), radius * np.sin(t)
    track = track_from_points(x, y, np.full(n, 5.0), np.full(n, 5.0))
    sign = 1.0 if clockwise else -1.0
    assert track.length == pytest.approx(2 * math.pi * radius, rel=5e-3)
    np.testing.assert_allclose(track.curvature, sign / radius, rtol=0.02)


# --- bad input: TUMFTM CSV ---------------------------------------------------------------


@pytest.fixture
def good_rows():
    x, y = circle_points(100.0)
    return [f"{a:.6f},{b:.6f},5.000,5.000" for a, b in zip(x, y, strict=True)]


def csv_with(tmp_path, rows, header=HEADER) -> Path:
    path = tmp_path / "bad.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def test_good_csv_loads_and_tolerates_duplicates_and_repeated_first_point(tmp_path, good_rows):
    reference = read_tumftm_csv(csv_with(tmp_path, good_rows))
    assert reference.name == "bad" and reference.length == pytest.approx(2 * math.pi * 100, 1e-3)
    rows = good_rows[:10] + [good_rows[9], good_rows[9]] + good_rows[10:] + [good_rows[0]]
    again = read_tumftm_csv(csv_with(tmp_path, rows))
    assert again.length == pytest.approx(reference.length, rel=1e-9)


def edit(rows, index, value):
    rows = list(rows)
    rows[index] = value
    return rows


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        (lambda r: (r, "# x_m,y_m,w_right,w_left"), r"line 1: expected the header"),
        (lambda r: (r, "x,y"), r"line 1: expected the header"),
        (lambda r: (edit(r, 3, "1.0,2.0,5.0"), HEADER), r"line 5: expected 4 comma-separated"),
        (
            lambda r: (edit(r, 5, "1.0,abc,5.0,5.0"), HEADER),
            r"line 7: column 2 \(y_m\): 'abc' is not a number",
        ),
        (
            lambda r: (edit(r, 5, "1.0,2.0,5.0,"), HEADER),
            r"line 7: column 4 \(w_tr_left_m\): '' is not",
        ),
        (lambda r: (edit(r, 8, "nan,2.0,5.0,5.0"), HEADER), r"line 10: x is not finite"),
        (lambda r: (edit(r, 8, "1.0,inf,5.0,5.0"), HEADER), r"line 10: y is not finite"),
        (
            lambda r: (edit(r, 11, r[11].rsplit(",", 2)[0] + ",-1.0,5.0"), HEADER),
            r"line 13: w_right must be > 0, got -1",
        ),
        (
            lambda r: (edit(r, 11, r[11].rsplit(",", 1)[0] + ",0.0"), HEADER),
            r"line 13: w_left must be > 0, got 0",
        ),
        (lambda r: (r[:5], HEADER), r"only 5 distinct points; a track needs at least 10"),
        (lambda r: ([r[0]] * 20, HEADER), r"collapses to a single point"),
        (
            lambda r: (r[: len(r) // 2], HEADER),
            r"not closed: its last point \(line 64\) is 199\.9 m",
        ),
        (
            lambda r: (edit(r, 30, "300.0,300.0,5.0,5.0"), HEADER),
            r"line 32: the centerline reverses direction",
        ),
        (lambda r: ([], HEADER), r"no data lines"),
    ],
)
def test_bad_csv(tmp_path, good_rows, change, expected):
    rows, header = change(good_rows)
    path = csv_with(tmp_path, rows, header)
    with pytest.raises(TrackFormatError, match=expected) as info:
        read_tumftm_csv(path)
    assert str(path) in str(info.value)


def test_empty_csv(tmp_path):
    path = tmp_path / "empty.csv"
    path.write_text("\n")
    with pytest.raises(TrackFormatError, match="empty.csv: empty file"):
        read_tumftm_csv(path)


def test_self_intersecting_curl_is_rejected(tmp_path):
    # An oval with a small 360 deg curl in a straight: the path touches itself 94 m
    # further on (too close along the lap to be a bridge).
    pieces = [
        (250, 0),
        (2 * np.pi * 15, 1 / 15),
        (250, 0),
        (np.pi * 100, -1 / 100),
        (500, 0),
        (np.pi * 100, -1 / 100),
    ]
    x, y = integrate(pieces, spacing=2.0)
    path = write_csv(tmp_path / "curl.csv", x[:-1], y[:-1])
    with pytest.raises(
        TrackFormatError,
        match=r"curl.csv: the centerline crosses itself: the part at line \d+ crosses the "
        r"part at line \d+",
    ):
        read_tumftm_csv(path)


def test_shallow_crossing_is_rejected_and_steep_distant_one_is_a_bridge(tmp_path):
    x, y = integrate(figure_eight(10.0), spacing=4.0)
    with pytest.raises(TrackFormatError, match=r"crosses itself.* at 20 deg"):
        read_tumftm_csv(write_csv(tmp_path / "shallow.csv", x[:-1], y[:-1]))
    x, y = integrate(figure_eight(40.0), spacing=4.0)
    track = read_tumftm_csv(write_csv(tmp_path / "eight.csv", x[:-1], y[:-1]))
    assert len(track.crossings) == 1 and track.total_turning == 0.0
    assert "1 bridge crossing" in track.summary()


@pytest.mark.parametrize("first", [28, 29, 30, 31, 32])
def test_a_crossing_through_the_first_point_is_counted_once(tmp_path, first):
    """Issue 21: with the figure-eight's crossing on the lap's first point (point 30 of
    the 40 deg eight at 4 m spacing lies on both straights), the segments either side
    of that vertex and of the closing segment all meet the other part: still one
    crossing, as with the start a few points before or after it."""
    x, y = integrate(figure_eight(40.0), spacing=4.0)
    x, y = np.roll(x[:-1], -first), np.roll(y[:-1], -first)
    track = read_tumftm_csv(write_csv(tmp_path / f"eight{first}.csv", x, y))
    assert len(track.crossings) == 1, track.crossings
    assert track.total_turning == 0.0


def test_knot_with_three_crossings_is_rejected(tmp_path):
    t = np.linspace(0, 2 * np.pi, 1500, endpoint=False)
    x, y = 150 * (np.sin(t) + 2 * np.sin(2 * t)), 150 * (np.cos(t) - 2 * np.cos(2 * t))
    with pytest.raises(TrackFormatError, match="crosses itself 3 times"):
        read_tumftm_csv(write_csv(tmp_path / "trefoil.csv", x, y))


def test_track_from_points_errors_name_the_point():
    x, y = circle_points(100.0)
    w = np.full_like(x, 5.0)
    bad = x.copy()
    bad[3] = np.nan
    with pytest.raises(TrackFormatError, match=r"<arrays>: point 3: x is not finite"):
        track_from_points(bad, y, w, w)
    with pytest.raises(TrackFormatError, match=r"w_left must be a 1-D array of 126 values"):
        track_from_points(x, y, w, w[:-1])
    with pytest.raises(TrackFormatError, match=r"mine: point 7: slope must be within"):
        track_from_points(
            x, y, w, w, slope=np.where(np.arange(x.size) == 7, 1.0, 0.0), source="mine"
        )


# --- bad input: project TOML ---------------------------------------------------------------


def test_square_layout_loads(tmp_path):
    path = tmp_path / "square.toml"
    path.write_text(square_layout())
    track = read_project_track(path)
    assert track.name == "square" and track.source == str(path)
    assert track.length == pytest.approx(800 + 4 * 30 * math.pi / 2, rel=1e-3)


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ({"radius": "-5"}, r"segment 4: radius must be > 0, got -5"),
        ({"radius": '"20"'}, r"segment 4: radius must be a number, got '20'"),
        ({"radius": "true"}, r"segment 4: radius must be a number, got True"),
        ({"radius": None}, r"segment 4: missing field 'radius'"),
        ({"radius": "nan"}, r"segment 4: radius must be finite"),
        ({"angle": "400.0"}, r"segment 4: angle must be in \(0, 360\] deg, got 400"),
        ({"direction": '"up"'}, r"segment 4: direction must be 'right' or 'left', got 'up'"),
        ({"kind": '"spiral"'}, r"segment 4: kind must be 'straight' or 'arc', got 'spiral'"),
        ({"length": "10.0"}, r"segment 4 \(arc\): unknown key 'length'"),
        ({"colour": '"red"'}, r"segment 4 \(arc\): unknown key 'colour'"),
        ({"transition": "-1.0"}, r"segment 4: transition must be >= 0, got -1"),
        ({"transition": "100.0"}, r"segment 4: transition 100.0 m is longer than radius\*angle"),
        ({"width_left": "0.0"}, r"segment 4: width_left must be > 0, got 0"),
        ({"grade": "0.9"}, r"segment 4: grade must be within"),
        ({"grade": "0.05"}, r"the grades do not close: the lap climbs \+2\.36 m"),
        ({"angle": "80.0"}, r"the layout does not close: it ends .* heading off by \+10\.00 deg"),
        ({"radius": "31.0"}, r"the layout does not close: it ends 1\.41 m from the start"),
    ],
)
def test_bad_toml_fields(tmp_path, override, expected):
    path = tmp_path / "bad.toml"
    path.write_text(square_layout(**override))
    with pytest.raises(TrackFormatError, match=expected) as info:
        read_project_track(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[track\nname = 1", r"invalid TOML"),
        ('[segment]\nkind = "straight"', r"missing \[track\] table"),
        (TOML_OK, r"no \[\[segment\]\] entries"),
        (TOML_OK.replace('name = "square"', "name = 3"), r"\[track\]: name must be a str, got 3"),
        (TOML_OK.replace('name = "square"\n', ""), r"\[track\]: missing field 'name'"),
        (TOML_OK + "speed = 3\n", r"\[track\]: unknown key 'speed'"),
        (
            TOML_OK.replace("width_left = 5.0", "width_left = -2.0"),
            r"\[track\]: width_left must be > 0",
        ),
        ("[extra]\n" + TOML_OK, r"unknown table\(s\) \['extra'\]"),
    ],
)
def test_bad_toml_structure(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(TrackFormatError, match=expected):
        read_project_track(path)


def test_toml_crossing_names_segments(tmp_path):
    lines = [TOML_OK]
    for length, kappa in figure_eight(10.0):
        if kappa == 0:
            lines += ["[[segment]]", 'kind = "straight"', f"length = {length!r}"]
        else:
            direction = "right" if kappa > 0 else "left"
            angle = math.degrees(length * abs(kappa))
            lines += [
                "[[segment]]",
                'kind = "arc"',
                f"radius = {1 / abs(kappa)!r}",
                f"angle = {angle!r}",
                f'direction = "{direction}"',
            ]
    path = tmp_path / "eight.toml"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        TrackFormatError, match=r"the part at segment 1 crosses the part at segment 3"
    ):
        read_project_track(path)


# --- look-up -----------------------------------------------------------------------------


def test_unknown_name_lists_every_place(monkeypatch, tmp_path):
    monkeypatch.setenv("F1_MARL_TRACKS", str(tmp_path / "tracks"))
    monkeypatch.setenv("F1_MARL_CACHE", str(tmp_path / "cache"))
    with pytest.raises(TrackNotFoundError) as info:
        load_track("Atlantis")
    message = str(info.value)
    for part in (
        "'Atlantis' not found",
        "built-in tracks",
        "compact",
        str(tmp_path / "tracks"),
        str(tmp_path / "cache"),
        "F1_MARL_TRACKS",
        "download_track",
    ):
        assert part in message
    monkeypatch.delenv("F1_MARL_TRACKS")
    with pytest.raises(TrackNotFoundError, match="F1_MARL_TRACKS: not set"):
        load_track("Atlantis")


def test_lookup_order_env_folder_cache_and_paths(monkeypatch, tmp_path):
    x, y = circle_points(120.0)
    folder, cache = tmp_path / "mine", tmp_path / "cache"
    folder.mkdir()
    cache.mkdir()
    write_csv(folder / "MyRing.csv", x, y)
    write_csv(cache / "CachedRing.csv", x, y, w_right=7.0)
    monkeypatch.setenv("F1_MARL_TRACKS", str(folder))
    monkeypatch.setenv("F1_MARL_CACHE", str(cache))
    assert load_track("myring").name == "MyRing"
    assert load_track("cachedring").w_right[0] == pytest.approx(7.0)
    assert load_track(folder / "MyRing.csv").source == str(folder / "MyRing.csv")
    assert load_track(str(folder / "MyRing.csv")).name == "MyRing"
    with pytest.raises(TrackNotFoundError, match="does not exist"):
        load_track(tmp_path / "nothing.csv")
    with pytest.raises(TrackNotFoundError, match="does not exist"):
        load_track("nothing.toml")


def test_user_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("F1_MARL_CACHE", str(tmp_path / "c"))
    assert user_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("F1_MARL_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert user_cache_dir() == tmp_path / "xdg" / "f1_marl" / "tracks"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert user_cache_dir() == Path.home() / ".cache" / "f1_marl" / "tracks"


# --- download ----------------------------------------------------------------------------


class _Response(io.BytesIO):
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def test_download_writes_file_with_good_checksum(monkeypatch, tmp_path):
    x, y = circle_points(150.0)
    payload = write_csv(tmp_path / "src.csv", x, y).read_bytes()
    monkeypatch.setitem(tumftm.TUMFTM_SHA256, "Monza", hashlib.sha256(payload).hexdigest())
    urls = []

    def fake_urlopen(url, timeout):
        urls.append(url)
        return _Response(payload)

    monkeypatch.setattr(registry, "urlopen", fake_urlopen)
    cache = tmp_path / "cache"
    path = download_track("monza", cache_dir=cache)
    assert path == cache / "Monza.csv" and path.read_bytes() == payload
    assert urls == [
        f"https://raw.githubusercontent.com/TUMFTM/racetrack-database/{trk.TUMFTM_COMMIT}/tracks/Monza.csv"
    ]
    assert len(trk.TUMFTM_COMMIT) == 40
    assert download_track("Monza", cache_dir=cache) == path and len(urls) == 1  # cached
    monkeypatch.setenv("F1_MARL_CACHE", str(cache))
    monkeypatch.delenv("F1_MARL_TRACKS", raising=False)
    assert load_track("Monza").length == pytest.approx(2 * math.pi * 150, rel=1e-3)


def test_download_with_bad_checksum_writes_nothing(monkeypatch, tmp_path):
    monkeypatch.setattr(registry, "urlopen", lambda url, timeout: _Response(b"tampered"))
    cache = tmp_path / "cache"
    with pytest.raises(TrackFormatError, match="SHA-256 mismatch.*nothing written"):
        download_track("Spa", cache_dir=cache)
    assert not cache.exists() or not any(cache.iterdir())


def test_download_unknown_name_and_network_error(monkeypatch, tmp_path):
    with pytest.raises(TrackNotFoundError, match="not a circuit of the TUMFTM"):
        download_track("Atlantis", cache_dir=tmp_path)

    def offline(url, timeout):
        raise OSError("network unreachable")

    monkeypatch.setattr(registry, "urlopen", offline)
    with pytest.raises(TrackNotFoundError, match="could not download .*Spa.csv"):
        download_track("Spa", cache_dir=tmp_path)


def test_track_class_is_exported():
    assert isinstance(load_track("oval"), Track)


# --- limits: implausible geometry and sizes are refused before allocating ----------------


def test_track_in_millimetres_is_refused_naming_the_limit(tmp_path):
    x, y = circle_points(700.0, spacing=10.0)  # a 4.4 km circuit ...
    path = write_csv(tmp_path / "mm.csv", 1000 * x, 1000 * y)  # ... given in millimetres
    with pytest.raises(TrackFormatError, match=r"mm.csv: .* m long; at most MAX_LAP_LENGTH"):
        read_tumftm_csv(path)
    x, y = circle_points(100.0)
    with pytest.raises(TrackFormatError, match=r"MIN_LAP_LENGTH = 200 m"):
        track_from_points(x / 1000, y / 1000, np.full(x.size, 5.0), np.full(x.size, 5.0))


def test_scaled_track_is_refused_quickly(tmp_path):
    x, y = circle_points(700.0, spacing=10.0)
    path = write_csv(tmp_path / "huge.csv", 1e6 * x, 1e6 * y)
    t0 = time.perf_counter()
    with pytest.raises(TrackFormatError, match="MAX_LAP_LENGTH"):
        load_track(path)
    assert time.perf_counter() - t0 < 5.0  # nothing of the size of the lap was built


@pytest.mark.parametrize(
    ("w_right", "w_left", "expected"),
    [(1.0, 1.0, "2 m is outside MIN_WIDTH-MAX_WIDTH = 3-60 m"), (5.0, 80.0, "85 m is outside")],
)
def test_implausible_width_is_refused_naming_the_line(tmp_path, w_right, w_left, expected):
    x, y = circle_points(100.0)
    right, left = np.full(x.size, 5.0), np.full(x.size, 5.0)
    right[7], left[7] = w_right, w_left  # line 9 of the file (the header is line 1)
    path = write_csv(tmp_path / "w.csv", x, y, w_right=right, w_left=left)
    with pytest.raises(TrackFormatError, match=rf"w.csv: line 9: the track width .*{expected}"):
        read_tumftm_csv(path)


def rounded_square(side: float, radius: float, spacing: float = 0.25):
    """Points [m] of a square with corners rounded to ``radius``, counter-clockwise."""
    pieces = []
    for _ in range(4):
        pieces += [(side - 2 * radius, 0.0), (0.5 * math.pi * radius, -1.0 / radius)]
    x, y = integrate(pieces, spacing)
    return x[:-1], y[:-1]


def test_curvature_above_the_limit_is_refused():
    radius = 0.5 / limits.MAX_CURVATURE  # 1 m: a street corner, not a race track
    x, y = rounded_square(100.0, radius)
    w = np.full(x.size, 2.0)
    with pytest.raises(TrackFormatError, match=r"point \d+: the centerline curves with a radius"):
        track_from_points(x, y, w, w, smoothing=0.25)
    x, y = rounded_square(100.0, 10.0)  # an F1 hairpin passes
    w = np.full(x.size, 2.0)
    assert track_from_points(x, y, w, w, smoothing=0.25).length > 380


def test_toml_radius_and_total_length_limits(tmp_path):
    path = tmp_path / "tight.toml"
    path.write_text(square_layout(radius="1.0"))
    with pytest.raises(TrackFormatError, match=r"segment 4: radius must be >= 1 / MAX_CURVATURE"):
        read_project_track(path)
    path.write_text(square_layout(overrides={1: {"length": "1e12"}}))
    t0 = time.perf_counter()
    with pytest.raises(TrackFormatError, match=r"segments add up to 1e\+12 m; at most"):
        read_project_track(path)
    assert time.perf_counter() - t0 < 2.0


def test_too_many_points_are_refused():
    n = limits.MAX_POINTS + 1
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    with pytest.raises(TrackFormatError, match="at most MAX_POINTS"):
        track_from_points(1000 * np.cos(t), 1000 * np.sin(t), np.full(n, 5.0), np.full(n, 5.0))


def test_mesh_size_limit_is_named_before_allocating():
    track = load_track("compact")
    t0 = time.perf_counter()
    with pytest.raises(InvalidParameterError, match=r"n = 10000000 is above MAX_MESH_NODES"):
        track.mesh(10**7)
    assert time.perf_counter() - t0 < 0.5
    assert track.mesh(limits.MAX_MESH_NODES).n == limits.MAX_MESH_NODES
    with pytest.raises(ValueError, match="integer >= 10"):  # InvalidParameterError is one
        track.mesh(5)


def test_every_shipped_and_real_track_is_within_the_limits():
    names = builtin_track_names() + (CIRCUITS if os.environ.get("F1_MARL_TRACKS") else [])
    for name in names:
        try:
            track = load_track(name)
        except TrackNotFoundError:
            continue
        width = track.w_right + track.w_left
        assert limits.MIN_LAP_LENGTH < track.length < limits.MAX_LAP_LENGTH
        assert limits.MIN_WIDTH <= width.min() and width.max() <= limits.MAX_WIDTH
        assert np.abs(track.curvature).max() < limits.MAX_CURVATURE / 2, name


# --- paths: each wrong kind of path says what is wrong with it ---------------------------


def test_directory_as_track_file_says_it_is_a_directory(tmp_path, monkeypatch):
    folder = tmp_path / "tracks"
    folder.mkdir()
    for path in (folder, str(folder), str(folder) + os.sep):
        with pytest.raises(TrackFormatError, match=r"tracks: is a directory, not a track file"):
            load_track(path)
    with pytest.raises(TrackFormatError, match="is a directory"):
        read_tumftm_csv(folder)
    (tmp_path / "d.csv").mkdir()
    with pytest.raises(TrackFormatError, match=r"d.csv: is a directory"):
        load_track(tmp_path / "d.csv")
    monkeypatch.chdir(tmp_path)  # a bare name that is only a folder here
    with pytest.raises(TrackFormatError, match=r"tracks: is a directory"):
        load_track("tracks")


def test_other_path_cases_give_clear_errors(tmp_path, monkeypatch):
    empty = tmp_path / "empty.toml"
    empty.write_text("  \n\n")
    with pytest.raises(TrackFormatError, match=r"empty.toml: empty file"):
        load_track(empty)
    notes = tmp_path / "circuit.txt"
    notes.write_text(HEADER + "\n")
    with pytest.raises(TrackFormatError, match=r"circuit.txt: unknown track file extension '.txt'"):
        load_track(notes)
    picture = tmp_path / "map.csv"
    picture.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe")
    with pytest.raises(TrackFormatError, match=r"map.csv: is not a text file"):
        load_track(picture)
    good = write_csv(tmp_path / "ring.csv", *circle_points(100.0))

    def unreadable(self):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(Path, "read_bytes", unreadable)  # root reads through chmod 000
    with pytest.raises(
        TrackFormatError, match=r"ring.csv: cannot read the file: Permission denied"
    ):
        load_track(good)
    monkeypatch.undo()
    with pytest.raises(TrackNotFoundError, match="does not exist"):
        load_track(tmp_path / "absent.csv")
    big = tmp_path / "big.csv"
    with big.open("wb") as f:
        f.truncate(limits.MAX_FILE_BYTES + 1)  # sparse: no disk used
    with pytest.raises(TrackFormatError, match=r"big.csv: the file is 64 MiB; .* MAX_FILE_BYTES"):
        load_track(big)


# --- corners and straights: the one definition --------------------------------------------


def test_compact_corners_and_straights_match_its_layout():
    track = load_track("compact")
    mesh = track.mesh()
    corners = mesh.corners()
    assert len(corners) == len(track.corners()) == 7
    radii = [20, 50, 55, 170, 40, 90, 50]
    assert [round(c.min_radius / 5) * 5 for c in corners] == radii
    assert [c.direction for c in corners] == [
        "right",
        "left",
        "right",
        "right",
        "right",
        "left",
        "right",
    ]
    assert [round(c.turn_deg, -1) for c in corners] == [160, 60, 40, 60, 100, 30, 90]
    hairpin = max(corners, key=lambda c: c.peak_curvature)
    assert 995 <= hairpin.start_s < hairpin.apex_s < hairpin.end_s <= 1075
    nodes = hairpin.nodes()
    assert np.all(
        (mesh.s[nodes] >= hairpin.start_s - 1e-9) & (mesh.s[nodes] <= hairpin.end_s + 1e-9)
    )
    main = max(mesh.straights(), key=lambda r: r.length)
    assert main.length > 950 and main.spans(track.length)[-1][1] > 990  # crosses the line


def test_a_corner_across_the_finish_line_is_one_corner():
    ds = np.full(100, 2.0)
    gamma = np.zeros(100)
    gamma[:10] = gamma[-10:] = 1 / 50  # 20 intervals of 2 m at R = 50 m: 45.8 deg
    (corner,) = find_corners(ds, gamma)
    assert corner.start_s == 180.0 and corner.end_s == pytest.approx(220.0)
    assert corner.turn == pytest.approx(40 / 50) and corner.direction == "right"
    assert corner.spans(200.0) == [(180.0, 200.0), (0.0, pytest.approx(20.0))]
    assert list(corner.intervals) == [*range(90, 100), *range(10)]
    assert 0 in corner.nodes() and 10 in corner.nodes()
    gamma[:10] = 1 / 50 / 4  # under 15 deg in all: a kink, no corner
    gamma[-10:] = 0.0
    assert find_corners(ds, gamma) == []
    assert len(find_corners(np.full(50, 1.0), np.full(50, -0.1))) == 1  # all one curve
    with pytest.raises(ValueError, match="same length"):
        find_corners(ds, gamma[:-1])


def test_scenario_mesh_n_above_the_limit_names_file_and_field(tmp_path):
    from f1_marl.errors import ScenarioError
    from f1_marl.scenario import load_scenario

    with pytest.raises(
        ScenarioError, match=r"integer from 10 to MAX_MESH_NODES = 5000, got 10000000"
    ):
        load_scenario("default", mesh_n=10**7)
    text = (data_dir("envs") / "default.toml").read_text()
    assert "mesh_n = 300" in text
    path = tmp_path / "huge.toml"
    path.write_text(text.replace("mesh_n = 300", "mesh_n = 10000000", 1))
    with pytest.raises(ScenarioError, match=r"huge.toml: \[scenario\]: field 'mesh_n' .*MAX_MESH"):
        load_scenario(path)
    assert load_scenario("default", mesh_n=limits.MAX_MESH_NODES).mesh_n == limits.MAX_MESH_NODES
