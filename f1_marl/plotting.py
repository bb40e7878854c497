"""Figures of solutions and tracks (matplotlib, imported lazily: ``import f1_marl`` does
not need it).

Every function builds a standalone :class:`matplotlib.figure.Figure` (no pyplot state,
safe with the Agg backend and in threads), optionally saves it as a PNG to ``path`` and
returns it. Car colours follow the paper: A red, B blue, further cars from a cycle.

* :func:`plot_solution` - one or more cars: racing line on the map coloured by speed,
  speed, battery energy and K2ES counter, MGU-K and fuel power over the lap;
* :func:`plot_game` - two or more cars: time gaps to the first car, lateral offsets
  with the track limits, wake reductions felt by each car;
* :func:`plot_track` - the track map with the mesh nodes.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from f1_marl.colors import CAR_COLORS, OTHER_COLORS, car_colors
from f1_marl.fileio import save_figure
from f1_marl.track import find_corners

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from f1_marl.ocp.solution import CarSolution, Solution
    from f1_marl.track import Mesh, Track

_EDGE_COLOR = "0.25"
_DPI = 120


def _new_figure(width: float, height: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=_DPI, layout="constrained")


def _finish(fig: Figure, path: str | Path | None) -> Figure:
    if path is not None:
        save_figure(fig, path, format="png")
    return fig


def _ordered_cars(solution: Solution) -> list[str]:
    """Car names in the scenario's order (the first is the reference of the gaps)."""
    order = [name for name in solution.scenario.car_names if name in solution.cars]
    return order + [name for name in solution.cars if name not in order]


def _interval_curvature(track: Track, s: np.ndarray) -> np.ndarray:
    """Mean curvature [1/m] over the intervals of the nodes ``s`` (the mesh's rule)."""
    return track.mean_curvature(s[:-1], s[1:])


def _corner_spans(track: Track, s: np.ndarray) -> list[tuple[float, float]]:
    """Arc-length spans [m] of the corners (:func:`f1_marl.track.find_corners`) on the
    intervals of the nodes ``s``; a corner across the finish line gives two spans."""
    corners = find_corners(np.diff(s), _interval_curvature(track, s))
    return [span for corner in corners for span in corner.spans(track.length)]


def _shade_corners(ax: Axes, spans: list[tuple[float, float]], label: bool = False) -> None:
    for i, (a, b) in enumerate(spans):
        ax.axvspan(
            a / 1e3, b / 1e3, color="0.92", zorder=0, label="corner" if label and i == 0 else None
        )


def _step(values: np.ndarray) -> np.ndarray:
    """Interval values (N-1) padded to N for a ``steps-post`` line over the nodes."""
    return np.append(values, values[-1])


def _draw_track(ax: Axes, track: Track, marker_every: float | None = None) -> float:
    """Track edges, centerline, start/finish line, driving direction and distance
    markers on ``ax`` (equal aspect); returns the map's size [m]."""
    x_r, y_r, x_l, y_l = track.boundaries()
    ax.fill(
        np.concatenate([x_r, x_l[::-1]]),
        np.concatenate([y_r, y_l[::-1]]),
        color="0.88",
        lw=0,
        zorder=0,
    )
    ax.plot(x_r, y_r, color=_EDGE_COLOR, lw=0.8, zorder=1)
    ax.plot(x_l, y_l, color=_EDGE_COLOR, lw=0.8, zorder=1)
    size = float(max(np.ptp(np.concatenate([x_r, x_l])), np.ptp(np.concatenate([y_r, y_l]))))
    w_r0, w_l0 = (float(w) for w in track.widths_at(0.0))
    sf = [track.position(0.0, -w_l0 - 0.01 * size), track.position(0.0, w_r0 + 0.01 * size)]
    ax.plot(
        [float(sf[0][0]), float(sf[1][0])],
        [float(sf[0][1]), float(sf[1][1])],
        color="black",
        lw=3,
        solid_capstyle="butt",
        zorder=4,
    )
    label_xy = track.position(0.0, -w_l0 - 0.04 * size)
    placed = [label_xy]  # text and arrow positions, kept inside the axes limits
    ax.annotate(
        "S/F",
        (float(label_xy[0]), float(label_xy[1])),
        ha="center",
        va="center",
        fontsize=9,
        fontweight="bold",
        zorder=5,
    )
    # driving direction: an arrow beside the track, just after the start line
    s_a, s_b = 0.01 * track.length, 0.01 * track.length + min(0.06 * track.length, 0.15 * size)
    offset = -(max(track.w_left) + 0.025 * size)
    tail, head = track.position(s_a, offset), track.position(s_b, offset)
    placed += [tail, head]
    ax.annotate(
        "",
        xy=(float(head[0]), float(head[1])),
        xytext=(float(tail[0]), float(tail[1])),
        arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.5},
        zorder=5,
    )
    if marker_every:
        for s_mark in np.arange(marker_every, track.length - 0.5 * marker_every, marker_every):
            w_l = float(track.widths_at(s_mark)[1])
            px, py = track.position(s_mark, -w_l - 0.03 * size)
            placed.append((px, py))
            ax.annotate(
                f"{s_mark / 1e3:g} km",
                (float(px), float(py)),
                ha="center",
                va="center",
                fontsize=7,
                color="0.35",
                zorder=5,
            )
    ax.update_datalim(np.array([(float(px), float(py)) for px, py in placed]))
    ax.set_aspect("equal", adjustable="box")
    ax.margins(0.04)
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return size


