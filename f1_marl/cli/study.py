"""The ``study`` command of ``f1-marl``: a case study's results and figure from a sweep's
output folder (:func:`f1_marl.studies.assemble.build_study`)."""

from __future__ import annotations

import argparse
from typing import Any

from f1_marl.studies.assemble import STUDIES, build_study


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``study`` on the ``f1-marl`` parser."""
    study = sub.add_parser("study", help="a case study's JSON and figure from a sweep's folder")
    study.add_argument("study", choices=STUDIES, help="which study")
    study.add_argument("--from", dest="folder", required=True, help="the sweep's --out folder")
    study.add_argument("--case", help="trajectories: the case (default: Nash, B behind)")
    study.add_argument("--json-out", help="results file (default: <study>.json here)")
    study.add_argument("--figure", help="figure file (default: <study>.png here)")
    study.add_argument("--json", action="store_true", help="end with one JSON line")


def cmd_study(args: argparse.Namespace) -> dict[str, Any]:
    """Run ``f1-marl study NAME --from DIR``; returns the files written and the study's
    case count."""
    json_out = args.json_out or f"{args.study}.json"
    figure = args.figure or f"{args.study}.png"
    data = build_study(args.study, args.folder, json_out, figure, case=args.case)
    if not args.json:
        print(f"wrote {json_out} and {figure}")
    return {"study": args.study, "json": str(json_out), "figure": str(figure),
            "not_converged": data.get("not_converged", [])}
