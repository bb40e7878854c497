"""Run a sweep's cases over local processes, resumable, with progress and an ETA.

Output folder::

    OUT/sweep.json       the sweep's cases (written atomically at the start)
    OUT/results.jsonl    one record per finished case, appended as each case finishes
    OUT/cases/*.npz      the solutions (each written atomically by its case)

A record is appended only after its solution files are complete, and each append is one
whole line (:func:`f1_marl.fileio.append_jsonl`), so an interrupt at any moment leaves
finished cases and nothing half-written; a rerun of the same command skips the cases
that have a record (their fingerprint must match: a changed case is refused, not mixed)
and runs the rest. Failed and non-converged cases are records too (``--retry-failed``
runs them again). Each worker process keeps a :class:`~f1_marl.sweep.cache.SolverCache`,
and cases are handed out grouped by problem structure so that builds are reused.
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import queue
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from f1_marl.benchmarking import InterruptWatch
from f1_marl.errors import SweepSpecError
from f1_marl.fileio import (
    append_jsonl,
    atomic_write_text,
    check_writable_dir,
    dumps_strict,
    folder_lock,
    read_json,
    read_jsonl,
)
from f1_marl.sweep.cache import SolverCache, structure_key
from f1_marl.sweep.execute import case_record_ok, run_case
from f1_marl.sweep.spec import Case, SweepSpec

Progress = Callable[[str], None]
Executor = Callable[[list[Case], Path, Path, "_Progress", bool], None]
RESULTS_FILE = "results.jsonl"
SWEEP_FILE = "sweep.json"


def check_same_sweep(spec: SweepSpec, out_dir: Path, previous: dict[str, dict[str, Any]]) -> None:
    """Refuse (SweepSpecError naming both sweeps and the folder) an output folder that
    holds another sweep: its ``sweep.json`` names another sweep, or its records hold
    cases this sweep does not have. A folder's records are one sweep's, never mixed."""
    path = out_dir / SWEEP_FILE
    if path.is_file():
        held = read_json(path, SweepSpecError)
        name = held.get("name") if isinstance(held, dict) else None
        if name != spec.name:
            raise SweepSpecError(
                f"{out_dir}: holds the results of sweep {name!r} ({held.get('source')}), not "
                f"of sweep {spec.name!r} ({spec.source}); use another --out folder"
            )
    names = {c.name for c in spec.cases}
    foreign = sorted(n for n in previous if n not in names)
    if foreign:
        raise SweepSpecError(
            f"{out_dir}: {RESULTS_FILE} holds {len(foreign)} case(s) that sweep {spec.name!r} "
            f"({spec.source}) does not have ({', '.join(foreign[:5])}"
            f"{', ...' if len(foreign) > 5 else ''}); use another --out folder"
        )


def finished_records(out_dir: str | Path) -> dict[str, dict[str, Any]]:
    """The records of ``out_dir/results.jsonl`` by case name (a torn last line, the trace
    of a killed run, is removed with a warning)."""
    return {r["case"]: r for r in read_jsonl(Path(out_dir) / RESULTS_FILE, repair=True)}


def _remove_stale_temporaries(folder: Path) -> None:
    """Temporary files of atomic writes whose process was killed (SIGKILL leaves them)."""
    if folder.is_dir():
        for tmp in folder.glob(".*.tmp*"):
            tmp.unlink(missing_ok=True)


def _structure_of(case: Case) -> str:
    """What a case's game NLP build depends on (cases with the same share a build)."""
    leaders = (case.leader or "",) if case.game == "stackelberg" else ()
    return case.game + structure_key(case.build_scenario(), leaders, "")


def _structure_order(cases: list[Case]) -> list[Case]:
    """Cases grouped by problem structure (stable), so a worker reuses its builds."""
    return sorted(cases, key=_structure_of)