def _map_aspect(track: Track) -> float:
    """Width / height of the track's bounding box (for sizing the map axes)."""
    x_r, y_r, x_l, y_l = track.boundaries()
    width = np.ptp(np.concatenate([x_r, x_l]))
    height = np.ptp(np.concatenate([y_r, y_l]))
    return float(np.clip(width / max(height, 1.0), 0.5, 2.5))


def _marker_spacing(length: float) -> float:
    """Distance [m] between the km markers on a map: 500 m on short tracks, else 1 km."""
    return 500.0 if length < 4000.0 else 1000.0


def _lap_label(name: str, car: CarSolution) -> str:
    return f"{name} ({car.lap_time:.3f} s)"


def plot_solution(solution: Solution, path: str | Path | None = None) -> Figure:
    """The figure of a solve (what the CLI saves for a single-car solve).

    Panels: (a) the map with the track edges and each car's racing line (the first car
    coloured by speed [km/h], with a colorbar; further cars as thin lines in their
    colour), start/finish, driving direction and distance markers [km]; (b) speed
    [km/h]; (c) battery energy E_b [MJ] (solid) and the K2ES counter E_K2ES [MJ]
    (dashed); (d) MGU-K electrical power P_kdc [kW] and, lightly on a second axis, fuel
    power P_f [kW]; all over the arc length s [km], corners shaded. ``path``: PNG file
    to write. Returns the figure (axes: map, colorbar, speed, energy, power, fuel).
    """
    from matplotlib.collections import LineCollection

    track = solution.scenario.track()
    names = _ordered_cars(solution)
    colors = car_colors(names)
    s = np.asarray(solution.s, float)
    s_km = s / 1e3
    spans = _corner_spans(track, s)
    curvature = _interval_curvature(track, s)

    map_width = float(np.clip(_map_aspect(track) * 7.0, 4.5, 9.0)) + 1.3  # + colorbar
    fig = _new_figure(map_width + 7.5, 8.5)
    grid = fig.add_gridspec(3, 2, width_ratios=(map_width, 7.5))
    ax_map = fig.add_subplot(grid[:, 0])
    ax_v = fig.add_subplot(grid[0, 1])
    ax_e = fig.add_subplot(grid[1, 1], sharex=ax_v)
    ax_p = fig.add_subplot(grid[2, 1], sharex=ax_v)

    _draw_track(ax_map, track, _marker_spacing(track.length))
    first = solution.cars[names[0]]
    v_kmh = first.state("v") * 3.6
    px, py = track.position(s, first.state("y"))
    points = np.column_stack([px, py])
    segments = np.stack([points[:-1], points[1:]], axis=1)
    line = LineCollection(segments, cmap="turbo", linewidths=2.2, zorder=3)
    line.set_array(0.5 * (v_kmh[:-1] + v_kmh[1:]))
    ax_map.add_collection(line)
    fig.colorbar(line, ax=ax_map, shrink=0.6, pad=0.01, label=f"speed of {names[0]} [km/h]")
    for name in names[1:]:
        car = solution.cars[name]
        ox, oy = track.position(s, car.state("y"))
        ax_map.plot(ox, oy, color=colors[name], lw=0.9, zorder=4, label=name)
    if len(names) > 1:
        ax_map.legend(
            loc="upper left",
            bbox_to_anchor=(0.0, -0.08),
            ncol=len(names) - 1,
            fontsize=8,
            title="other cars",
            title_fontsize=8,
        )
    ax_map.set_title(f"racing line ({names[0]} coloured by speed)", fontsize=10)

    for ax in (ax_v, ax_e, ax_p):
        _shade_corners(ax, spans)
        ax.grid(True, lw=0.4, alpha=0.6)
    for name in names:
        car = solution.cars[name]
        c = colors[name]
        ax_v.plot(s_km, car.state("v") * 3.6, color=c, lw=1.3, label=_lap_label(name, car))
        ax_e.plot(s_km, car.state("E_b") / 1e6, color=c, lw=1.3, label=f"{name} E_b")
        ax_e.plot(s_km, car.state("E_K2ES") / 1e6, color=c, lw=1.1, ls="--", label=f"{name} E_K2ES")
        P_kdc = car.derived(curvature)["P_kdc"]
        ax_p.plot(
            s_km, _step(P_kdc) / 1e3, color=c, lw=1.1, drawstyle="steps-post", label=f"{name} P_kdc"
        )
    p0 = first.params
    ax_e.axhline(p0.E_K2ES_max / 1e6, color="0.4", lw=0.8, ls=":", label="K2ES limit")
    ax_p.axhline(p0.P_kdc_max / 1e3, color="0.4", lw=0.8, ls=":")
    ax_p.axhline(p0.P_kdc_min / 1e3, color="0.4", lw=0.8, ls=":")
    ax_f = ax_p.twinx()
    for name in names:
        car = solution.cars[name]
        ax_f.fill_between(
            s_km, _step(car.control("P_f")) / 1e3, step="post", color=colors[name], alpha=0.12, lw=0
        )
    ax_f.set_ylim(0.0, 2.6 * p0.P_f_max / 1e3)  # fuel in the lower part, behind P_kdc
    ax_f.set_ylabel("fuel power P_f [kW] (shaded)", color="0.45")
    ax_f.tick_params(axis="y", colors="0.45")
    ax_p.set_zorder(ax_f.get_zorder() + 1)
    ax_p.patch.set_visible(False)

    ax_v.set_ylabel("speed [km/h]")
    ax_v.legend(loc="lower right", fontsize=8, title="lap time", title_fontsize=8)
    ax_e.set_ylabel("energy [MJ]")
    ax_e.legend(loc="best", fontsize=8, ncol=max(1, len(names)))
    ax_p.set_ylabel("MGU-K power P_kdc [kW]")
    ax_p.set_xlabel("s [km]   (grey bands: corners)")
    ax_p.set_xlim(s_km[0], s_km[-1])
    for ax in (ax_v, ax_e):
        ax.tick_params(labelbottom=False)
    laps = ", ".join(f"{n} {solution.cars[n].lap_time:.3f} s" for n in names)
    fig.suptitle(
        f"{solution.kind} on {track.name} (N = {s.size}): lap {laps}"
        + ("" if solution.converged else f"  [NOT CONVERGED: {solution.status}]"),
        fontsize=12,
    )
    return _finish(fig, path)


