"""Single-car solver benchmark: problem size, build and IPOPT times, lap time, energy
use and physics checks of the minimum-lap-time solve (``solve_single``), per circuit.

    python scripts/bench_solver.py --repeat 3                  # compact, Catalunya, Monza
    python scripts/bench_solver.py --all                       # every circuit, resumable
    python scripts/bench_solver.py --abs-eps-study --repeat 3  # abs_eps 0.1 against 1.0
    python scripts/bench_solver.py --repeat 3 --docs docs/benchmarks.md

Real circuits are read from ``$F1_MARL_TRACKS`` (TUMFTM CSV files). The default
scenario's car A (the preset's per-lap budgets) is solved alone with the default mesh
and SolverOptions.

Timing: every repeat rebuilds everything (track, mesh, CarSolver) and solves from the
default quasi-steady guess; the tables give medians over ``--repeat`` runs (the
machine is shared and noisy). ``--all`` appends one JSON line per circuit to its output
file as soon as the circuit is done and skips circuits already in it, so an interrupted
run resumes where it stopped: Ctrl-C stops it (exit 130) without recording the circuit
being solved, and a torn last line (a run killed while writing) is dropped with a
warning. ``--docs FILE`` rewrites this script's tables in FILE
(between ``<!-- bench_solver:KEY:start/end -->`` markers; other text is kept).
"""

from __future__ import annotations

import argparse
import datetime
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from f1_marl.benchmarking import (
    InterruptWatch,
    machine_info,
    machine_line,
    refresh_docs,
    run_header,
)
from f1_marl.checks import ELLIPSE_TOL, TOUCH_M, failed_checks, solution_checks
from f1_marl.cli.arguments import ipopt_option
from f1_marl.fileio import append_jsonl, dumps_strict, read_jsonl
from f1_marl.games.single import solve_single
from f1_marl.ocp.car_solver import CarSolver
from f1_marl.ocp.solver import SolverOptions
from f1_marl.scenario import Scenario, load_scenario

DEFAULT_TRACKS = ("compact", "Catalunya", "Monza")
DEFAULT_ALL_OUT = Path("out/bench_solver_all.jsonl")
#: Real pole laps on the TUMFTM (about 2019) layouts [s], docs/spec.md "Plausibility".
REFERENCE_LAP_S = {"Catalunya": 75.5, "Monza": 79.3}
#: IPOPT time of one full-lap single-car solve: requirement and goal [s].
IPOPT_LIMIT_S, IPOPT_GOAL_S = 5.0, 2.0
SECTION = "## Single-car solver"
FEVAL_KEYS = (
    "t_wall_nlp_f",
    "t_wall_nlp_g",
    "t_wall_nlp_grad_f",
    "t_wall_nlp_jac_g",
    "t_wall_nlp_hess_l",
)


# --- environment -------------------------------------------------------------------


def shared_circuits() -> list[str]:
    """Names of the circuits (``*.csv``) in the folders of ``$F1_MARL_TRACKS``, sorted."""
    folders = [Path(p) for p in os.environ.get("F1_MARL_TRACKS", "").split(os.pathsep) if p]
    names = sorted({p.stem for folder in folders if folder.is_dir() for p in folder.glob("*.csv")})
    if not names:
        raise SystemExit("--all needs F1_MARL_TRACKS naming a folder of TUMFTM *.csv circuits")
    return names


def bench_scenario(track: str, n: int | None, abs_eps: float | None) -> Scenario:
    """The default scenario's car A alone on ``track`` (``abs_eps`` [m/s^2] overridden
    when given)."""
    scenario = load_scenario("default", track=track, mesh_n=n)
    scenario = scenario.replace(cars=(scenario.car("A"),))
    return scenario if abs_eps is None else scenario.with_car("A", abs_eps=abs_eps)


# --- one benchmark -----------------------------------------------------------------


def _timed(f: Callable[[], Any]) -> tuple[Any, float]:
    t0 = time.perf_counter()
    value = f()
    return value, time.perf_counter() - t0


