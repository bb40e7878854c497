"""Does a solver verdict hold on any machine? One game, or the stored equilibria, solved
or verified in fresh processes under three floating-point paths:

* ``native``: numpy's kernels as this CPU offers them (AVX-512 where present);
* ``no-avx512``: ``NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL"`` (numpy's AVX2 kernels;
  on a CPU without AVX-512 the same as ``native``);
* ``perturbed``: native, every IPOPT start point (primal and multipliers) multiplied
  by ``1 + 1e-12 u`` with ``u`` uniform in [-1, 1], seeded: a stand-in for a machine
  whose last bits differ anywhere upstream of IPOPT.

Each variant prints one JSON line (laps, exploitability, verdict, a sha256 of the
states, time); the summary says whether the verdicts and laps agree.

    python scripts/check_machine_independence.py --n 60            # default scenario
    python scripts/check_machine_independence.py --track Catalunya --jobs 2
    python scripts/check_machine_independence.py --stored          # baselines/*.npz
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

VARIANTS = ("native", "no-avx512", "perturbed")
NO_AVX512 = "X86_V4 AVX512_ICL"
PERTURBATION = 1e-12
STORED = ("nash", "stackelberg_A_leads", "stackelberg_B_leads")


def perturb_ipopt_starts(seed: int) -> None:
    """Wrap run_nlp where the car and game solvers call it: every start point is moved
    by a seeded relative PERTURBATION."""
    from f1_marl.games import game
    from f1_marl.ocp import car_solver, solver

    rng = np.random.default_rng(seed)
    real = solver.run_nlp

    def moved(a: np.ndarray | None) -> np.ndarray | None:
        if a is None:
            return None
        a = np.asarray(a, float)
        return a * (1.0 + PERTURBATION * rng.uniform(-1.0, 1.0, a.shape))

    def run_nlp(nlp, x0, p, *, lam_x0=None, lam_g0=None, **kwargs):
        return real(nlp, moved(x0), p, lam_x0=moved(lam_x0), lam_g0=moved(lam_g0), **kwargs)

    car_solver.run_nlp = run_nlp
    game.run_nlp = run_nlp


def digest(cars: dict) -> str:
    """16 hex digits of sha256 over every car's states."""
    data = b"".join(np.ascontiguousarray(cars[c].states).tobytes() for c in sorted(cars))
    return hashlib.sha256(data).hexdigest()[:16]


def solve_game(args: argparse.Namespace) -> dict:
    """The game of ``args`` solved here: what the summary compares."""
    from f1_marl.env.replay import replay_solution
    from f1_marl.games.nash import solve_nash
    from f1_marl.games.options import GameOptions
    from f1_marl.scenario import load_scenario

    given = (("track", args.track), ("mesh_n", args.n), ("model", args.model), ("start", args.start))
    scenario = load_scenario("default", **{k: v for k, v in given if v})
    t0 = time.perf_counter()
    sol = solve_nash(scenario, options=GameOptions(jobs=args.jobs))
    total = time.perf_counter() - t0
    replay = replay_solution(sol)
    return {
        "status": sol.status,
        "verified": sol.meta.get("verified"),
        "lap_time_s": sol.lap_times(),
        "exploitability_ms": {
            c: None if e is None else e * 1e3 for c, e in sol.meta["exploitability_s"].items()
        },
        "replay_lap_error_s": float(replay["max_abs_lap_time_error_s"]),
        "states_sha256": digest(sol.cars),
        "total_s": total,
    }


def verify_stored(args: argparse.Namespace) -> dict:
    """Every stored equilibrium verified here from today's thorough starts: per file,
    each judged car's best gain [ms] (a Stackelberg leader is not judged)."""
    from f1_marl.games.response import ResponseSolvers
    from f1_marl.games.verify import verify_equilibrium
    from f1_marl.ocp.solution import Solution

    root = Path(__file__).resolve().parents[1] / "baselines"
    out = {}
    t0 = time.perf_counter()
    for name in STORED:
        sol = Solution.load(root / f"{name}.npz")
        leader = sol.meta.get("leader")
        cars = [c for c in sol.scenario.car_names if c != leader]
        report, _ = verify_equilibrium(
            sol, cars=cars, solvers=ResponseSolvers(sol.scenario, jobs=args.jobs)
        )
        out[name] = {
            c: {
                "gain_ms": None if r["exploitability_s"] is None else r["exploitability_s"] * 1e3,
                "best_start": r.get("best_start"),
                "starts": f"{r.get('starts_converged', '?')}/{r.get('starts_tried', '?')}",
            }
            for c, r in report.items()
        }
    return {"stored": out, "total_s": time.perf_counter() - t0}


def worker(args: argparse.Namespace) -> None:
    if args.variant == "perturbed":
        perturb_ipopt_starts(args.seed)
    result = verify_stored(args) if args.stored else solve_game(args)
    print("RESULT " + json.dumps({"variant": args.variant, **result}), flush=True)


def run_variant(variant: str, argv: list[str]) -> dict:
    env = dict(os.environ)
    env.pop("NPY_DISABLE_CPU_FEATURES", None)
    if variant == "no-avx512":
        env["NPY_DISABLE_CPU_FEATURES"] = NO_AVX512
    cmd = [sys.executable, __file__, *argv, "--worker", "--variant", variant]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[len("RESULT "):])
    raise RuntimeError(f"variant {variant} failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-4000:]}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--track", default=None)
    parser.add_argument("--n", type=int, default=None, help="mesh nodes (default: the track's)")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--model", default=None, help="interaction model (default: preset)")
    parser.add_argument("--start", default=None, help="start mode (default: the scenario's)")
    parser.add_argument("--seed", type=int, default=12)
    parser.add_argument("--stored", action="store_true", help="verify baselines/*.npz")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--variant", default="native", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args)
        return
    from f1_marl.benchmarking import machine_line

    print(machine_line(), flush=True)
    argv = [a for a in sys.argv[1:] if a not in ("--variants", *VARIANTS)]
    results = []
    for variant in args.variants:
        result = run_variant(variant, argv)
        print(json.dumps(result), flush=True)
        results.append(result)
    if args.stored:
        verdicts = {
            r["variant"]: {
                f"{name}:{car}": entry["gain_ms"] is not None and entry["gain_ms"] <= 1.0
                for name, cars in r["stored"].items()
                for car, entry in cars.items()
            }
            for r in results
        }
        same = len({json.dumps(v, sort_keys=True) for v in verdicts.values()}) == 1
        print(f"verdicts (gain <= 1 ms) the same on every path: {same}; {verdicts}")
        return
    laps = [r["lap_time_s"] for r in results]
    spread = max(
        max(lap[c] for lap in laps) - min(lap[c] for lap in laps) for c in laps[0]
    )
    print(
        "verdicts: " + ", ".join(f"{r['variant']} {r['verified']}" for r in results)
        + f"; largest lap spread {spread * 1e3:.4f} ms; identical states: "
        + str(len({r["states_sha256"] for r in results}) == 1)
    )


if __name__ == "__main__":
    main()