def plot_game(solution: Solution, path: str | Path | None = None) -> Figure:
    """Interaction of two or more cars over the lap, against s [km]:

    (a) gap time ``t_gap = t_i - t_first`` [s] of each car to the first car of the
    scenario (positive: behind; the paper's ``t_B - t_A``), with the collision threshold
    ``t_gap_min``; (b) lateral offsets y [m] (positive right) of every car with the track
    limits of the car's centre; (c) the wake reductions C_x_int (drag, solid) and
    C_z_int (downforce, dashed) [-] felt by each car. The title gives the kind of game
    and the lap times. Returns the figure (three axes).
    """
    names = _ordered_cars(solution)
    if len(names) < 2:
        raise ValueError(f"plot_game needs two or more cars, the solution has {names}")
    track = solution.scenario.track()
    colors = car_colors(names)
    s = np.asarray(solution.s, float)
    s_km = s / 1e3
    spans = _corner_spans(track, s)

    fig = _new_figure(12.0, 8.5)
    ax_t, ax_y, ax_c = fig.subplots(3, 1, sharex=True)
    for ax in (ax_t, ax_y, ax_c):
        _shade_corners(ax, spans)
        ax.grid(True, lw=0.4, alpha=0.6)

    ref = solution.cars[names[0]]
    t_gap_min = max(solution.cars[n].params.t_gap_min for n in names)
    ax_t.axhline(0.0, color=colors[names[0]], lw=1.0, label=f"{names[0]} (reference)")
    for name in names[1:]:
        gap = solution.cars[name].state("t") - ref.state("t")
        ax_t.plot(s_km, gap, color=colors[name], lw=1.4, label=f"{name} - {names[0]}")
    ax_t.axhspan(
        -t_gap_min,
        t_gap_min,
        color="0.6",
        alpha=0.25,
        lw=0,
        label=f"|t_gap| < t_gap_min = {t_gap_min:g} s",
    )
    ax_t.set_ylabel(f"t_gap to {names[0]} [s]\n(> 0: behind)")
    ax_t.legend(loc="best", fontsize=8)

    w_car = max(solution.cars[n].params.w_car for n in names)
    w_right, w_left = track.widths_at(s)
    y_max, y_min = w_right - 0.5 * w_car, -(w_left - 0.5 * w_car)
    low = float(np.min(y_min)) - 1.0
    high = float(np.max(y_max)) + 1.0
    ax_y.fill_between(s_km, y_max, high, color="0.7", lw=0)
    ax_y.fill_between(s_km, low, y_min, color="0.7", lw=0, label="outside the track limits")
    for name in names:
        ax_y.plot(s_km, solution.cars[name].state("y"), color=colors[name], lw=1.3, label=name)
    ax_y.set_ylim(low, high)
    ax_y.set_ylabel("lateral offset y [m]\n(> 0: right)")
    ax_y.legend(loc="upper right", fontsize=8, ncol=len(names) + 1)

    for name in names:
        car = solution.cars[name]
        ax_c.plot(
            s_km,
            _step(car.c_x_int),
            color=colors[name],
            lw=1.3,
            drawstyle="steps-post",
            label=f"{name} C_x_int (drag)",
        )
        ax_c.plot(
            s_km,
            _step(car.c_z_int),
            color=colors[name],
            lw=1.1,
            ls="--",
            drawstyle="steps-post",
            label=f"{name} C_z_int (downforce)",
        )
    ax_c.set_ylabel("wake reduction [-]")
    ax_c.set_ylim(bottom=0.0)
    ax_c.set_xlabel("s [km]   (grey bands: corners)")
    ax_c.set_xlim(s_km[0], s_km[-1])
    ax_c.legend(loc="upper right", fontsize=8, ncol=len(names))

    laps = ", ".join(f"{n} {solution.cars[n].lap_time:.3f} s" for n in names)
    extra = [f"{k} {solution.meta[k]}" for k in ("leader", "responder") if k in solution.meta]
    fig.suptitle(
        f"{solution.kind} on {track.name}"
        + (f" ({', '.join(extra)})" if extra else "")
        + f": lap {laps}"
        + ("" if solution.converged else f"  [NOT CONVERGED: {solution.status}]"),
        fontsize=12,
    )
    return _finish(fig, path)


