"""The learning-curve figure of a run, from its ``eval.csv``."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from f1_marl.colors import car_colors
from f1_marl.fileio import save_figure
from f1_marl.physics import STATE_NAMES


def read_eval_csv(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of an ``eval.csv`` as float arrays (empty cells NaN)."""
    with Path(path).open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    return {
        key: np.array([float(r[key]) if r[key] not in ("", "nan") else np.nan for r in rows])
        for key in rows[0]
    }


def plot_learning_curve(
    csv_path: str | Path, path: str | Path, *, reference_s: float | None = None
) -> Path:
    """Save the deterministic evaluations of a run against steps and wall time: the
    lead car's race time [s] (``reference_s`` drawn as a line, e.g. the solo optimum)
    and the share of races finished with no retirement. Returns ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = read_eval_csv(csv_path)
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharey="row")
    for col, (key, label) in enumerate((("steps", "env-steps"), ("wall_s", "wall time [s]"))):
        x = data.get(key, np.array([]))
        axes[0, col].plot(x, data.get("lead_time_s", x * np.nan), "o-")
        axes[1, col].plot(x, 100 * data.get("clean_rate", x * np.nan), "o-")
        if reference_s is not None:
            axes[0, col].axhline(reference_s, color="k", ls="--", lw=0.8, label="reference")
        axes[1, col].set_xlabel(label)
    axes[0, 0].set_ylabel("lead car race time [s]")
    axes[1, 0].set_ylabel("races finished clean [%]")
    for ax in axes.ravel():
        ax.grid(alpha=0.3)
    fig.suptitle(f"deterministic evaluation: {Path(csv_path).parent.name}")
    fig.tight_layout()
    path = save_figure(fig, path, dpi=90)
    plt.close(fig)
    return path


def time_loss(run_t: np.ndarray, run_nodes: np.ndarray, solution_t: np.ndarray) -> np.ndarray:
    """Time lost to a solution at each node the run reached [s]: (t_run(s) - t_run(0))
    - (t_sol(s) - t_sol(0))."""
    nodes = np.asarray(run_nodes, dtype=int)
    return (run_t - run_t[0]) - (solution_t[nodes] - solution_t[0])


def loss_by_segment(s: np.ndarray, loss: np.ndarray, segments: int = 10) -> list[dict]:
    """The lap cut into ``segments`` equal stretches of arc length: per stretch its
    start and end [m] and the time lost over it [s] (NaN where the run did not reach)."""
    edges = np.linspace(s[0], s[-1], segments + 1) if len(s) else np.zeros(1)
    out = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if s[-1] < b - 1e-9:
            lost = float("nan")
        else:
            lost = float(np.interp(b, s, loss) - np.interp(a, s, loss))
        out.append({"from_m": float(a), "to_m": float(b), "loss_s": lost})
    return out


def plot_against_solution(
    runs: dict, solution, mesh_s: np.ndarray, path: str | Path, *, label: str = "policy"
) -> dict[str, list[dict]]:
    """Save speed, lateral offset and time lost against ``solution`` along the lap for
    every car of ``runs`` (``{car: CarRun}`` from :func:`f1_marl.drivers.policy_eval.race_once`);
    returns each car's :func:`loss_by_segment`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    iv, iy, it = (STATE_NAMES.index(k) for k in ("v", "y", "t"))
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    segments = {}
    colors = car_colors(runs)
    for car, run in runs.items():
        color = colors[car]
        states = run.state_array()
        nodes = np.asarray(run.nodes, dtype=int)
        s = mesh_s[nodes]
        ref = solution.car(car).states
        axes[0].plot(mesh_s, ref[iv], color=color, ls="--", lw=0.9, label=f"{car} {solution.kind}")
        axes[0].plot(s, states[iv], color=color, lw=1.2, label=f"{car} {label}")
        axes[1].plot(mesh_s, ref[iy], color=color, ls="--", lw=0.9)
        axes[1].plot(s, states[iy], color=color, lw=1.2)
        loss = time_loss(states[it], nodes, ref[it])
        axes[2].plot(s, loss, color=color, lw=1.2, label=car)
        segments[car] = loss_by_segment(s, loss)
    axes[0].set_ylabel("speed [m/s]")
    axes[1].set_ylabel("lateral offset y [m]")
    axes[2].set_ylabel(f"time lost to {solution.kind} [s]")
    axes[2].set_xlabel("arc length s [m]")
    axes[0].legend(ncol=2, fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)
    return segments