class _Progress:
    """Counts and the ETA line of a sweep."""

    def __init__(self, total: int, todo: int, jobs: int, say: Progress | None) -> None:
        self.total, self.todo, self.jobs, self.say = total, todo, jobs, say
        self.t0 = time.perf_counter()
        self.done = self.failed = 0
        self.running: dict[str, float] = {}
        self.walls: list[float] = []
        self.reused_s = 0.0

    def started(self, name: str) -> None:
        self.running[name] = time.perf_counter()

    def finished(self, record: dict[str, Any]) -> None:
        self.walls.append(time.perf_counter() - self.running.pop(record["case"], self.t0))
        self.reused_s += record.get("build_reused_s") or 0.0
        if case_record_ok(record):
            self.done += 1
        else:
            self.failed += 1
        if self.say:
            laps = record.get("lap_time_s") or {}
            lap_text = ", ".join(f"{c} {t:.3f} s" for c, t in laps.items())
            self.say(
                f"case {record['case']}: {record['status']} ({lap_text or record.get('error')}) "
                f"in {self.walls[-1]:.1f} s; {self.line()}"
            )

    def line(self) -> str:
        left = self.todo - self.done - self.failed
        eta = ""
        if self.walls and left:
            per = sum(self.walls) / len(self.walls)
            eta = f", ETA {per * left / min(self.jobs, left) / 60:.1f} min"
        return (
            f"{self.done + self.failed}/{self.todo} finished ({self.failed} failed), "
            f"{len(self.running)} running, {left} left{eta}"
        )


def _run_inline(cases: list[Case], out_dir: Path, results: Path, bar: _Progress,
                verbose: Progress | None, reuse: bool, cont: _Continuation | None = None) -> None:
    cache = SolverCache() if reuse else None
    queue_ = list(cases)
    with InterruptWatch() as watch:
        while queue_:
            case = queue_.pop(0)
            bar.started(case.name)
            record = run_case(case, out_dir, cache=cache, progress=verbose)
            watch.raise_if_requested()  # a solve that swallowed Ctrl-C is no result
            append_jsonl(results, record)
            bar.finished(record)
            if cont is not None:
                ready = cont.follow(record)
                queue_ += ready
                bar.todo += len(ready)


def _worker(wid: int, tasks: mp.Queue, events: mp.Queue, out_dir: str, verbose: bool,
            reuse: bool) -> None:
    """Worker ``wid``: run the cases its queue ``tasks`` hands it until the sentinel,
    keeping one cache; events ``(kind, wid, payload)`` go to the parent."""
    cache = SolverCache() if reuse else None
    try:
        while (item := tasks.get()) is not None:
            case = Case.from_dict(item)
            events.put(("start", wid, case.name))

            def say(text: str, name: str = case.name) -> None:
                print(f"  [{name}] {text}", flush=True)

            with InterruptWatch() as watch:
                record = run_case(case, out_dir, cache=cache, progress=say if verbose else None)
                watch.raise_if_requested()  # a solve that swallowed Ctrl-C is no result
            events.put(("done", wid, record))
    except KeyboardInterrupt:
        return