def plot_track(track: Track, mesh: Mesh | None = None, path: str | Path | None = None) -> Figure:
    """The track map: edges, centerline, start/finish, driving direction, distance
    markers [km] and, with ``mesh``, its nodes on the centerline (coloured by the step
    length ds [m]). Returns the figure (map axes, plus a colorbar with a mesh)."""
    fig = _new_figure(float(np.clip(_map_aspect(track) * 7.0, 4.5, 12.0)) + 1.8, 8.0)
    ax = fig.add_subplot()
    _draw_track(ax, track, _marker_spacing(track.length))
    ax.plot(
        *track.position(np.append(track.s, track.length)),
        color="0.55",
        lw=0.6,
        ls="--",
        zorder=2,
        label="centerline",
    )
    title = f"{track.name}: {track.length:.0f} m"
    if mesh is not None:
        nx, ny = track.position(mesh.s)
        ds = np.append(mesh.ds, mesh.ds[-1])
        dots = ax.scatter(nx, ny, c=ds, cmap="viridis", s=7, zorder=3, label="mesh nodes")
        fig.colorbar(dots, ax=ax, shrink=0.6, pad=0.01, label="mesh step ds [m]")
        title += f", mesh N = {mesh.n} (ds {mesh.ds.min():.1f}-{mesh.ds.max():.1f} m)"
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.08), ncol=2, fontsize=8)
    ax.set_title(title, fontsize=11)
    return _finish(fig, path)


__all__ = ["CAR_COLORS", "OTHER_COLORS", "car_colors", "plot_game", "plot_solution", "plot_track"]
