"""Best responses' independent starts solved in parallel processes.

The starts of one best response (:meth:`ResponseSolvers.respond`), and those of several
cars' independent responses (:meth:`ResponseSolvers.respond_each`, a verification), are
independent NLP solves of compiled problems: they run in ``jobs`` forked processes, which
inherit the compiled solvers and solo laps (built in the parent first, so no process
builds anything), and the parent picks the best exactly as the serial loop does (the
first start wins a tie; the restarts follow, from the best, one after another). The
result is the serial one, bit for bit: each solve is deterministic and gets the same
start point. Where no process can be forked the serial loop runs.

:func:`run_beside` runs a whole computation (a game's start point, with its own pool)
in one forked child while this process does independent work (the game NLP's build),
and takes its result back: the same result as run here, since the child starts from
this process's state.
"""

from __future__ import annotations

import multiprocessing
import pickle
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, TypeVar

from f1_marl.games.start_kinds import Attempt, parse_start
from f1_marl.ocp.solution import CarSolution
from f1_marl.ocp.solver import NlpResult

if TYPE_CHECKING:
    from f1_marl.games.response import ResponseSolvers

#: What the forked workers read: (solvers, current, per_car), set just before the fork.
_TASK: tuple | None = None


def _solve_one(run: tuple[str, str]) -> tuple[CarSolution | None, NlpResult | None, list[Attempt]]:
    solvers, current, per_car = _TASK
    car, start = run
    laps = current[car] if per_car else current
    return solvers.respond_here(car, laps, [start], 0, 0.0)  # one start: no fallback here


def _pooled(
    solvers: ResponseSolvers,
    current: dict,
    runs: list[tuple[str, str]],
    jobs: int,
    per_car: bool = False,
) -> list[tuple[CarSolution | None, NlpResult | None, list[Attempt]]]:
    """:meth:`ResponseSolvers.respond_here` of each (car, start) of ``runs`` in a pool
    of ``jobs`` forked processes, in order; against ``current`` (or, ``per_car``,
    against ``current[car]``)."""
    global _TASK
    _TASK = (solvers, current, per_car)
    try:
        context = multiprocessing.get_context("fork")
        with context.Pool(min(jobs, len(runs))) as pool:
            return pool.map(_solve_one, runs, chunksize=1)
    finally:
        _TASK = None


def fork_available() -> bool:
    """Whether worker processes can be forked here (they inherit the compiled solvers):
    a platform with ``fork``, and not inside a daemonic worker (e.g. a sweep's case
    pool), which may not have children."""
    return (
        "fork" in multiprocessing.get_all_start_methods()
        and not multiprocessing.current_process().daemon
    )


def respond_each_in_parallel(
    solvers: ResponseSolvers,
    cars: Sequence[str],
    current: dict[str, CarSolution],
    starts: Sequence[str],
    restarts: int,
    tol: float,
    jobs: int,
) -> dict[str, tuple[CarSolution | None, NlpResult | None, list[Attempt]]]:
    """The best responses of each of ``cars`` to the others of ``current`` (independent
    of one another, as in a verification), every start of every car in one pool of
    ``jobs`` processes; per car the result of :meth:`ResponseSolvers.respond_here`
    (then the cars' restarts, each round of them in one pool too)."""
    runs: list[tuple[str, str]] = []
    for car in cars:
        solver = solvers.solver(car)  # built here, inherited by the workers
        if any(parse_start(kind)[0] in ("solo", "noisy_solo") for kind in starts):
            solvers.solo(car)
        mine = list(starts)
        if "multipliers" in mine and "primal" in mine:
            if solver.start_from(current[car]).lam_x is None:
                mine.remove("multipliers")  # no multipliers of this layout: primal covers it
        runs += [(car, kind) for kind in mine]
    results = _pooled(solvers, current, runs, jobs)
    best: dict[str, tuple[CarSolution, NlpResult] | None] = {}
    attempts: dict[str, list[Attempt]] = {}
    for car in cars:
        best[car], attempts[car] = None, []
        for (who, _), (sol, res, tried) in zip(runs, results, strict=True):
            if who != car:
                continue
            attempts[car] += tried
            if sol is not None and (best[car] is None or sol.lap_time < best[car][0].lap_time):
                best[car] = (sol, res)
    # The restarts: every car's next one in one pool (each from that car's best so far,
    # the others as in ``current``), as long as it improves by more than ``tol``.
    restarting = [car for car in cars if best[car] is not None]
    for i in range(restarts):
        if not restarting:
            break
        before = {car: best[car][0].lap_time for car in restarting}
        again = [(car, "primal") for car in restarting]
        moved = {car: {**current, car: best[car][0]} for car in restarting}
        if len(again) > 1:
            redone = _pooled(solvers, moved, again, jobs, per_car=True)
        else:
            redone = [solvers.respond_here(again[0][0], moved[again[0][0]], ["primal"], 0, 0.0)]
        for car, (sol, res, tried) in zip(restarting, redone, strict=True):
            attempts[car] += [replace(a, start=f"restart {i + 1}") for a in tried]
            if sol is not None and sol.lap_time < best[car][0].lap_time:
                best[car] = (sol, res)
        restarting = [car for car in restarting if before[car] - best[car][0].lap_time > tol]
    out = {}
    for car in cars:
        out[car] = (None, None, attempts[car]) if best[car] is None else (
            best[car][0], best[car][1], attempts[car])
    return out


T = TypeVar("T")


def _child(task: Callable[[], object], sender) -> None:
    try:
        outcome = ("ok", task())
    except BaseException as exc:  # noqa: BLE001 - every failure goes back to the parent
        outcome = ("error", exc)
    try:
        sender.send_bytes(pickle.dumps(outcome))
    except Exception:  # an exception that does not pickle: its text instead
        kind, value = outcome
        sender.send_bytes(pickle.dumps(("error", RuntimeError(f"{kind}: {value!r}"))))
    finally:
        sender.close()


def run_beside(task: Callable[[], T], here: Callable[[], None]) -> T:
    """``task()`` in a forked child process while ``here()`` runs in this one; returns
    what ``task`` returned (its exception raised here, if it raised). The child may fork
    its own pool (:func:`respond_each_in_parallel`): it is not a daemon. Where no
    process can be forked, ``here()`` then ``task()`` run in this process. For work
    that the next step needs from both, and that a core would otherwise wait through:
    a game's start point (best responses, whose pool idles between the cars and in
    the responses' serial parts) beside the game NLP's build (20 s on Catalunya,
    single-threaded). Ctrl-C stops both (the child is ended if still running). What the
    child writes to stdout or stderr (progress lines) appears as usual; what it changes
    in memory (a progress callback that collects lines in a list) stays in the child."""
    if not fork_available():
        here()
        return task()
    context = multiprocessing.get_context("fork")
    receiver, sender = context.Pipe(duplex=False)
    child = context.Process(target=_child, args=(task, sender), daemon=False)
    child.start()
    sender.close()
    received = False
    try:
        here()
        try:
            kind, value = pickle.loads(receiver.recv_bytes())
        except EOFError:
            child.join()
            raise RuntimeError(
                "the child process of run_beside ended without a result "
                f"(exit code {child.exitcode})"
            ) from None
        received = True
    finally:
        receiver.close()
        if not received and child.is_alive():
            child.terminate()
        child.join()
    if kind == "error":
        raise value
    return value