def _run_parallel(cases: list[Case], out_dir: Path, results: Path, bar: _Progress,
                  jobs: int, verbose: bool, reuse: bool, cont: _Continuation | None = None) -> None:
    """Hand the cases out to ``jobs`` worker processes, one at a time, each worker
    preferring a case of the structure it built last (so that its cache hits). With a
    continuation ``cont``, each finished record may make more cases ready (they join
    the queue), and a worker with nothing to do takes a spare case, or waits while
    others run, since their cases may make some ready."""
    ctx = mp.get_context("spawn")  # no fork of a process holding CasADi/IPOPT state
    events = ctx.Queue()
    pending = list(cases)
    keys = {c.name: _structure_of(c) for c in cases}
    workers: dict[int, tuple[Any, Any]] = {}  # wid -> (process, its task queue)
    last_key: dict[int, str] = {}
    running: dict[int, str] = {}  # wid -> case name
    idle: list[int] = []  # workers waiting for a case that a running one may make ready

    left = {c.name for c in cases}

    def add(ready: list[Case]) -> None:
        for case in ready:
            keys[case.name] = _structure_of(case)
            left.add(case.name)
        pending.extend(ready)
        bar.todo += len(ready)

    def dispatch(wid: int) -> None:
        if not pending and cont is not None and (spare := cont.spare()) is not None:
            add([spare])
        if not pending:
            if cont is not None and running:
                idle.append(wid)
            else:
                workers[wid][1].put(None)
            return
        same = [c for c in pending if keys[c.name] == last_key.get(wid)]
        if not same:  # a structure no other worker has built, when there is one
            built = set(last_key.values())
            same = [c for c in pending if keys[c.name] not in built]
        case = same[0] if same else pending[0]
        pending.remove(case)
        last_key[wid] = keys[case.name]
        running[wid] = case.name
        workers[wid][1].put(case.to_dict())

    def start_worker() -> None:
        wid = max(workers, default=-1) + 1
        tasks = ctx.Queue()
        proc = ctx.Process(target=_worker, daemon=True,
                           args=(wid, tasks, events, str(out_dir), verbose, reuse))
        proc.start()
        workers[wid] = (proc, tasks)
        dispatch(wid)

    for _ in range(jobs if cont is not None else min(jobs, len(cases))):
        start_worker()
    try:
        while left:
            try:
                kind, wid, payload = events.get(timeout=1.0)
            except queue.Empty:
                for dead in [w for w, (p, _) in workers.items() if p.exitcode not in (None, 0)]:
                    proc, _ = workers.pop(dead)
                    if dead in idle:
                        idle.remove(dead)
                    name = running.pop(dead, None)
                    if name is not None:  # the case that killed its worker is a failed case
                        left.discard(name)
                        record = {"case": name, "status": "worker_died", "converged": False,
                                  "verified": False, "lap_time_s": None,
                                  "error": f"worker process died (exit code {proc.exitcode})"}
                        append_jsonl(results, record)
                        bar.finished(record)
                    if pending:
                        start_worker()
                if left and not any(p.is_alive() for p, _ in workers.values()):
                    if workers and all(p.exitcode == 0 for p, _ in workers.values()):
                        # a worker leaves with exit code 0 only at the sentinel or on
                        # Ctrl-C; with cases left, Ctrl-C reached the workers and not
                        # this process (started in the background, SIGINT ignored)
                        raise KeyboardInterrupt
                    raise RuntimeError(f"every worker process exited with {len(left)} cases left")
                continue
            if kind == "start":
                bar.started(payload)
            else:
                running.pop(wid, None)
                left.discard(payload["case"])
                append_jsonl(results, payload)
                bar.finished(payload)
                add(cont.follow(payload) if cont is not None else [])
                dispatch(wid)
                while idle and (pending or not running):
                    dispatch(idle.pop(0))
    finally:
        for proc, _ in workers.values():
            if proc.is_alive():
                proc.terminate()
        for proc, _ in workers.values():
            proc.join(timeout=10)


def run_sweep(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    jobs: int | None = None,
    retry_failed: bool = False,
    progress: Progress | None = print,
    verbose: bool = False,
    executor: Executor | None = None,
    reuse_builds: bool = True,
) -> dict[str, Any]:
    """Run every case of ``spec`` not yet finished in ``out_dir`` over ``jobs`` processes
    (default: the core count; 1 runs in this process). Returns the summary: ``cases``,
    ``done`` and ``failed`` (this run), ``skipped`` (finished before), ``results`` (the
    JSON-lines file), ``build_reused_s`` (build time the cache did not spend).
    ``reuse_builds=False`` builds every case's solvers afresh (for measurements).
    KeyboardInterrupt propagates after the workers are stopped.
    ``executor(cases, out_dir, results, bar, verbose)`` runs the cases elsewhere (another
    engine, e.g. :mod:`f1_marl.distributed.sweep`); it calls ``bar.started(name)`` and,
    after appending each record to ``results``, ``bar.finished(record)``.
    A folder holding another sweep is refused (:func:`check_same_sweep`); one sweep per
    folder at a time (its lock, :func:`f1_marl.fileio.folder_lock`)."""
    out_dir = check_writable_dir(out_dir)
    with folder_lock(out_dir, f"f1-marl sweep {spec.name}"):
        return _run_sweep(spec, out_dir, jobs, retry_failed, progress, verbose, executor,
                          reuse_builds)


