"""Mesh continuation: a KKT game's start point from the same game solved on a coarser
mesh (``GameOptions.coarse_mesh_n``).

Why (Monza, B 0.1 s behind, issue 11; docs/games.md): on the track's full mesh the start
from the solo laps puts the cars in a structure (who passes whom where) from which the
repairs alternate between the cars without reaching a fixed point, while at N = 250
the same game is solved and verified in minutes. The coarse equilibrium, moved onto the
fine mesh and answered there by best responses (warm starts from it), starts the fine
KKT solve in the coarse solution's structure: the fine solve then only has to move the
equilibrium by what the finer mesh changes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from f1_marl.errors import SolverError
from f1_marl.games.kkt_start import start_from_laps
from f1_marl.games.options import GameOptions
from f1_marl.games.response import Progress, ResponseSolvers
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.scenario import Scenario


def resampled(car: CarSolution, s_from: np.ndarray, s_to: np.ndarray) -> CarSolution:
    """``car``'s trajectory moved from mesh nodes ``s_from`` to ``s_to`` [m] (the same
    track): the states linearly interpolated at the nodes, the controls, the force split
    and the wake at the interval midpoints; without solver vectors (a start point
    only: the dynamics hold on the new mesh only up to the interpolation error)."""
    s_from = np.asarray(s_from, dtype=float)
    s_to = np.asarray(s_to, dtype=float)
    if car.states.shape[1] != s_from.size:
        raise ValueError(
            f"car {car.name!r}: {car.states.shape[1]} nodes, but the mesh has {s_from.size}"
        )
    if abs(s_to[-1] - s_from[-1]) > 1e-6 * max(1.0, s_from[-1]):
        raise ValueError(
            f"car {car.name!r}: the meshes are of different laps ({s_from[-1]:.3f} m and "
            f"{s_to[-1]:.3f} m)"
        )
    mid_from = 0.5 * (s_from[1:] + s_from[:-1])
    mid_to = 0.5 * (s_to[1:] + s_to[:-1])

    def on(points: np.ndarray, at: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return np.vstack([np.interp(points, at, row) for row in np.atleast_2d(rows)])

    return replace(
        car,
        states=on(s_to, s_from, car.states),
        controls=on(mid_to, mid_from, car.controls),
        F_acc=on(mid_to, mid_from, car.F_acc)[0],
        c_x_int=on(mid_to, mid_from, car.c_x_int)[0],
        c_z_int=on(mid_to, mid_from, car.c_z_int)[0],
        w=None,
        lam_x=None,
        lam_g=None,
    )


def coarse_start(
    solve: Callable[..., Solution],
    kind: str,
    scenario: Scenario,
    options: GameOptions,
    solvers: ResponseSolvers,
    progress: Progress | None = None,
    **game_kwargs: Any,
) -> tuple[dict[str, CarSolution], dict]:
    """The start of the game ``kind`` (``nash``, ``stackelberg``) on ``scenario`` from
    the same game on the mesh of ``options.coarse_mesh_n`` nodes: solved by ``solve``
    (the game's own solver, ``solve(scenario, options=, progress=, raise_on_failure=,
    **game_kwargs)``) and verified there (with ``options``, less the continuation),
    moved onto ``scenario``'s mesh
    (:func:`resampled`), then ``options.start_sweeps`` sweeps of best responses on it
    (``solvers``, warm starts from the moved laps). Raises :class:`SolverError` when
    the coarse game is not a verified equilibrium (a start from it would carry its
    flaw). Returns the cars and a record (the coarse result, the sweeps)."""
    t0 = time.perf_counter()
    n_fine = scenario.mesh().n
    if options.coarse_mesh_n >= n_fine:
        raise ValueError(
            f"GameOptions: field 'coarse_mesh_n' ({options.coarse_mesh_n}) must be below the "
            f"scenario's mesh size N = {n_fine}"
        )
    coarse = scenario.replace(mesh_n=options.coarse_mesh_n)
    if progress:
        progress(f"mesh continuation: the {kind} game at N = {options.coarse_mesh_n} first")
    solution: Solution = solve(
        coarse,
        options=replace(options, coarse_mesh_n=None),
        progress=progress,
        raise_on_failure=False,
        **game_kwargs,
    )
    record = {
        "coarse_mesh_n": options.coarse_mesh_n,
        "coarse_status": solution.status,
        "coarse_verified": solution.meta.get("verified"),
        "coarse_lap_time_s": solution.lap_times(),
        "coarse_exploitability_s": solution.meta.get("exploitability_s"),
        "coarse_s": time.perf_counter() - t0,
    }
    usable = solution.converged and solution.meta.get("verified") is not False
    if not usable:
        raise SolverError(
            f"mesh continuation: the {kind} game at N = {options.coarse_mesh_n} is not a "
            f"verified equilibrium ({solution.status}); the fine solve has no start from it",
            solution.status,
            None,
            solution,
        )
    s_fine = scenario.mesh().s
    moved = {name: resampled(car, solution.s, s_fine) for name, car in solution.cars.items()}
    cars, sweeps = start_from_laps(scenario, moved, options, solvers)
    record.update(sweeps)
    return cars, record
