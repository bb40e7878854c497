"""Check that every stored equilibrium in ``baselines/`` is still one under today's code.

For each ``baselines/*.npz``: every car that must not gain (a Stackelberg leader is
not judged) answers the others' stored trajectories with today's best-response solver
from the thorough verification starts (``f1_marl.games.response.THOROUGH_STARTS``),
and the file is replayed in the environment. A file passes when each judged car's
open-loop regret is below 1 ms and the replay reproduces the solver's laps within
1e-5 s. Prints one line per file and car and a JSON summary; exits 1 if any fails.

    python scripts/reverify_baselines.py               # every stored file, 2 processes
    python scripts/reverify_baselines.py --jobs 1 nash
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from f1_marl.env.replay import replay_solution
from f1_marl.games.response import ResponseSolvers
from f1_marl.games.verify import verify_equilibrium
from f1_marl.ocp.solution import Solution

ROOT = Path(__file__).resolve().parents[1] / "baselines"
REGRET_MAX_S = 1e-3  # s, the verification tolerance of the games
REPLAY_MAX_S = 1e-5  # s


def check(path: Path, jobs: int) -> dict:
    """Today's verdict on one stored equilibrium file."""
    t0 = time.perf_counter()
    sol = Solution.load(path)
    leader = sol.meta.get("leader")
    cars = [c for c in sol.scenario.car_names if c != leader]
    report, _ = verify_equilibrium(
        sol, cars=cars, solvers=ResponseSolvers(sol.scenario, jobs=jobs)
    )
    replay = replay_solution(sol)
    regret = {c: r["exploitability_s"] for c, r in report.items()}
    ok = all(g is not None and g < REGRET_MAX_S for g in regret.values())
    ok = ok and replay["max_abs_lap_time_error_s"] < REPLAY_MAX_S
    return {
        "file": path.name,
        "regret_ms": {c: None if g is None else g * 1e3 for c, g in regret.items()},
        "best_start": {c: r.get("best_start") for c, r in report.items()},
        "replay_lap_error_s": float(replay["max_abs_lap_time_error_s"]),
        "passed": ok,
        "wall_s": time.perf_counter() - t0,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="stored files without .npz (default: all)")
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    paths = [ROOT / f"{n}.npz" for n in args.names] or sorted(ROOT.glob("*.npz"))
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        sys.exit(f"no stored equilibrium file {missing}; stored: {sorted(ROOT.glob('*.npz'))}")
    results = []
    for path in paths:
        r = check(path, args.jobs)
        results.append(r)
        for car, g in r["regret_ms"].items():
            shown = "no response converged" if g is None else f"{g:.3f} ms"
            print(f"{r['file']}: car {car} regret {shown} (best start {r['best_start'][car]})")
        print(
            f"{r['file']}: replay lap error {r['replay_lap_error_s']:.1e} s; "
            f"{'passed' if r['passed'] else 'FAILED'} in {r['wall_s']:.0f} s",
            flush=True,
        )
    print(json.dumps({"results": results, "passed": all(r["passed"] for r in results)}))
    if not all(r["passed"] for r in results):
        sys.exit(1)


if __name__ == "__main__":
    main()