def _run_sweep(
    spec: SweepSpec,
    out_dir: Path,
    jobs: int | None,
    retry_failed: bool,
    progress: Progress | None,
    verbose: bool,
    executor: Executor | None,
    reuse_builds: bool,
) -> dict[str, Any]:
    """:func:`run_sweep` with the folder's lock held."""
    jobs = max(1, jobs or os.cpu_count() or 1)
    results = out_dir / RESULTS_FILE
    previous = finished_records(out_dir)
    check_same_sweep(spec, out_dir, previous)
    _remove_stale_temporaries(out_dir / "cases")
    todo = []
    for case in spec.cases:
        old = previous.get(case.name)
        if old is None or (retry_failed and not case_record_ok(old)):
            todo.append(case)
        elif old.get("fingerprint") != case.fingerprint():
            raise SweepSpecError(
                f"{out_dir}: case {case.name!r} was run from a different definition "
                f"(fingerprint {old.get('fingerprint')} != {case.fingerprint()}); use a new "
                f"--out folder or remove {results}"
            )
    atomic_write_text(
        out_dir / SWEEP_FILE,
        dumps_strict({"name": spec.name, "source": spec.source,
                      "cases": [c.to_dict() for c in spec.cases]}, indent=1),
    )
    skipped = len(spec.cases) - len(todo)
    bar = _Progress(len(spec.cases), len(todo), min(jobs, max(1, len(todo))), progress)
    if progress:
        progress(f"sweep {spec.name!r}: {len(spec.cases)} cases, {skipped} finished before, "
                 f"{len(todo)} to run on {bar.jobs} process(es); results in {results}")
    t0 = time.perf_counter()
    say = progress if verbose else None

    def run(cases: list[Case], bar: _Progress, cont: _Continuation | None = None) -> None:
        ordered = _structure_order(cases)
        if executor is not None:  # another engine: what follows runs in waves
            while ordered:
                executor(ordered, out_dir, results, bar, verbose)
                if cont is None:
                    return
                records = finished_records(out_dir)
                ordered = [c for case in ordered if case.name in records
                           for c in cont.follow(records[case.name])]
                bar.todo += len(ordered)
        elif bar.jobs == 1:
            _run_inline(ordered, out_dir, results, bar, say, reuse_builds, cont)
        else:
            _run_parallel(ordered, out_dir, results, bar, bar.jobs, verbose, reuse_builds,
                          cont)

    tried: set[tuple[str, str]] = set()
    if spec.neighbours_first:  # continuation: the seeds first, each case after its parent
        cont = _Continuation(spec, todo, finished_records(out_dir), tried)
        bar = _Progress(len(spec.cases), len(cont.first), jobs, progress)
        if progress:
            progress(f"continuation: {len(cont.first)} case(s) to start with (the seeds from "
                     "the solo laps), the others each from its verified parent")
        run(cont.first, bar, cont)
    else:
        run(todo, bar)
    reused = bar.reused_s
    reused += _neighbour_passes(spec, out_dir, [c.name for c in todo], jobs, progress, run,
                                spec.neighbours_first, tried)
    records = finished_records(out_dir)
    ok = [n for n in (c.name for c in todo) if n in records and case_record_ok(records[n])]
    return {
        "sweep": spec.name,
        "cases": len(spec.cases),
        "done": len(ok),
        "failed": len(todo) - len(ok),
        "skipped": skipped,
        "results": str(results),
        "wall_s": time.perf_counter() - t0,
        "build_reused_s": reused,
        "solved_from_neighbours": sum(1 for n in ok if records[n].get("start_case")),
    }


