"""Game benchmark: full-lap Nash, Stackelberg and refined Stackelberg on a real circuit.

Cases (two identical f1-2025 cars, the paper's case studies 1 and 2):

* ``nash_B_behind``: Nash, B starting ``--gap`` s behind A (verified);
* ``nash_A_behind``: the mirror (A behind): the gap profile must be the negative;
* ``sg_A_behind_A_leads`` / ``sg_B_behind_B_leads``: Stackelberg with the car behind
  leading, once as A and once as B: the same game with the names swapped;
* ``refined_B_behind``: algorithm 1 (Nash, then SG(A,B) and SG(B,A) bounded by Nash).

Every case is stored as it finishes (``OUT/<case>.npz`` and one JSON line in
``OUT/results.jsonl``); a re-run skips finished cases, so an interrupted sweep resumes.
Progress (solver stages, best responses) is printed as it happens.

    python scripts/bench_games.py --track Catalunya            # all cases
    python scripts/bench_games.py --cases nash_B_behind --json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from f1_marl.benchmarking import InterruptWatch, machine_line
from f1_marl.fileio import append_jsonl, read_jsonl
from f1_marl.games.nash import solve_nash
from f1_marl.games.options import GameOptions
from f1_marl.games.refine import solve_refined
from f1_marl.games.runner import part_name
from f1_marl.games.stackelberg import solve_stackelberg
from f1_marl.ocp.solution import Solution
from f1_marl.scenario import Scenario, load_scenario

CASES = (
    "nash_B_behind",
    "nash_A_behind",
    "sg_A_behind_A_leads",
    "sg_B_behind_B_leads",
    "refined_B_behind",
)


def scenario_for(track: str, n: int | None, behind: str, gap: float) -> Scenario:
    """Two identical cars, ``behind`` starting ``gap`` s after the other."""
    sc = load_scenario("default", track=track, mesh_n=n)
    ahead = "A" if behind == "B" else "B"
    return sc.with_car(ahead, t_init=0.0).with_car(behind, t_init=gap)


def situations(sol: Solution, behind: str, ahead: str) -> dict:
    """The paper's three situations for the car behind (case study 1): its slowest
    corner apex, the straight point where its drag reduction peaks, and its fastest
    grip-limited corner (|curvature| > 1/400 1/m, lateral grip usage > 0.8, faster
    than 180 km/h); plus lap-wide means over straights and slow corners."""
    from f1_marl.physics import lat_force_max

    mesh = sol.scenario.mesh()
    car = sol.cars[behind]
    t_gap, y_gap = (g[:-1] for g in sol.gap(behind, ahead))
    v = car.state("v")[:-1]
    kappa = np.abs(mesh.curvature)
    c_x, c_z = car.c_x_int, car.c_z_int
    w_car = car.params.w_car
    usage = (car.params.m * car.control("a_lat") / lat_force_max(v, car.params)) ** 2
    corner = kappa > 1 / 150
    straight = kappa < 1 / 2000
    fast = (kappa > 1 / 400) & (usage > 0.8) & (v > 50)

    def pick(mask, key):
        return int(np.flatnonzero(mask)[key(np.flatnonzero(mask))]) if mask.any() else None

    picks = {
        "slow_corner": pick(corner, lambda i: np.argmin(v[i])),
        "straight": pick(straight, lambda i: np.argmax(c_x[i])),
        "high_speed_corner": pick(fast, lambda i: np.argmax(v[i])),
    }
    out = {}
    for name, k in picks.items():
        if k is not None:
            out[name] = {
                "s_m": float(mesh.s[k]),
                "v_kmh": float(v[k] * 3.6),
                "t_gap_s": float(t_gap[k]),
                "y_gap_m": float(y_gap[k]),
                "y_gap_car_widths": float(y_gap[k] / w_car),
                "C_x_int": float(c_x[k]),
                "C_z_int": float(c_z[k]),
            }
    fast_straight = straight & (v > 60)
    out["summary"] = {
        "straights_mean_abs_y_gap_m": float(np.mean(np.abs(y_gap[fast_straight]))),
        "straights_mean_C_x_int": float(np.mean(c_x[fast_straight])),
        "slow_corners_mean_abs_y_gap_car_widths": float(np.mean(np.abs(y_gap[corner])) / w_car),
        "slow_corners_mean_C_z_int": float(np.mean(c_z[corner])),
    }
    return out


def record(sol: Solution) -> dict:
    """The numbers of one solved game."""
    st = sol.stats
    return {
        "kind": sol.kind,
        "leader": sol.meta.get("leader"),
        "status": sol.status,
        "converged": sol.converged,
        "lap_time_s": sol.lap_times(),
        "exploitability_s": sol.meta.get("exploitability_s"),
        "n_var": st.get("n_var"),
        "n_con": st.get("n_con"),
        "build_s": st.get("build_s"),
        "start_s": st.get("start_s"),
        "kkt_solve_s": st.get("solve_s"),
        "kkt_iterations": st.get("iterations"),
        "total_s": st.get("total_s"),
        "stages": sol.meta.get("stages"),
        "attempts": sol.meta.get("attempts"),
        "verified": sol.meta.get("verified"),
        "start": {k: v for k, v in (sol.meta.get("start") or {}).items() if k != "history"},
    }


def run_case(
    case: str, track: str, n: int | None, gap: float, say, options: GameOptions
) -> tuple[dict, list]:
    """Solve one case with ``options``; returns its record and the solutions to save."""
    behind = "A" if "A_behind" in case else "B"
    ahead = "B" if behind == "A" else "A"
    sc = scenario_for(track, n, behind, gap)
    if case.startswith("nash"):
        sol = solve_nash(sc, options=options, progress=say)
        rec = record(sol)
        rec["situations"] = situations(sol, behind, ahead)
        return rec, [(case, sol)]
    if case.startswith("sg"):
        sol = solve_stackelberg(sc, behind, options=options, progress=say)
        return record(sol), [(case, sol)]
    refined = solve_refined(sc, options=options, progress=say)
    games = [record(g) for _, _, g in refined.games()]
    nash_laps = games[0]["lap_time_s"]
    rec = {
        "games": games,
        "leader_le_nash": {
            g["leader"]: g["lap_time_s"][g["leader"]] <= nash_laps[g["leader"]] + 1e-6
            for g in games[1:]
        },
        "taxonomy": None if refined.classification is None else refined.classification.case,
    }
    return rec, [(f"{case}_{part_name(k, ld)}", g) for k, ld, g in refined.games()]


def compare(out: Path) -> dict:
    """Symmetry checks between finished cases (max differences)."""

    def load(name):
        path = out / f"{name}.npz"
        return Solution.load(path) if path.exists() else None

    checks = {}
    a, b = load("nash_B_behind"), load("nash_A_behind")
    if a and b:
        gap_a = a.gap("B", "A")[0]
        gap_b = b.gap("B", "A")[0]
        checks["nash_mirror_max_gap_diff_s"] = float(np.max(np.abs(gap_a + gap_b)))
        checks["nash_mirror_lap_diff_s"] = float(
            max(
                abs(a.lap_times()["A"] - b.lap_times()["B"]),
                abs(a.lap_times()["B"] - b.lap_times()["A"]),
            )
        )
    a, b = load("sg_A_behind_A_leads"), load("sg_B_behind_B_leads")
    if a and b:
        checks["sg_swap_max_gap_diff_s"] = float(
            np.max(np.abs(a.gap("A", "B")[0] - b.gap("B", "A")[0]))
        )
        checks["sg_swap_lap_diff_s"] = float(
            max(
                abs(a.lap_times()["A"] - b.lap_times()["B"]),
                abs(a.lap_times()["B"] - b.lap_times()["A"]),
            )
        )
    return checks


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--track", default="Catalunya")
    parser.add_argument("--n", type=int, default=None, help="mesh size (default: track rule)")
    parser.add_argument("--gap", type=float, default=0.5, help="initial gap [s]")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=CASES)
    parser.add_argument("--out", default=None, help="folder (default out/bench_games_<track>)")
    parser.add_argument(
        "--jobs", type=int, default=1, help="processes for every best response's starts"
    )
    parser.add_argument(
        "--coarse-n", type=int, default=None,
        help="mesh continuation: start from the game solved at this N (GameOptions.coarse_mesh_n)",
    )
    parser.add_argument("--repairs", type=int, default=GameOptions.repairs)
    parser.add_argument("--repair-responses", type=int, default=GameOptions.repair_responses)
    parser.add_argument(
        "--start-fixed-point", action="store_true",
        help="Nash: return the start point when it is a verified fixed point "
        "(GameOptions.start_fixed_point)",
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    options = GameOptions(jobs=args.jobs, coarse_mesh_n=args.coarse_n, repairs=args.repairs,
                          repair_responses=args.repair_responses,
                          start_fixed_point=args.start_fixed_point)
    out = Path(args.out or f"out/bench_games_{Path(args.track).stem}_{args.n or 'default'}")
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / "results.jsonl"
    # A torn last line (a run killed while writing) is dropped with a warning.
    done = {row["case"]: row for row in read_jsonl(results_path, repair=True)}
    machine = machine_line()
    print(
        f"# bench_games {time.strftime('%Y-%m-%d')} on {machine}; track {args.track}, "
        f"N {args.n or 'default'}, gap {args.gap} s; results in {out}",
        flush=True,
    )
    t_all = time.perf_counter()
    try:
        with InterruptWatch() as watch:
            for case in args.cases:
                if case in done:
                    print(f"# {case}: done already, skipped", flush=True)
                    continue
                t0 = time.perf_counter()

                def say(text: str, t0=t0, case=case) -> None:
                    print(f"[{case} {time.perf_counter() - t0:7.1f} s] {text}", flush=True)

                rec, sols = run_case(case, args.track, args.n, args.gap, say, options)
                watch.raise_if_requested()  # an interrupted solve is never a result
                for name, sol in sols:
                    sol.save(out / f"{name}.npz")
                rec.update(
                    case=case,
                    wall_s=time.perf_counter() - t0,
                    date=time.strftime("%Y-%m-%d"),
                    machine=machine,
                    track=args.track,
                    n=args.n,
                    gap_s=args.gap,
                    jobs=args.jobs,
                    coarse_n=args.coarse_n,
                    repairs=args.repairs,
                    repair_responses=args.repair_responses,
                )
                append_jsonl(results_path, rec)
                done[case] = rec
                print(
                    f"# {case}: {rec.get('lap_time_s', '')} wall {rec['wall_s']:.1f} s", flush=True
                )
    except KeyboardInterrupt:
        print(f"# interrupted: the finished cases are in {results_path}; rerun to resume")
        raise SystemExit(130) from None
    checks = compare(out)
    summary = {
        "cases": {c: done[c] for c in args.cases if c in done},
        "checks": checks,
        "wall_s": time.perf_counter() - t_all,
    }
    print("# checks:", json.dumps(checks), flush=True)
    if args.json:
        print(json.dumps(summary))


if __name__ == "__main__":
    main()