def bench_track(
    track: str,
    n: int | None = None,
    repeat: int = 1,
    abs_eps: float | None = None,
    options: SolverOptions | None = None,
) -> dict[str, Any]:
    """Build and solve ``track`` ``repeat`` times; sizes, median times, lap, energy and
    physics checks of the last solve (all solves start from the same guess)."""
    runs = []
    for _ in range(repeat):
        scenario = bench_scenario(track, n, abs_eps)
        trk, track_s = _timed(scenario.track)
        mesh, mesh_s = _timed(scenario.mesh)
        solver, build_s = _timed(lambda sc=scenario: CarSolver(sc, "A", options=options))
        solution = solve_single(scenario, "A", solver=solver, raise_on_failure=False)
        ipopt = solution.stats["ipopt"]
        runs.append(
            {
                "track_s": track_s,
                "mesh_s": mesh_s,
                "build_s": build_s,
                "nlpsol_s": solver.build_s,
                "solve_s": solution.stats["solve_s"],
                "t_wall_total": ipopt.get("t_wall_total"),
                "feval_s": sum(float(ipopt.get(key, 0.0)) for key in FEVAL_KEYS),
            }
        )
    car = solution.cars["A"]
    nlp = solver.nlp
    n_eq = solver.n_h + int(np.sum(nlp.lbg[solver.n_h :] == nlp.ubg[solver.n_h :]))

    def median(key: str) -> float | None:
        values = [r[key] for r in runs if r[key] is not None]
        return statistics.median(values) if values else None

    record: dict[str, Any] = {
        "track": track,
        "n": mesh.n,
        "length_m": trk.length,
        "abs_eps": car.params.abs_eps,
        "E_f_max_MJ": car.params.E_f_max / 1e6,
        "repeat": repeat,
        "n_var": nlp.n_var,
        "n_con": nlp.n_con,
        "n_eq": n_eq,
        "n_ineq": nlp.n_con - n_eq,
        "n_bounded_var": int(np.sum(np.isfinite(nlp.lbx) | np.isfinite(nlp.ubx))),
        "track_s": median("track_s"),
        "mesh_s": median("mesh_s"),
        "transcription_s": median("build_s") - median("nlpsol_s"),
        "nlpsol_s": median("nlpsol_s"),
        "build_s": median("build_s"),
        "solve_s": median("solve_s"),
        "solve_s_all": [r["solve_s"] for r in runs],
        "t_wall_total": median("t_wall_total"),
        "feval_s": median("feval_s"),
        "iterations": solution.stats["iterations"],
        "status": solution.status,
        "converged": solution.converged,
        "lap_s": car.lap_time,
        "ref_lap_s": REFERENCE_LAP_S.get(track),
        **{f"{k}_MJ": v / 1e6 for k, v in car.energy_summary().items()},
        **solution_checks(car, mesh),
    }
    return record


def bench_or_error(track: str, args: argparse.Namespace) -> dict:
    """:func:`bench_track` with the command line's settings, or a record with the error
    (a broken circuit must not stop a run over all circuits)."""
    try:
        return bench_track(track, args.n, args.repeat, args.abs_eps, solver_options(args))
    except Exception as exc:  # reported in the table, the run goes on
        return {
            "track": track,
            "n": args.n,
            "status": f"error: {type(exc).__name__}: {str(exc).splitlines()[0]}",
            "converged": False,
        }


def solver_options(args: argparse.Namespace) -> SolverOptions | None:
    """SolverOptions of the command line (None: the defaults)."""
    if args.max_iter is None and not args.ipopt:
        return None
    options = SolverOptions(extra=dict(args.ipopt))
    return options if args.max_iter is None else replace(options, max_iter=args.max_iter)


# --- tables ------------------------------------------------------------------------


def _f(value: Any, fmt: str, missing: str = "-") -> str:
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return missing
    return format(value, fmt)


