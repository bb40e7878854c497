"""How far a best response moves when the whole problem is shifted in time.

A common shift of every car's start time is an exact symmetry of the model (only time
differences enter the wake, the collision constraint and the lap times), so a best
response solved from the same start should end at the same lap. It does for the car
ahead. The car behind, started from its solo lap (which drives through the car ahead),
crosses infeasible, nonconvex territory for 100-300 IPOPT iterations, and where it
ends can change with a shift of a nanosecond: the path is chaotic. This script prints,
for each shift, every start's lap of B's best response to A's solo lap.

    python scripts/diagnose_response_sensitivity.py --n 60
    python scripts/diagnose_response_sensitivity.py --track Catalunya --shifts 0 1e-9
"""

from __future__ import annotations

import argparse

from f1_marl.games.response import ResponseSolvers
from f1_marl.scenario import load_scenario


def main() -> None:
    """Print B's best-response laps [s] per start for each common shift [s]."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--track", default=None, help="a track name (default: the scenario's)")
    ap.add_argument("--n", type=int, default=None, help="mesh nodes (default: the track's)")
    ap.add_argument("--gap", type=float, default=0.5, help="B's start behind A [s]")
    ap.add_argument("--shifts", type=float, nargs="+", default=[0.0, 1e-9, -1e-9, 1e-6, -0.5])
    ap.add_argument("--starts", nargs="+", default=["solo", "solo:+1.0", "solo:-1.0"])
    args = ap.parse_args()
    changes = {k: v for k, v in (("track", args.track), ("mesh_n", args.n)) if v is not None}
    base = load_scenario(args.scenario, **changes)
    print("shift_s  " + "  ".join(f"{s:>12}" for s in args.starts) + "        best")
    for shift in args.shifts:
        scenario = base.with_car("A", t_init=shift).with_car("B", t_init=shift + args.gap)
        solvers = ResponseSolvers(scenario)
        current = {car: solvers.solo(car) for car in ("A", "B")}
        best, _, attempts = solvers.respond("B", current, starts=args.starts)
        laps = "  ".join(f"{a.lap_s:12.6f}" if a.converged else f"{'failed':>12}" for a in attempts)
        print(f"{shift:<8g} {laps}  {best.lap_time if best else float('nan'):12.6f}")


if __name__ == "__main__":
    main()
