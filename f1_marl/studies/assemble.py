"""A case study assembled from a sweep's output folder: its results (JSON-ready data)
and its figure, for ``f1-marl study NAME --from DIR`` and scripts/case_studies.py."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from f1_marl.fileio import atomic_write_text, dumps_strict
from f1_marl.studies import figures, report
from f1_marl.studies.situations import find_situations

#: the studies by name, each made from the sweep of envs/studies/<sweep>.toml
STUDIES = ("trajectories", "games-compared", "energy-overtake")


def _trajectories(folder: Path, figure: Path, case: str | None) -> dict[str, Any]:
    data = report.trajectories_study(folder, case)
    good, _ = report.sweep_results(folder)
    solution = next(sol for rec, sol in good if rec["case"] == data["case"])
    figures.plot_trajectories(solution, find_situations(solution), figure)
    return data


def _games(folder: Path, figure: Path) -> dict[str, Any]:
    data = report.games_study(folder)
    good, _ = report.sweep_results(folder)
    titles = {("nash", None): "Nash", ("stackelberg", "A"): "Stackelberg, A leads",
              ("stackelberg", "B"): "Stackelberg, B leads"}
    panels: dict[str, list] = {title: [] for title in titles.values()}
    for record, sol in good:
        title = titles.get((record["game"], record.get("leader")))
        if title is None:
            continue
        t_gap, _ = sol.gap("B", "A")
        behind = t_gap[0] > 0
        panels[title].append(("B starts behind" if behind else "B starts ahead", sol.s, t_gap,
                              "-" if behind else "--"))
    figures.plot_gaps({k: v for k, v in panels.items() if v}, figure)
    return data


def _energy(folder: Path, figure: Path) -> dict[str, Any]:
    data = report.energy_study(folder)
    good, _ = report.sweep_results(folder)
    if good:
        figures.plot_overtakes(good[0][1].scenario.mesh().track, data["cases"], figure)
    return data


def build_study(
    name: str, folder: str | Path, json_out: str | Path, figure: str | Path,
    *, case: str | None = None,
) -> dict[str, Any]:
    """The study ``name`` (one of :data:`STUDIES`) from the sweep output ``folder``:
    its results written as JSON to ``json_out`` and its figure to ``figure`` (PNG);
    ``case`` picks the trajectories study's case (default: Nash, B behind). Only
    converged, verified cases are used; the others are listed under
    ``not_converged``. Returns the results."""
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; known: {STUDIES}")
    folder, json_out, figure = Path(folder), Path(json_out), Path(figure)
    if name == "trajectories":
        data = _trajectories(folder, figure, case)
    elif name == "games-compared":
        data = _games(folder, figure)
    else:
        data = _energy(folder, figure)
    json_out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(json_out, dumps_strict(data, indent=1) + "\n")
    return data