def _table(header: list[str], rows: Iterable[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def size_time_table(records: list[dict]) -> str:
    """Problem sizes and times, one row per circuit."""
    header = [
        "circuit",
        "N",
        "n_var",
        "n_con (eq / ineq)",
        "track + mesh s",
        "build s (transcr. + nlpsol)",
        "IPOPT s",
        "t_wall_total s",
        "iter",
        "ms / iter",
        "f-eval share",
        "status",
    ]
    rows = []
    for r in records:
        if "n_var" not in r:
            rows.append([r["track"], "-", "-", "-", "-", "-", "-", "-", "-", "-", "-", r["status"]])
            continue
        rows.append(
            [
                r["track"],
                str(r["n"]),
                str(r["n_var"]),
                f"{r['n_con']} ({r['n_eq']} / {r['n_ineq']})",
                f"{r['track_s']:.2f} + {r['mesh_s']:.3f}",
                f"{r['build_s']:.2f} ({r['transcription_s']:.2f} + {r['nlpsol_s']:.2f})",
                f"{r['solve_s']:.2f}",
                _f(r["t_wall_total"], ".2f"),
                str(r["iterations"]),
                f"{1e3 * r['solve_s'] / max(r['iterations'], 1):.1f}",
                f"{r['feval_s'] / r['solve_s']:.0%}",
                r["status"],
            ]
        )
    return _table(header, rows)


def solution_table(records: list[dict]) -> str:
    """Lap time, energy use and physics checks, one row per circuit."""
    header = [
        "circuit",
        "lap s",
        "real pole s (ratio)",
        "E_f MJ",
        "dE_b J",
        "E_K2ES MJ",
        "battery end",
        "E_K2ES <= 2 MJ",
        "ellipse viol. (rel)",
        "corners",
        f"touch <= {TOUCH_M} m",
        "worst corner m",
    ]
    rows = []
    for r in records:
        if "lap_s" not in r:
            continue
        ref = r.get("ref_lap_s")
        rows.append(
            [
                r["track"],
                f"{r['lap_s']:.3f}",
                f"{ref:.1f} ({r['lap_s'] / ref:.3f})" if ref else "-",
                f"{r['E_f_MJ']:.3f}",
                f"{1e6 * r['dE_b_MJ']:+.2f}",
                f"{r['E_K2ES_MJ']:.4f}",
                "ok" if r["battery_ok"] else "FAIL",
                "ok" if r["k2es_ok"] else "FAIL",
                f"{r['ellipse_violation_rel']:.1e}",
                str(r["corners"]),
                f"{r['corner_touch_fraction']:.0%}",
                f"{r['corner_worst_min_dist_m']:.2f}",
            ]
        )
    return _table(header, rows)


def checks_cell(r: dict) -> str:
    """ "ok", or the physics checks of a record that fail."""
    failed = failed_checks(r, ellipse_tol=ELLIPSE_TOL)
    return "ok" if not failed else "FAIL: " + ", ".join(failed)


def all_table(records: list[dict]) -> str:
    """The run over every circuit: one row each, and a summary line."""
    header = [
        "circuit",
        "km",
        "N",
        "iter",
        "IPOPT s",
        "build s",
        "lap s",
        "checks",
        f"corners touching (<= {TOUCH_M} m)",
        "status",
    ]
    rows = []
    for r in records:
        if "n_var" not in r:
            rows.append([r["track"]] + ["-"] * 8 + [r["status"]])
            continue
        touching = round((r["corner_touch_fraction"] or 0.0) * r["corners"])
        rows.append(
            [
                r["track"],
                f"{r['length_m'] / 1e3:.2f}",
                str(r["n"]),
                str(r["iterations"]),
                f"{r['solve_s']:.2f}",
                f"{r['build_s']:.2f}",
                f"{r['lap_s']:.3f}",
                checks_cell(r),
                f"{touching} of {r['corners']}",
                r["status"],
            ]
        )
    done = [r for r in records if "n_var" in r]
    text = _table(header, rows)
    if done:
        solve = [r["solve_s"] for r in done]
        iters = [r["iterations"] for r in done]
        ok = sum(r["converged"] for r in done)
        checks = sum(checks_cell(r) == "ok" for r in done)
        slowest = max(done, key=lambda r: r["solve_s"])["track"]
        text += (
            f"\n\n{ok} of {len(records)} circuits converged; IPOPT time median "
            f"{statistics.median(solve):.2f} s, max {max(solve):.2f} s ({slowest}); iterations "
            f"median {statistics.median(iters):.0f}, max {max(iters)}; physics checks pass on "
            f"{checks} of {len(done)} (worst relative ellipse violation "
            f"{max(r['ellipse_violation_rel'] for r in done):.1e}); "
            f"{sum(s <= IPOPT_LIMIT_S for s in solve)} of {len(done)} solves within "
            f"{IPOPT_LIMIT_S:g} s, {sum(s <= IPOPT_GOAL_S for s in solve)} within "
            f"{IPOPT_GOAL_S:g} s."
        )
    return text


def abs_eps_table(pairs: list[tuple[dict, dict]]) -> str:
    """abs_eps 0.1 against the preset's 1.0 on the same circuits, measured in one run."""
    header = [
        "circuit",
        "abs_eps m/s^2",
        "iter",
        "IPOPT s",
        "ratio to 1.0",
        "lap s",
        "lap - lap(1.0) ms",
        "status",
    ]
    rows = []
    for base, low in pairs:
        for r in (base, low):
            rows.append(
                [
                    r["track"],
                    f"{r['abs_eps']:g}",
                    str(r["iterations"]),
                    f"{r['solve_s']:.2f}",
                    f"{r['solve_s'] / base['solve_s']:.1f}x",
                    f"{r['lap_s']:.3f}",
                    f"{1e3 * (r['lap_s'] - base['lap_s']):+.1f}",
                    r["status"],
                ]
            )
    return _table(header, rows)


# --- modes ---------------------------------------------------------------------------


def _progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def _summary(r: dict) -> str:
    if "n_var" not in r:
        return r["status"]
    return (
        f"N {r['n']}, {r['iterations']} iterations, IPOPT {r['solve_s']:.2f} s, build "
        f"{r['build_s']:.2f} s, lap {r['lap_s']:.3f} s, {r['status']}"
    )


def run_tracks(args: argparse.Namespace) -> tuple[str, str, list[dict]]:
    records = []
    for i, track in enumerate(args.tracks, 1):
        _progress(f"[{i}/{len(args.tracks)}] {track} ...")
        records.append(bench_or_error(track, args))
        _progress(f"    {_summary(records[-1])}")
    text = (
        f"Problem size and time (median of {args.repeat} builds and solves):\n\n"
        f"{size_time_table(records)}\n\nSolution and physics checks:\n\n"
        f"{solution_table(records)}"
    )
    return "tracks", text, records


def run_all(args: argparse.Namespace) -> tuple[str, str, list[dict]]:
    circuits = shared_circuits()
    out: Path = args.out
    done: dict[str, dict] = {}
    # A torn last line (a run killed while writing) is dropped from the file, with a
    # warning: that circuit is simply run again.
    for r in read_jsonl(out, repair=True):
        settings = (
            r.get("n_setting"),
            r.get("abs_eps_setting"),
            r.get("max_iter_setting"),
            r.get("ipopt_setting", {}),
        )
        if settings == (args.n, args.abs_eps, args.max_iter, dict(args.ipopt)):
            done[r["track"]] = r
    out.parent.mkdir(parents=True, exist_ok=True)
    info = machine_info()
    with InterruptWatch() as watch:
        for i, track in enumerate(circuits, 1):
            if track in done:
                _progress(f"[{i}/{len(circuits)}] {track}: done before ({out}), skipped")
                continue
            _progress(f"[{i}/{len(circuits)}] {track} ...")
            r = bench_or_error(track, args)
            watch.raise_if_requested()  # an interrupted solve is never a result
            r.update(
                max_iter_setting=args.max_iter,
                ipopt_setting=dict(args.ipopt),
                n_setting=args.n,
                abs_eps_setting=args.abs_eps,
                date=datetime.date.today().isoformat(),
                machine=machine_line(info),
            )
            append_jsonl(out, r)
            done[track] = r
            _progress(f"    {_summary(r)}")
    records = [done[t] for t in circuits]
    dates = sorted({r.get("date", "?") for r in records})
    changed = [f"N = {args.n}"] if args.n else []
    changed += [f"abs_eps = {args.abs_eps:g}"] if args.abs_eps is not None else []
    changed += [f"max_iter = {args.max_iter}"] if args.max_iter else []
    changed += [f"{name} = {value}" for name, value in args.ipopt]
    settings = ", ".join(changed) or "default settings"
    text = (
        f"Every circuit of `$F1_MARL_TRACKS`, {settings}, {args.repeat} solve(s) each "
        f"(results in `{out}`, run date(s) {', '.join(dates)}):\n\n{all_table(records)}"
    )
    key = "all" if not changed else "all " + settings.replace(" = ", "=")
    return key, text, records


def run_abs_eps(args: argparse.Namespace) -> tuple[str, str, list[dict]]:
    pairs, records = [], []
    for track in args.tracks:
        _progress(f"{track}: abs_eps preset and {args.low_eps} ...")
        options = solver_options(args)
        base = bench_track(track, args.n, args.repeat, options=options)
        low = bench_track(track, args.n, args.repeat, abs_eps=args.low_eps, options=options)
        pairs.append((base, low))
        records += [base, low]
        _progress(f"    preset: {_summary(base)}\n    {args.low_eps}: {_summary(low)}")
    text = (
        f"Smoothing of |a_lat| in the cornering drag, `abs_eps` (median of {args.repeat} "
        f"solves each, both settings measured in this run):\n\n{abs_eps_table(pairs)}"
    )
    return "abs_eps", text, records


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument(
        "--all", action="store_true", help="every circuit of $F1_MARL_TRACKS (resumable, see --out)"
    )
    mode.add_argument(
        "--abs-eps-study",
        action="store_true",
        help="the tracks with the preset abs_eps and with --low-eps",
    )
    parser.add_argument(
        "--tracks",
        nargs="+",
        default=None,
        help=f"circuits (default: {' '.join(DEFAULT_TRACKS)}; with "
        "--abs-eps-study: Catalunya Monza)",
    )
    parser.add_argument(
        "--n", type=int, default=None, help="mesh nodes N (default: the track's default mesh size)"
    )
    parser.add_argument(
        "--repeat", type=int, default=1, help="builds and solves per circuit; times are medians"
    )
    parser.add_argument(
        "--abs-eps", type=float, default=None, help="override abs_eps [m/s^2] of the car"
    )
    parser.add_argument(
        "--low-eps",
        type=float,
        default=0.1,
        help="abs_eps [m/s^2] compared with the preset by --abs-eps-study",
    )
    parser.add_argument(
        "--max-iter", type=int, default=None, help="IPOPT iteration limit (default: SolverOptions')"
    )
    parser.add_argument(
        "--ipopt",
        type=ipopt_option,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="extra IPOPT option (repeatable), e.g. --ipopt barrier_tol_factor=100",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=DEFAULT_ALL_OUT,
        help=f"JSON-lines results of --all (default {DEFAULT_ALL_OUT})",
    )
    parser.add_argument("--json", action="store_true", help="print JSON instead of tables")
    parser.add_argument(
        "--docs",
        type=Path,
        default=None,
        help="markdown file whose tables of this mode are refreshed",
    )
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    if args.tracks is None:
        args.tracks = ["Catalunya", "Monza"] if args.abs_eps_study else list(DEFAULT_TRACKS)
    return args


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = parse_args(argv)
    info = machine_info()
    runner = run_all if args.all else run_abs_eps if args.abs_eps_study else run_tracks
    try:
        key, text, records = runner(args)
    except KeyboardInterrupt:
        resume = f"; the circuits done are in {args.out}, rerun to resume" if args.all else ""
        _progress(f"interrupted{resume}")
        return 130
    header = run_header("scripts/bench_solver.py", argv, info)
    if args.json:
        meta = {"date": datetime.date.today().isoformat(), "machine": info, "argv": argv}
        print(dumps_strict({"meta": meta, "records": records}, indent=1))
    else:
        print(f"{header}\n\n{text}")
    if args.docs is not None:
        refresh_docs(args.docs, "bench_solver", key, f"{header}\n\n{text}", SECTION)
        _progress(f"refreshed the {key!r} tables in {args.docs}")
    return 0 if all(r.get("converged") for r in records) else 1


if __name__ == "__main__":
    raise SystemExit(main())
