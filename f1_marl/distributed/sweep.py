"""``f1-marl sweep SPEC --engine ray``: every case a Ray task, with the local runner's
output folder, records and resume (:func:`f1_marl.sweep.run_sweep` plans the run; this
module only executes the cases).

A task solves its case with :func:`f1_marl.sweep.run_case` into a private folder on its
node and returns the record with the bytes of its solution files; the driver alone
writes them into ``OUT/cases/`` (atomically) and then appends the record, as the local
runner does. So the workers need no shared file system, and a task lost with its node
(Ray retries it on another node, ``max_retries``) writes nothing: each case's files and
record are written once, by the driver, from the one result Ray returns. A case whose
retries are all lost is recorded as ``worker_died`` (``--retry-failed`` runs it again).
At most one task per cluster CPU is in flight (re-read as nodes come and go), in the
runner's structure order, so each worker process reuses its built game NLPs
(:class:`~f1_marl.sweep.cache.SolverCache`, one per worker process).
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from f1_marl.distributed.cluster import cluster_cpus, connected
from f1_marl.fileio import append_jsonl, atomic_write_bytes, inside
from f1_marl.sweep.cache import SolverCache
from f1_marl.sweep.execute import run_case
from f1_marl.sweep.runner import Progress, run_sweep
from f1_marl.sweep.spec import Case, SweepSpec

#: Times Ray runs a case again when its worker process or node dies.
MAX_RETRIES = 3
_WORKER_CACHE: SolverCache | None = None  # one per Ray worker process


def solve_case_files(
    case_data: dict[str, Any], start_bytes: bytes | None = None
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Run one case (``Case.to_dict()``) in a private folder; returns its record and
    its files ``{path relative to OUT: bytes}``. The body of the sweep's Ray task.
    ``start_bytes``: the file of the neighbour's solution a neighbour start reads
    (``case.start_from``), carried with the task (no shared file system)."""
    global _WORKER_CACHE
    if _WORKER_CACHE is None:
        _WORKER_CACHE = SolverCache()
    case = Case.from_dict(case_data)
    with tempfile.TemporaryDirectory(prefix="f1_marl-case-") as tmp:
        start = None
        if case.start_from is not None and start_bytes is not None:
            start = Path(tmp, case.start_from)
            start.parent.mkdir(parents=True, exist_ok=True)
            start.write_bytes(start_bytes)
        record = run_case(case, tmp, cache=_WORKER_CACHE)
        record["ray_node"] = _node_id()
        files = {
            str(p.relative_to(tmp)): p.read_bytes()
            for p in sorted(Path(tmp, "cases").glob("*"))
            if p.is_file() and not p.name.startswith(".") and p != start
        }
    return record, files


def _node_id() -> str | None:
    """The Ray node this task runs on (None outside Ray)."""
    try:
        import ray

        return ray.get_runtime_context().get_node_id()
    except Exception:  # not in a Ray worker
        return None


def _lost_record(case: Case, exc: BaseException, crashed: bool) -> dict[str, Any]:
    """The record of a case whose task gave no result: its worker or node was lost on
    every try (``crashed``), or the task raised past :func:`run_case`."""
    what = f"Ray task lost after {MAX_RETRIES} retries" if crashed else "Ray task failed"
    return {"case": case.name, "fingerprint": case.fingerprint(), "game": case.game,
            "status": "worker_died" if crashed else "failed", "converged": False,
            "verified": False, "lap_time_s": None,
            "error": f"{what}: {type(exc).__name__}: {str(exc)[:2000]}"}


class RayExecutor:
    """Runs a sweep's cases as Ray tasks (an ``executor`` of :func:`run_sweep`);
    ``max_in_flight`` caps the tasks in flight (default: the cluster's CPUs)."""

    def __init__(self, ray: Any, max_in_flight: int | None = None) -> None:
        self.ray = ray
        self.max_in_flight = max_in_flight
        self.task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(solve_case_files)

    def __call__(self, cases: list[Case], out_dir: Path, results: Path, bar: Any,
                 verbose: bool) -> None:
        ray = self.ray
        waiting = list(cases)
        pending: dict[Any, Case] = {}
        try:
            while waiting or pending:
                cap = self.max_in_flight or cluster_cpus(ray)
                while waiting and len(pending) < cap:
                    case = waiting.pop(0)
                    start = None if case.start_from is None else (out_dir / case.start_from)
                    start_bytes = start.read_bytes() if start is not None else None
                    pending[self.task.remote(case.to_dict(), start_bytes)] = case
                    bar.started(case.name)
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
                for ref in ready:
                    self._write(pending.pop(ref), ref, out_dir, results, bar)
        finally:
            for ref in pending:  # Ctrl-C or an error: stop what is still running
                ray.cancel(ref, force=True)

    def _write(self, case: Case, ref: Any, out_dir: Path, results: Path, bar: Any) -> None:
        try:
            record, files = self.ray.get(ref)
        except self.ray.exceptions.RayError as exc:  # worker or node lost, retries spent
            crashed = not isinstance(exc, self.ray.exceptions.RayTaskError)
            record, files = _lost_record(case, exc, crashed), {}
        for rel, data in files.items():  # a task's file never lands outside the folder
            path = inside(out_dir, rel)
            path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(path, data)
        append_jsonl(results, record)
        bar.finished(record)


def run_sweep_ray(
    spec: SweepSpec,
    out_dir: str | Path,
    *,
    address: str | None = None,
    max_in_flight: int | None = None,
    retry_failed: bool = False,
    progress: Progress | None = print,
    verbose: bool = False,
) -> dict[str, Any]:
    """:func:`~f1_marl.sweep.run_sweep` with every case a Ray task on the cluster at
    ``address`` (None: ``RAY_ADDRESS``, a connection already made, or a local cluster);
    the same summary, plus ``engine`` and ``cluster_cpus``."""
    with connected(address) as ray:
        cpus = cluster_cpus(ray)
        summary = run_sweep(
            spec, out_dir, jobs=max_in_flight or cpus, retry_failed=retry_failed,
            progress=progress, verbose=verbose, executor=RayExecutor(ray, max_in_flight),
        )
    summary.update(engine="ray", cluster_cpus=cpus)
    return summary