def _neighbour_passes(
    spec: SweepSpec,
    out_dir: Path,
    ran: list[str],
    jobs: int,
    progress: Progress | None,
    run: Callable[[list[Case], _Progress], None],
    continuation: bool = False,
    tried: set[tuple[str, str]] | None = None,
) -> float:
    """Rounds of neighbour starts (the module docstring of :mod:`f1_marl.sweep.spec`):
    each failed case of ``ran`` whose case has ``neighbour_starts`` (with
    ``continuation``, also each one not run yet) runs from the first verified neighbour
    it has not tried (one per round), until no such case has a verified neighbour left
    to try; with ``continuation`` the cases of ``ran`` still not run then run from the
    solo laps, and the rounds go on. ``tried``: the (case, neighbour) pairs run before
    (the continuation's). Returns the build time the rounds reused [s]."""
    by_name = {c.name: c for c in spec.cases}
    tried = set() if tried is None else tried
    reused = 0.0
    while True:
        records = finished_records(out_dir)
        retry = []
        for name in ran:
            case, record = by_name[name], records.get(name)
            if not case.neighbour_starts or (record is not None and case_record_ok(record)):
                continue
            if record is None and not continuation:
                continue
            for near in spec.neighbours.get(name, ()):
                got = records.get(near)
                if (name, near) in tried or got is None or not case_record_ok(got):
                    continue
                if not got.get("solution"):
                    continue
                tried.add((name, near))
                retry.append(dataclasses.replace(
                    case, start_from=got["solution"], start_case=near
                ))
                break
        if retry:
            if progress:
                pairs = ", ".join(f"{c.name} <- {c.start_case}" for c in retry)
                progress(f"neighbour starts: {len(retry)} case(s) run from a verified "
                         f"neighbour: {pairs}")
        elif continuation and (unreached := [by_name[n] for n in ran if n not in records]):
            retry = unreached
            if progress:
                progress(f"continuation: {len(retry)} case(s) that no verified neighbour "
                         "reaches run from the solo laps")
        else:
            return reused
        bar = _Progress(len(spec.cases), len(retry), min(jobs, len(retry)), progress)
        run(retry, bar)
        reused += bar.reused_s


class _Continuation:
    """The order of a continuation sweep: :attr:`first` (the seeds to run, the cases
    without neighbour starts, and the children of parents verified in an earlier run),
    :meth:`follow` (the children a verified case makes ready, from its solution) and
    :meth:`spare` (for a process that would wait: a waiting case with another verified
    neighbour). Each (case, neighbour) pair run goes into ``tried``."""

    def __init__(self, spec: SweepSpec, todo: list[Case], records: dict[str, dict[str, Any]],
                 tried: set[tuple[str, str]]) -> None:
        self.spec, self.tried = spec, tried
        parents = spec.continuation_parents()
        self.children: dict[str, list[str]] = {}
        for child, parent in parents.items():
            self.children.setdefault(parent, []).append(child)
        self.waiting = {c.name: c for c in todo if c.neighbour_starts and c.name in parents}
        self.verified: dict[str, str] = {}  # case -> its solution, verified so far
        names = {c.name for c in todo}
        self.first = [c for c in todo if c.name not in self.waiting]
        for name, record in records.items():
            if name not in names:
                self.first += self.follow(record)

    def _start(self, name: str, near: str) -> Case:
        self.tried.add((name, near))
        return dataclasses.replace(self.waiting.pop(name), start_from=self.verified[near],
                                   start_case=near)

    def follow(self, record: dict[str, Any]) -> list[Case]:
        """The cases ready once ``record``'s case has finished: its children, if it is
        verified."""
        if not case_record_ok(record) or not record.get("solution"):
            return []
        self.verified[record["case"]] = record["solution"]
        return [self._start(name, record["case"])
                for name in self.children.get(record["case"], ()) if name in self.waiting]

    def spare(self) -> Case | None:
        """A waiting case (in case order) with a verified neighbour other than its
        parent, from that neighbour (the first in grid order), or None: work for a
        process that would otherwise wait while its parent's chain is still solving
        (the start it takes then depends on which neighbour was verified first; its
        record names it)."""
        for case in self.spec.cases:
            if case.name in self.waiting:
                for near in self.spec.neighbours.get(case.name, ()):
                    if near in self.verified:
                        return self._start(case.name, near)
        return None
