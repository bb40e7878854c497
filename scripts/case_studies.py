"""The paper's case studies from sweep output folders: results JSON and figures.

    f1-marl sweep envs/studies/games-compared.toml --out out/games-compared --jobs 1
    python scripts/case_studies.py trajectories --from out/games-compared
    python scripts/case_studies.py games-compared --from out/games-compared
    f1-marl sweep envs/studies/energy-overtake.toml --out out/energy-overtake
    python scripts/case_studies.py energy-overtake --from out/energy-overtake

Writes ``baselines/studies/<study>.json`` and ``docs/figures/<study>.png`` (``--json-out``
and ``--figure`` change them). Only converged, verified cases are used; the others are
listed in the JSON under ``not_converged``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from f1_marl.studies.assemble import STUDIES, build_study

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", choices=STUDIES)
    parser.add_argument("--from", dest="folder", required=True, help="the sweep's --out folder")
    parser.add_argument("--case", help="trajectories: the case (default: Nash, B behind)")
    parser.add_argument("--json-out", help="default baselines/studies/<study>.json")
    parser.add_argument("--figure", help="default docs/figures/<study>.png")
    args = parser.parse_args()
    folder = Path(args.folder)
    json_out = Path(args.json_out or ROOT / "baselines" / "studies" / f"{args.study}.json")
    figure = Path(args.figure or ROOT / "docs" / "figures" / f"{args.study}.png")
    build_study(args.study, folder, json_out, figure, case=args.case)
    print(f"wrote {json_out} and {figure}")


if __name__ == "__main__":
    main()
