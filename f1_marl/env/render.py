"""Rendering of a race: the track map with the cars, their recent lines and wakes, a
zoomed view around the cars, and a gap/energy panel. Matplotlib is imported here only
(lazily, by the env's ``render()``), Agg for ``rgb_array``.

The picture is drawn at one instant: the time T at which the leading car (the smallest
time at the current node) is at the current node; every other car is placed where its
recorded line passed at time T. A car's wake is drawn along its own line behind it,
shaded by the drag reduction a follower would feel there (the wake's longitudinal
curve of the age T - t of that point of the line).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from f1_marl.colors import car_colors
from f1_marl.physics import d_drag_long
from f1_marl.sim import SimModel

_TRACK = "#c8c8c8"
_CAR_LENGTH = 5.6  # m
_WAKE_AGE = 1.5  # s of wake drawn behind each car
_TRAIL_S = 600.0  # m of line drawn on the map


class Renderer:
    """Draws frames of one race (``draw(frame) -> RGB array``, or a window update)."""

    def __init__(self, model: SimModel, track: Any, *, human: bool = False) -> None:
        self.model = model
        self.track = track
        self.human = human
        if human:
            import matplotlib.pyplot as plt

            self._plt = plt
            self.fig = plt.figure(figsize=(12, 6.75), dpi=100)
            plt.show(block=False)
            self.canvas = self.fig.canvas
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.fig = Figure(figsize=(12, 6.75), dpi=100)
            self.canvas = FigureCanvasAgg(self.fig)
        self._dynamic: list[Any] = []
        self._build()

    # --- static layout --------------------------------------------------------------
    def _build(self) -> None:
        fig = self.fig
        fig.patch.set_facecolor("white")
        self.ax_map = fig.add_axes((0.01, 0.36, 0.53, 0.56))
        self.ax_panel = fig.add_axes((0.01, 0.01, 0.53, 0.33))
        self.ax_zoom = fig.add_axes((0.56, 0.02, 0.43, 0.90))
        self._zoom_aspect = (0.43 * 12.0) / (0.90 * 6.75)  # width / height of the zoom view
        for ax in (self.ax_map, self.ax_zoom):
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            self._draw_track(ax)
        self.ax_panel.set_axis_off()
        self.ax_panel.set_xlim(0, 1)
        self.ax_panel.set_ylim(0, 1)
        x = self.track.x
        y = self.track.y
        pad = 0.04 * max(np.ptp(x), np.ptp(y))
        self.ax_map.set_xlim(x.min() - pad, x.max() + pad)
        self.ax_map.set_ylim(y.min() - pad, y.max() + pad)
        for ax in (self.ax_map, self.ax_zoom, self.ax_panel):
            for spine in ax.spines.values():
                spine.set_color("#999999")

    def _draw_track(self, ax: Any) -> None:
        from matplotlib.patches import PathPatch
        from matplotlib.path import Path

        xr, yr, xl, yl = self.track.boundaries()
        ring = np.concatenate([np.column_stack([xr, yr]), np.column_stack([xl, yl])[::-1]])
        codes = np.full(len(ring), Path.LINETO)
        codes[0] = codes[len(xr)] = Path.MOVETO
        ax.add_patch(PathPatch(Path(ring, codes), facecolor=_TRACK, edgecolor="none", zorder=0))
        ax.plot(xr, yr, color="#555555", lw=0.8, zorder=1)
        ax.plot(xl, yl, color="#555555", lw=0.8, zorder=1)
        ax.plot(self.track.x, self.track.y, color="white", lw=0.6, ls=(0, (6, 6)), zorder=1)
        s = np.array([0.0, 0.0])
        w_r, w_l = self.track.widths_at(s[:1])
        line_x, line_y = self.track.position(s, np.array([w_r[0], -w_l[0]]))
        ax.plot(line_x, line_y, color="black", lw=2.5, zorder=2)

    # --- one frame -------------------------------------------------------------------
    def draw(self, frame: dict[str, Any]) -> np.ndarray | None:
        """Draw ``frame`` (built by the env); returns the RGB image, None for ``human``."""
        for artist in self._dynamic:
            artist.remove()
        self._dynamic = []
        where = self._positions(frame)
        self._draw_cars(self.ax_map, frame, where, zoom=False)
        self._draw_cars(self.ax_zoom, frame, where, zoom=True)
        self._draw_panel(frame, where)
        if self.human:
            self.canvas.draw_idle()
            self._plt.pause(1e-3)
            return None
        self.canvas.draw()
        return np.asarray(self.canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        """Release the figure (and its window)."""
        if self.human:
            self._plt.close(self.fig)

    def _positions(self, frame: dict[str, Any]) -> dict[str, Any]:
        """Instant T and each car's (s, y) at T, interpolated along its recorded line."""
        active = frame["active"]
        cars = frame["cars"]
        racing = [i for i, a in enumerate(active) if a] or list(range(len(cars)))
        T = min(cars[i].t for i in racing)
        s_at, y_at = [], []
        for h in frame["history"]:
            hs = np.array([p[0] for p in h])
            hy = np.array([p[1] for p in h])
            ht = np.array([p[2] for p in h])
            s_at.append(float(np.interp(T, ht, hs)))
            y_at.append(float(np.interp(T, ht, hy)))
        return {"T": T, "s": s_at, "y": y_at}

    def _world(self, s: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.track.position(np.mod(s, self.track.length), y)

    def _draw_cars(self, ax: Any, frame: dict[str, Any], where: dict[str, Any], zoom: bool) -> None:
        from matplotlib.collections import PolyCollection
        from matplotlib.patches import Polygon

        T = where["T"]
        w_car = float(np.min(np.atleast_1d(self.model.stacked.w_car)))
        colors = car_colors(frame["names"])
        for i, h in enumerate(frame["history"]):
            color = colors[frame["names"][i]]
            hs = np.array([p[0] for p in h])
            hy = np.array([p[1] for p in h])
            ht = np.array([p[2] for p in h])
            past = ht <= T
            s_now, y_now = where["s"][i], where["y"][i]
            ts = np.append(hs[past], s_now)
            ty = np.append(hy[past], y_now)
            tt = np.append(ht[past], T)
            keep = ts >= s_now - _TRAIL_S
            ts, ty, tt = ts[keep], ty[keep], tt[keep]
            if ts.size >= 2:
                # wake band along the line, shaded by the drag reduction behind the car
                age = T - tt
                band = age <= _WAKE_AGE
                if band.sum() >= 2:
                    # resampled every metre so that the shading is smooth
                    bs = np.linspace(ts[band][0], ts[band][-1], max(int(np.ptp(ts[band])), 2))
                    by = np.interp(bs, ts[band], ty[band])
                    ba = np.interp(bs, ts[band], age[band])
                    xl, yl = self._world(bs, by - 1.5 * w_car)
                    xr, yr = self._world(bs, by + 1.5 * w_car)
                    quads = [
                        [
                            (xl[m], yl[m]),
                            (xl[m + 1], yl[m + 1]),
                            (xr[m + 1], yr[m + 1]),
                            (xr[m], yr[m]),
                        ]
                        for m in range(bs.size - 1)
                    ]
                    # the gap a follower at each point would have: its age [s] or, for a
                    # wake set in distance, the distance behind this car [m]
                    p_i = self.model.cars[i]
                    gap = ba if p_i.wake_gap == "time" else s_now - bs
                    strength = d_drag_long(0.5 * (gap[:-1] + gap[1:]), p_i) / 0.4
                    rgba = np.zeros((len(quads), 4))
                    rgba[:, :3] = np.array([int(color[k : k + 2], 16) / 255 for k in (1, 3, 5)])
                    rgba[:, 3] = np.clip(0.6 * strength, 0.0, 0.6)
                    coll = PolyCollection(quads, facecolors=rgba, edgecolors="none", zorder=3)
                    ax.add_collection(coll)
                    self._dynamic.append(coll)
                wx, wy = self._world(ts, ty)
                (line,) = ax.plot(wx, wy, color=color, lw=1.6 if zoom else 1.2, zorder=4)
                self._dynamic.append(line)
            cx, cy = self._world(np.array([s_now]), np.array([y_now]))
            alive = frame["active"][i]
            if zoom:
                psi = float(self.track.heading_at(np.mod(s_now, self.track.length)))
                ang = psi - frame["cars"][i].phi
                fx, fy = np.cos(ang), np.sin(ang)
                rx, ry = np.sin(ang), -np.cos(ang)
                L, W = 0.5 * _CAR_LENGTH, 0.5 * w_car
                corners = [
                    (cx[0] + a * L * fx + b * W * rx, cy[0] + a * L * fy + b * W * ry)
                    for a, b in ((1, 1), (1, -1), (-1, -1), (-1, 1))
                ]
                car = Polygon(
                    corners,
                    closed=True,
                    facecolor=color if alive else "white",
                    edgecolor="black",
                    lw=0.8,
                    zorder=6,
                )
                ax.add_patch(car)
                self._dynamic.append(car)
            else:
                (dot,) = ax.plot(
                    cx,
                    cy,
                    "o",
                    ms=9,
                    mfc=color if alive else "white",
                    mec="black",
                    mew=1.0,
                    zorder=6,
                )
                self._dynamic.append(dot)
            offset = 8 if zoom else 7
            label = ax.annotate(
                frame["names"][i],
                (cx[0], cy[0]),
                xytext=(offset, offset),
                textcoords="offset points",
                fontsize=11 if zoom else 10,
                weight="bold",
                color=color,
                zorder=7,
            )
            self._dynamic.append(label)
        if zoom:
            xs, ys = self._world(np.array(where["s"]), np.array(where["y"]))
            half = float(np.clip(0.6 * max(np.ptp(xs), np.ptp(ys)) + 25.0, 35.0, 250.0))
            mx, my = float(np.mean(xs)), float(np.mean(ys))
            r = self._zoom_aspect
            ax.set_xlim(mx - r * half, mx + r * half)
            ax.set_ylim(my - half, my + half)
            ax.set_title(
                "around the cars (wake shaded by its drag reduction)", fontsize=10, loc="left"
            )
            from matplotlib.patches import Rectangle

            box = Rectangle(
                (mx - half * 1.6, my - half),
                3.2 * half,
                2 * half,
                fill=False,
                edgecolor="black",
                lw=0.8,
                ls="--",
                zorder=8,
            )
            self.ax_map.add_patch(box)
            self._dynamic.append(box)

    def _draw_panel(self, frame: dict[str, Any], where: dict[str, Any]) -> None:
        ax = self.ax_panel
        cars = frame["cars"]
        m = self.model
        lap = min(frame["lap"] + 1, frame["laps"])
        title = self.fig.suptitle(
            f"{self.track.name}   lap {lap}/{frame['laps']}   s = {frame['s']:.1f} m of "
            f"{m.length:.0f} m   t = {where['T']:.2f} s",
            x=0.01,
            ha="left",
            fontsize=13,
            weight="bold",
        )
        self._dynamic.append(title)
        leader_t = (
            min(c.t for c, a in zip(cars, frame["active"], strict=True) if a)
            if any(frame["active"])
            else min(c.t for c in cars)
        )
        heads = ("car", "speed", "gap", "wake Cx/Cz", "battery", "fuel left", "K2ES left")
        xs = (0.00, 0.07, 0.20, 0.32, 0.50, 0.68, 0.86)
        n = len(cars)
        row_h = min(0.8 / max(n, 1), 0.2)
        top = 0.92
        for x, text in zip(xs, heads, strict=True):
            self._dynamic.append(
                ax.text(x, top, text, fontsize=10, color="#444444", weight="bold", va="center")
            )
        colors = car_colors(frame["names"])
        for i, c in enumerate(cars):
            p = m.cars[i]
            y = top - (i + 1) * row_h
            color = colors[frame["names"][i]]
            status = "" if frame["active"][i] else " (out)"
            cx, cz = frame["wake"][i]
            texts = (
                (xs[0], f"{frame['names'][i]}{status}", color),
                (xs[1], f"{c.v * 3.6:5.0f} km/h", "black"),
                (xs[2], "leader" if c.t - leader_t < 1e-9 else f"+{c.t - leader_t:.3f} s", "black"),
                (xs[3], f"{cx:.2f} / {cz:.2f}", "black"),
            )
            for x, text, col in texts:
                self._dynamic.append(
                    ax.text(
                        x,
                        y,
                        text,
                        fontsize=10,
                        color=col,
                        va="center",
                        weight="bold" if x == xs[0] else "normal",
                    )
                )
            bars = (
                (
                    xs[4],
                    c.E_b / p.E_b_max,
                    frame["E_b_target"][i] / p.E_b_max,
                    f"{c.E_b / 1e6:.2f} MJ",
                ),
                (
                    xs[5],
                    (p.E_f_max - c.E_f) / p.E_f_max,
                    None,
                    f"{(p.E_f_max - c.E_f) / 1e6:.1f} MJ",
                ),
                (
                    xs[6],
                    (p.E_K2ES_max - c.E_K2ES) / p.E_K2ES_scale,
                    None,
                    f"{(p.E_K2ES_max - c.E_K2ES) / 1e6:.2f} MJ",
                ),
            )
            for x, frac, mark, text in bars:
                width = 0.14
                frac = float(np.clip(frac, 0.0, 1.0))
                back = ax.barh(y, width, left=x, height=row_h * 0.55, color="#e6e6e6")
                fill = ax.barh(
                    y, width * frac, left=x, height=row_h * 0.55, color=color, alpha=0.75
                )
                label = ax.text(x + 0.004, y, text, fontsize=8.5, va="center", color="black")
                self._dynamic += [back, fill, label]
                if mark is not None:
                    (tick,) = ax.plot(
                        [x + width * mark] * 2,
                        [y - row_h * 0.35, y + row_h * 0.35],
                        color="black",
                        lw=1.5,
                    )
                    self._dynamic.append(tick)
        lines = []
        for i, c in enumerate(cars):
            cx, cz = frame["wake"][i]
            if frame["active"][i] and (cx > 0.005 or cz > 0.005):
                lines.append(
                    f"{frame['names'][i]}: {c.t - leader_t:.3f} s behind the leader, in a wake: "
                    f"drag -{100 * cx:.0f} %, downforce -{100 * cz:.0f} %"
                )
        laps = [
            f"{frame['names'][i]} " + ", ".join(f"{t:.3f} s" for t in lt)
            for i, lt in enumerate(frame["lap_times"])
            if lt
        ]
        if laps:
            lines.append("lap times: " + "; ".join(laps))
        lines.append("bars: energy left this lap (battery: the tick is its target at the line)")
        for j, text in enumerate(lines[-3:]):
            y = 0.2 - 0.085 * j
            self._dynamic.append(ax.text(0.0, y, text, fontsize=9.5, color="#333333"))
