"""One sweep case, solved and written: a function of (case, output folder) only, so that
any engine (local processes here, a cluster later) can run it and get the same files.

:func:`run_case` solves the case's game through the games registry (as :func:`f1_marl.solve`),
saves its solution(s) atomically under ``OUT/cases/`` and returns the case's record (the
one JSON line of ``results.jsonl``): status, convergence, verification, lap times,
exploitability, energy use and timings. A case whose solver fails or does not converge
is a record with that status, not an exception; only an interrupt propagates.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from f1_marl.fileio import inside
from f1_marl.games.kkt_start import start_from_laps
from f1_marl.games.options import GameOptions
from f1_marl.games.response import ResponseSolvers
from f1_marl.games.runner import run_game
from f1_marl.games.strategy import replay_check
from f1_marl.games.verify import within_tolerance
from f1_marl.ocp.solution import Solution
from f1_marl.scenario import Scenario
from f1_marl.sweep.cache import SolverCache
from f1_marl.sweep.spec import Case

Progress = Callable[[str], None]
KKT_GAMES = ("nash", "stackelberg")
#: status of a verified game result whose replay in the environment does not match it
NOT_REPLAYABLE = "not_replayable"


def case_record_ok(record: dict[str, Any]) -> bool:
    """True when a case's record is a usable result: converged, verified where
    verification applies, and (where checked: a verified game) replayed consistently
    in the environment."""
    replay = record.get("replay") or {}
    return (
        bool(record.get("converged"))
        and record.get("verified") is not False
        and replay.get("consistent") is not False
    )


def _game_options(case: Case):
    options = GameOptions(verify=case.verify, exploit_tol=case.exploit_tol)
    if case.eps_schedule is not None:
        options = replace(options, eps_schedule=tuple(case.eps_schedule))
    for key in ("repairs", "repair_responses"):
        if getattr(case, key) is not None:
            options = replace(options, **{key: getattr(case, key)})
    return options


def _verified(solution, tol: float) -> bool | None:
    """Every car that must not gain (all cars; a Stackelberg game's followers) has an
    exploitability <= tol [s]; None when the solution was not verified."""
    exploit = solution.meta.get("exploitability_s")
    if exploit is None:
        return None
    must = solution.meta.get("followers") or list(exploit)
    return within_tolerance(exploit, must, tol)


def solution_figures(solution, tol: float) -> dict[str, Any]:
    """A case record's figures of one solution: status (``not_verified`` when a car
    that must not gain can gain more than ``tol`` [s]), convergence, lap times, finish
    gaps, energy use, exploitability and timings."""
    verified = _verified(solution, tol)
    status = solution.status
    if solution.converged and verified is False and status != "not_verified":
        status = "not_verified"
    stats = solution.stats
    first = next(iter(solution.cars.values()))
    out = {
        "status": status,
        "converged": bool(solution.converged),
        "verified": verified,
        "lap_time_s": solution.lap_times(),
        "t_finish_gap_s": {
            n: float(c.state("t")[-1] - first.state("t")[-1]) for n, c in solution.cars.items()
        },
        "energy_J": {n: c.energy_summary() for n, c in solution.cars.items()},
        "iterations": stats.get("iterations"),
        "solve_s": stats.get("solve_s"),
        "build_s": stats.get("build_s"),
        "total_s": stats.get("total_s"),
    }
    if "exploitability_s" in solution.meta:
        out["exploitability_s"] = solution.meta["exploitability_s"]
    out.update(replay_figures(solution, verified))
    return out


def replay_figures(solution, verified: bool | None) -> dict[str, Any]:
    """For a verified game: ``replay`` (:func:`f1_marl.games.strategy.replay_check`) and,
    when the replay does not reproduce the solution, ``status`` ``not_replayable``;
    nothing for other solutions. A reference strategy must replay as solved (the one
    model's test); an equilibrium solved only to IPOPT's acceptable level may not
    (Monza, N = 250)."""
    if not (verified and solution.converged and len(solution.cars) > 1):
        return {}

    replay = replay_check(solution)
    return {"replay": replay} if replay["consistent"] else {
        "replay": replay, "status": NOT_REPLAYABLE}


def neighbour_start(
    case: Case, scenario: Scenario, out_dir: Path, options, solvers, progress: Progress | None
) -> tuple[dict, dict]:
    """The KKT start of ``case`` from its verified neighbour's solution
    (``case.start_from``, relative to ``out_dir``), by
    :func:`f1_marl.games.strategy.start_from_laps`. Returns the cars and a record."""

    path = inside(out_dir, case.start_from)
    neighbour = Solution.load(path)
    if progress:
        progress(f"start from the neighbour {case.start_case} ({path.name})")
    try:
        cars, record = start_from_laps(scenario, neighbour.cars, options, solvers)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    return cars, {**record, "neighbour": case.start_case}


def _solve(case: Case, scenario: Scenario, cache: SolverCache | None, progress: Progress | None,
           out_dir: Path):
    """The case's game parts (:class:`f1_marl.games.runner.GamePart`: solution and
    file label) and extra record fields."""
    if case.game == "single":
        return run_game("single", scenario, car=case.car).parts, {}
    if case.game == "ibr":
        result = run_game("ibr", scenario, progress=progress, verify=case.verify, judge=False)
        return result.parts, {}
    options = _game_options(case)
    if case.game == "refined":
        result = run_game("refined", scenario, options=options, progress=progress)
        taxonomy = result.taxonomy()
        return result.parts, ({} if taxonomy is None else {"taxonomy": taxonomy})
    kwargs: dict[str, Any] = {"options": options, "progress": progress}
    leaders: tuple[str, ...] = ()
    if case.game == "stackelberg":
        kwargs["leader"] = scenario.car_or_first(case.leader)
        leaders = (kwargs["leader"],)
    extra: dict[str, Any] = {}
    if cache is not None:
        saved = cache.saved_build_s
        kwargs["game"] = cache.game_nlp(scenario, leaders, options.game_solver)
        # the solution's build_s counts the reused build; this says it was not spent
        extra["build_reused_s"] = cache.saved_build_s - saved
        kwargs["solvers"] = cache.response_solvers(
            scenario, options.car_solver, progress, options.jobs
        )
    start_record = None
    if case.start_from is not None:
        t0 = time.perf_counter()
        kwargs.setdefault(
            "solvers", ResponseSolvers(scenario, options.car_solver, progress, options.jobs)
        )
        kwargs["start"], start_record = neighbour_start(
            case, scenario, out_dir, options, kwargs["solvers"], progress
        )
        start_record["start_s"] = time.perf_counter() - t0
        extra["start_case"] = case.start_case
    parts = run_game(case.game, scenario, **kwargs).parts
    solution = parts[0].solution
    if start_record is not None:
        solution.meta["start"] = start_record
        solution.stats["start_s"] = start_record["start_s"]
        solution.stats["total_s"] = solution.stats.get("total_s", 0.0) + start_record["start_s"]
    return parts, extra


def run_case(
    case: Case,
    out_dir: str | Path,
    *,
    cache: SolverCache | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Solve ``case``, save its solution(s) as ``out_dir/cases/<name>[.part].npz``
    (atomically) and return its record. ``cache`` reuses game NLPs of the same
    structure across calls (see :mod:`f1_marl.sweep.cache`)."""
    t0 = time.perf_counter()
    folder = Path(out_dir) / "cases"
    folder.mkdir(parents=True, exist_ok=True)
    record: dict[str, Any] = {
        "case": case.name,
        "fingerprint": case.fingerprint(),
        "game": case.game,
        "leader": case.leader,
        "overrides": dict(case.overrides),
    }
    try:
        scenario = case.build_scenario()
        parts, extra = _solve(case, scenario, cache, progress, Path(out_dir))
    except Exception as exc:  # a failed case is a record; the sweep goes on
        where = traceback.extract_tb(exc.__traceback__)[-1]
        record.update(
            status=getattr(exc, "status", None) or "failed",
            converged=False,
            verified=False,
            lap_time_s=None,
            error=f"{type(exc).__name__}: {exc} (at {Path(where.filename).name}:{where.lineno})",
            wall_s=time.perf_counter() - t0,
        )
        return record
    saved = []
    for part in parts:
        solution = part.solution
        path = solution.save(inside(folder, f"{case.name}{part.label('.')}.npz"))
        saved.append({"part": part.name or case.game, "solution": str(path.relative_to(out_dir)),
                      **solution_figures(solution, case.exploit_tol)})
    record.update({k: v for k, v in saved[0].items() if k != "part"})
    if len(saved) > 1:
        record["games"] = saved
        record["converged"] = all(s["converged"] for s in saved)
        verified = [s["verified"] for s in saved if s["verified"] is not None]
        record["verified"] = all(verified) if verified else None
    record.update(extra)
    record["wall_s"] = time.perf_counter() - t0
    return record
