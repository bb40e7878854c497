"""Benchmark of the closed-loop drivers (docs/closed-loop.md) on the default scenario:

* ``consistency``: both cars ``mpc-nash`` from the stored Nash's start against the
  open-loop Nash laps (difference, and where on the lap the time gap to the Nash
  arises), with the re-plans' wall times and the race's;
* ``reaction``: car B as ``mpc-nash``, ``nash`` (open loop) and ``mpc`` against each
  opponent spec as car A: B's lap, whether it finished, and the race's result.

    python scripts/bench_closed_loop.py --part consistency
    python scripts/bench_closed_loop.py --part reaction --opponents nash centerline

Writes the results as JSON (``--out``, default ``runs/bench_closed_loop.json``; an
existing file is refused), after each part and each race, and prints a Markdown
summary.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np

from f1_marl.drivers.policies import load_baseline, start_of
from f1_marl.drivers.policy_eval import evaluate_drivers, race_env, race_once
from f1_marl.drivers.specs import resolve_all
from f1_marl.physics import STATE_NAMES

B_SPECS = ("mpc-nash", "nash", "mpc")


def consistency(spec: str) -> dict:
    """Both cars ``spec`` from the Nash's start, one race, against the Nash laps."""
    nash = load_baseline("nash")
    scenario = nash.scenario
    drivers = resolve_all({c: spec for c in scenario.car_names}, scenario)
    env = race_env(drivers, scenario)
    t0 = time.perf_counter()
    runs = race_once(drivers, env, 101, start_of(nash))
    wall = time.perf_counter() - t0
    out = {"spec": spec, "race_wall_s": wall, "cars": {}}
    s = scenario.mesh().s
    for car, run in runs.items():
        ref = nash.car(car)
        X = run.state_array()
        k = np.asarray(run.nodes)
        t_gap = X[STATE_NAMES.index("t")] - ref.states[STATE_NAMES.index("t"), k]
        worst = int(np.argmax(np.abs(np.diff(t_gap)))) if t_gap.size > 1 else 0
        out["cars"][car] = {
            "finished": run.finished,
            "retired": run.retired,
            "lap_time_s": run.lap_time_s,
            "nash_lap_time_s": ref.lap_time,
            "difference_s": run.lap_time_s - ref.lap_time if run.finished else None,
            "difference_pct": 100 * (run.lap_time_s / ref.lap_time - 1) if run.finished else None,
            "time_gap_to_nash_at_s": {
                f"{s[k[i]]:.0f}": float(t_gap[i])
                for i in range(0, t_gap.size, max(1, t_gap.size // 10))
            },
            "largest_step_of_the_gap_at_m": float(s[k[worst]]),
            **drivers[car].policy.report(),
        }
    return out


def reaction(opponents: list[str], save=lambda rows: None) -> list[dict]:
    """B as each of :data:`B_SPECS` against every opponent spec as A (``save(rows)``
    after each race, so that a stopped run keeps its finished races)."""
    nash = load_baseline("nash")
    scenario = nash.scenario
    rows = []
    for a in opponents:
        for b in B_SPECS:
            t0 = time.perf_counter()
            drivers = resolve_all({"A": a, "B": b}, scenario)
            res = evaluate_drivers(
                drivers, scenario, episodes=1, seed=101, starts=start_of(nash), reference=False
            )
            cars = res["cars"]
            row = {
                "A": a,
                "B": b,
                "B_finished": cars["B"]["finish_rate"] == 1.0,
                "B_lap_time_s": cars["B"]["mean_lap_time_s"],
                "B_retired": cars["B"]["retired"],
                "A_lap_time_s": cars["A"]["mean_lap_time_s"],
                "A_retired": cars["A"]["retired"],
                "winner": res["winners"][0],
                "wall_s": time.perf_counter() - t0,
            }
            for key in ("replans", "fallbacks", "deviations", "solve_s", "kkt_stages"):
                if key in cars["B"]:
                    row[f"B_{key}"] = cars["B"][key]
            rows.append(row)
            save(rows)
            print(json.dumps(row), flush=True)
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("consistency", "reaction", "all"), default="all")
    parser.add_argument("--spec", default="mpc-nash", help="the consistency run's driver spec")
    parser.add_argument(
        "--opponents",
        nargs="+",
        default=["nash", "centerline", "racingline", "random:0", "ppo:baselines/ppo-plan-selfplay"],
    )
    parser.add_argument("--out", type=Path, default=Path("runs/bench_closed_loop.json"))
    args = parser.parse_args(argv)
    if args.out.exists():
        print(f"{args.out} exists: give another --out", file=sys.stderr)
        return 2
    if any(o.startswith("ppo:") for o in args.opponents):
        import f1_marl.rl.saved  # noqa: F401 (registers the model loaders)
    result = {"date": str(date.today()), "machine": platform.processor() or platform.machine()}
    args.out.parent.mkdir(parents=True, exist_ok=True)

    def save(rows: list | None = None) -> None:
        if rows is not None:
            result["reaction"] = rows
        args.out.write_text(json.dumps(result, indent=2, default=str))

    if args.part in ("consistency", "all"):
        result["consistency"] = consistency(args.spec)
        save()
        for car, c in result["consistency"]["cars"].items():
            pct = c["difference_pct"]
            print(
                f"{car}: {c['lap_time_s']:.3f} s vs Nash {c['nash_lap_time_s']:.3f} s "
                f"({pct if pct is None else round(pct, 3)} %), "
                f"re-plan median {c['solve_s']['median']:.2f} s, p95 {c['solve_s']['p95']:.2f} s, "
                f"max {c['solve_s']['max']:.2f} s, fallbacks {c['fallbacks']}, "
                f"KKT stages {c['kkt_stages']}"
            )
        print(f"race wall time {result['consistency']['race_wall_s']:.0f} s")
    if args.part in ("reaction", "all"):
        result["reaction"] = reaction(args.opponents, save)
        print("| A | B | B finished | B lap [s] | winner |")
        print("|---|---|---|---|---|")
        for r in result["reaction"]:
            lap = "-" if r["B_lap_time_s"] != r["B_lap_time_s"] else f"{r['B_lap_time_s']:.3f}"
            print(
                f"| {r['A']} | {r['B']} | {r['B_finished']} ({r['B_retired'] or ''}) | {lap} "
                f"| {r['winner']} |"
            )
    save()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
