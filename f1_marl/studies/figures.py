"""The case studies' figures, laid out like the paper's (matplotlib, imported here only).

* :func:`plot_trajectories` - case study 1: the two lines within the track limits at
  each situation (with the time gap), and B's drag and downforce reductions over the
  lap split into longitudinal and lateral parts, the situations marked;
* :func:`plot_gaps` - case study 2: the time gap over s, one panel per game, solid with
  B starting behind and dashed with B starting ahead;
* :func:`plot_overtakes` - case study 3: the track map with each case's last overtake
  labelled by B's energy target, and the overtake location against the energy.

Every figure is saved atomically (:func:`f1_marl.fileio.save_figure`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from f1_marl.colors import car_colors
from f1_marl.fileio import save_figure
from f1_marl.studies.situations import Situation
from f1_marl.studies.wake import wake_split

MARKERS = {"slow corner": "o", "straight": "^", "high-speed corner": "s"}
WINDOW_M = 160.0  # m of track shown either side of a situation's point


def _save(fig, path: str | Path | None):
    if path is not None:
        save_figure(fig, path, dpi=130, bbox_inches="tight")
    return fig


def _draw_edges(ax, track, s: np.ndarray) -> None:
    """Track limits over the arc lengths ``s`` [m] (shaded in between)."""
    w_right, w_left = track.widths_at(s)
    xr, yr = track.position(s, w_right)
    xl, yl = track.position(s, -w_left)
    ax.fill(np.concatenate([xr, xl[::-1]]), np.concatenate([yr, yl[::-1]]), color="0.9", lw=0)
    ax.plot(xr, yr, color="0.3", lw=0.8)
    ax.plot(xl, yl, color="0.3", lw=0.8)


def plot_trajectories(solution, situations: Sequence[Situation], path=None,
                      car: str = "B", other: str = "A"):
    """Case study 1's figure for a two-car ``solution`` and its situations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    track = solution.scenario.mesh().track
    colors = car_colors(solution.cars)
    fig = plt.figure(figsize=(13, 8.5))
    grid = fig.add_gridspec(2, max(3, len(situations)), height_ratios=[1.25, 1])
    s_all = solution.s
    for i, sit in enumerate(situations):
        ax = fig.add_subplot(grid[0, i])
        window = np.linspace(sit.s - WINDOW_M, sit.s + WINDOW_M, 200) % track.length
        _draw_edges(ax, track, window)
        for name in (other, car):
            c = solution.car(name)
            s_loc = (s_all - sit.s + 0.5 * track.length) % track.length - 0.5 * track.length
            keep = np.abs(s_loc) <= WINDOW_M
            order = np.argsort(s_loc[keep])
            x, y = track.position(s_all[keep][order], c.state("y")[keep][order])
            ax.plot(x, y, color=colors[name], lw=1.8, label=name)
            px, py = track.position(sit.s, float(np.interp(sit.s, s_all, c.state("y"))))
            ax.plot(px, py, MARKERS.get(sit.kind, "o"), color=colors[name], ms=8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{sit.kind} (s = {sit.s:.0f} m)\nt_gap = {sit.wake['t_gap_s']:.2f} s, "
                     f"y_gap = {sit.wake['y_gap_m']:+.2f} m", fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
        if i == 0:
            ax.legend(loc="best", fontsize=8)
    split = wake_split(solution, car, other)
    for j, (title, parts) in enumerate(
        [
            ("drag reduction of " + car,
             [("longitudinal", split.drag_long), ("lateral", split.drag_lat),
              ("C_x_int", split.c_x)]),
            ("downforce reduction of " + car,
             [("longitudinal", split.down_long), ("lateral", split.down_lat),
              ("C_z_int", split.c_z)]),
        ]
    ):
        ax = fig.add_subplot(grid[1, 0:2] if j == 0 else grid[1, 2:])
        for (label, values), style in zip(parts, ("--", ":", "-"), strict=True):
            ax.plot(split.s, values, style, lw=1.2 if style != "-" else 1.8, label=label)
        total = parts[-1][1]
        for sit in situations:
            ax.plot(split.s[sit.k], total[sit.k], MARKERS.get(sit.kind, "o"), color="black",
                    ms=8, mfc="none", mew=1.5)
        ax.set_xlim(0, track.length)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("s [m]")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(f"{track.name}: {solution.kind}, lap times "
                 + ", ".join(f"{n} {t:.3f} s" for n, t in solution.lap_times().items()))
    fig.tight_layout()
    return _save(fig, path)


def plot_gaps(panels: dict[str, list[tuple[str, np.ndarray, np.ndarray, str]]], path=None):
    """Case study 2's figure: one panel per title, each a list of (label, s [m],
    t_gap [s], line style)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 2.6 * len(panels)), sharex=True,
                             squeeze=False)
    for ax, (title, lines) in zip(axes[:, 0], panels.items(), strict=True):
        for label, s, t_gap, style in lines:
            ax.plot(s, t_gap, style, color="black", lw=1.4, label=label)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.set_ylabel("t_gap [s]")
        ax.set_title(title, fontsize=10)
        ax.legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("s [m]")
    fig.tight_layout()
    return _save(fig, path)


def plot_overtakes(track, entries: Sequence[dict], path=None):
    """Case study 3's figure: ``entries`` with ``dE_b_target_B_J`` [J],
    ``last_overtake_s`` [m] (None: no overtake), ``y_B_m`` (B's offset there [m]) and
    ``B_finishes_ahead`` (whether that pass is final)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_map, ax_s) = plt.subplots(1, 2, figsize=(13, 5.5),
                                       gridspec_kw={"width_ratios": [1.4, 1]})
    s_line = np.linspace(0.0, track.length, 1500)
    _draw_edges(ax_map, track, s_line)
    done = [e for e in entries if e.get("last_overtake_s") is not None]
    # B's last pass is final (red x) or A passes back later (open blue circle)
    kept = [e for e in done if e.get("B_finishes_ahead", True)]
    undone = [e for e in done if not e.get("B_finishes_ahead", True)]
    styles = ((kept, dict(marker="x", color="#d62728", ms=9, mew=2, ls="none"),
               "B ahead at the end"),
              (undone, dict(marker="o", mfc="none", color="#1f77b4", ms=8, mew=1.5, ls="none"),
               "A passes back later"))
    for group, style, _ in styles:
        for e in group:
            x, y = track.position(e["last_overtake_s"], e.get("y_B_m", 0.0))
            ax_map.plot(x, y, **style)
            ax_map.annotate(f"{e['dE_b_target_B_J'] / 1e6:g} MJ", (float(x), float(y)),
                            textcoords="offset points", xytext=(6, 6), fontsize=8)
    x0, y0 = track.position(0.0)
    ax_map.plot(x0, y0, "k|", ms=14, mew=3)
    ax_map.set_aspect("equal", adjustable="datalim")
    ax_map.set_title(f"{track.name}: last overtake of B")
    ax_map.set_xticks([])
    ax_map.set_yticks([])
    for group, style, label in styles:
        if group:
            ax_s.plot([e["dE_b_target_B_J"] / 1e6 for e in group],
                      [e["last_overtake_s"] for e in group], label=label, **style)
    never = [e for e in entries if e.get("last_overtake_s") is None]
    if never:
        ax_s.plot([e["dE_b_target_B_J"] / 1e6 for e in never], [0.0] * len(never), "s",
                  mfc="none", color="0.4", label="no overtake")
    if entries:
        ax_s.legend(loc="best", fontsize=8)
    ax_s.set_xlabel("dE_b_target of B [MJ]")
    ax_s.set_ylabel("s of the last overtake [m]")
    ax_s.set_ylim(0, track.length)
    ax_s.grid(alpha=0.3)
    fig.tight_layout()
    return _save(fig, path)
