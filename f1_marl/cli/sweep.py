"""The ``sweep`` command of ``f1-marl``: a sweep file's cases, resumable, on local
processes or Ray (:func:`f1_marl.sweep.run_sweep`,
:func:`f1_marl.distributed.sweep.run_sweep_ray`)."""

from __future__ import annotations

import argparse
import sys
import tomllib
from typing import Any

from f1_marl.cli.output import progress_printer
from f1_marl.distributed.sweep import run_sweep_ray
from f1_marl.sweep import load_sweep, run_sweep


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``sweep`` on the ``f1-marl`` parser."""
    sweep = sub.add_parser("sweep", help="run a sweep file's cases (resumable, in parallel)")
    sweep.add_argument("spec", help="sweep file (e.g. envs/studies/smoke.toml)")
    sweep.add_argument("--out", required=True, help="output folder (a rerun resumes in it)")
    sweep.add_argument("--jobs", type=int, help="worker processes (default: the core count)")
    sweep.add_argument("--engine", choices=("local", "ray"), default="local",
                       help="local processes, or Ray tasks (extra 'distributed')")
    sweep.add_argument("--address", help="ray: cluster address (default: RAY_ADDRESS or local)")
    sweep.add_argument("--retry-failed", action="store_true", help="run failed cases again")
    sweep.add_argument("--verbose", action="store_true", help="every solver progress line")
    sweep.add_argument("--quiet", action="store_true", help="no progress output")
    sweep.add_argument("--json", action="store_true", help="end with one JSON line")
    sweep.add_argument(
        "--set",
        action="append",
        default=[],
        type=_base_override,
        metavar="KEY=VALUE",
        help="set a [base] override of the file (a TOML value; e.g. --set model=paper "
        "--set start=flying), or with grid.KEY a grid list (--set "
        "'grid.B.dE_b_target=[0.0, -2.0e6]'); repeatable",
    )


def _base_override(text: str) -> tuple[str, Any]:
    """``KEY=VALUE`` with VALUE read as a TOML value (a bare word as a string)."""
    key, sep, value = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"wants KEY=VALUE, got {text!r}")
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return key, parsed


def cmd_sweep(args: argparse.Namespace) -> dict[str, Any]:
    """Run ``f1-marl sweep SPEC``; returns the JSON summary (Ctrl-C: exit 130, the
    finished cases kept; the same command resumes)."""
    if args.jobs is not None and args.jobs < 1:
        raise ValueError(f"--jobs must be >= 1, got {args.jobs}")
    say = progress_printer(args.quiet)
    spec = load_sweep(args.spec, progress=say, base=dict(getattr(args, "set", []) or []))
    try:
        if args.engine == "ray":
            summary = run_sweep_ray(
                spec, args.out, address=args.address, max_in_flight=args.jobs,
                retry_failed=args.retry_failed, progress=say, verbose=args.verbose,
            )
        else:
            summary = run_sweep(
                spec, args.out, jobs=args.jobs, retry_failed=args.retry_failed, progress=say,
                verbose=args.verbose,
            )
    except KeyboardInterrupt:
        print(f"f1-marl: sweep interrupted; finished cases are in {args.out}, rerun the same "
              "command to run the rest", file=sys.stderr)
        raise SystemExit(130) from None
    summary["converged"] = summary["failed"] == 0
    say(f"sweep {spec.name!r}: {summary['done']} done, {summary['failed']} failed, "
        f"{summary['skipped']} skipped of {summary['cases']}; records in {summary['results']}")
    return summary
