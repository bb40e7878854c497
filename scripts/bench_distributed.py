"""Ray benchmarks (needs the ``distributed`` extra):

* ``--part rl``: PPO self-play on one scenario with one network, trained for the same
  wall time by stable-baselines3 (:func:`f1_marl.rl.train.train`) and by RLlib
  (:func:`f1_marl.distributed.rllib_train.train_rllib`, ``--env-runners`` runners);
  end-to-end agent-steps/s of each, and both saved policies evaluated by the same
  harness (:func:`f1_marl.drivers.policy_eval.evaluate_drivers`, ``--episodes`` seeded races).
* ``--part sweep``: one sweep file (default ``envs/studies/smoke.toml``) as Ray tasks on
  a local Ray cluster of 1 CPU and then of 2 CPUs (fresh output folders); wall times
  and the speed-up.

The machine load (``uptime``) is recorded with each number: on a shared machine it
moves them. ``--docs`` rewrites the tables in docs/benchmarks.md.

    python scripts/bench_distributed.py --part rl --seconds 120 --docs
    python scripts/bench_distributed.py --part sweep --docs
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from f1_marl.benchmarking import refresh_docs, run_header

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## Distributed (Ray)"


def uptime() -> str:
    """The load averages of ``uptime``."""
    text = subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout
    return text.split("load average:")[-1].strip()


def bench_rl(args: argparse.Namespace) -> str:
    """SB3 and RLlib for the same wall time; markdown block."""
    from f1_marl.distributed.rllib_train import RLlibSettings, train_rllib
    from f1_marl.drivers.policy_eval import evaluate_drivers
    from f1_marl.drivers.specs import resolve_all
    from f1_marl.rl.config import load_config
    from f1_marl.rl.saved import read_scenario
    from f1_marl.rl.train import train

    cfg = load_config(args.config).replace(
        max_wall_s=args.seconds, total_steps=10**9, eval_every=0, checkpoint_every=0,
        seed=args.seed)
    rows = []
    for engine in args.engines.split(","):
        out = args.out / engine
        shutil.rmtree(out, ignore_errors=True)
        load = uptime()
        t0 = time.perf_counter()
        if engine == "sb3":
            summary = train(cfg, out, progress=print)
            spec = f"ppo:{out}"
        else:
            summary = train_rllib(cfg, RLlibSettings("shared", args.env_runners), out,
                                  progress=print)
            spec = f"rllib:{out}"
        total = time.perf_counter() - t0
        scenario = read_scenario(out)
        drivers = resolve_all({c: spec for c in scenario.car_names}, scenario)
        ev = evaluate_drivers(drivers, scenario, episodes=args.episodes, reference=False)
        cars = ev["cars"]
        rows.append({"engine": engine, "steps": summary["steps"], "wall_s": summary["wall_s"],
                     "total_s": total, "steps_per_s": summary["steps_per_s"], "load": load,
                     "finish": {c: r["finish_rate"] for c, r in cars.items()},
                     "lap": {c: r["mean_lap_time_s"] for c, r in cars.items()}})
        print(json.dumps(rows[-1], default=str), flush=True)
    table = ["| engine | agent-steps | training wall [s] | whole run [s] | agent-steps/s | "
             "finish rate A / B | mean lap A / B [s] | load (uptime) before |",
             "|---|---:|---:|---:|---:|---|---|---|"]
    for r in rows:
        fin = " / ".join(f"{v:.0%}" for v in r["finish"].values())
        lap = " / ".join("-" if v is None or v != v else f"{v:.2f}" for v in r["lap"].values())
        name = "SB3 PPO" if r["engine"] == "sb3" else f"RLlib PPO, {args.env_runners} runner(s)"
        table.append(f"| {name} | {r['steps']:,} | {r['wall_s']:.0f} | {r['total_s']:.0f} | "
                     f"{r['steps_per_s']:,.0f} | {fin} | {lap} | {r['load']} |")
    rate = {r["engine"]: r["steps_per_s"] for r in rows}
    ratio = (f"SB3 / RLlib throughput: {rate['sb3'] / rate['rllib']:.1f}x. "
             if len(rate) == 2 else "")
    return (run_header("scripts/bench_distributed.py", sys.argv[1:]) + "\n\n"
            + "\n".join(table) + f"\n\n{ratio}Evaluation: "
            f"{args.episodes} seeded episodes each, "
            "`f1_marl.drivers.policy_eval.evaluate_drivers`.")


def _warm(seconds: float) -> int:
    """A task that loads the solver stack in its worker process (as a case would)."""
    import f1_marl.sweep.execute  # noqa: F401

    time.sleep(seconds)
    return os.getpid()


def bench_sweep(args: argparse.Namespace) -> str:
    """The sweep on a local Ray cluster of 1 and of 2 CPUs; markdown block."""
    import ray

    from f1_marl.distributed.sweep import run_sweep_ray
    from f1_marl.sweep import load_sweep

    spec = load_sweep(args.spec)
    shown = Path(args.spec).resolve()
    shown = shown.relative_to(ROOT) if shown.is_relative_to(ROOT) else shown
    rows = []
    for cpus in (1, 2):
        out = args.out / f"sweep-{cpus}"
        shutil.rmtree(out, ignore_errors=True)
        load = uptime()
        ray.init(num_cpus=cpus, include_dashboard=False, logging_level="WARNING")
        try:
            t0 = time.perf_counter()  # start every worker process first (not timed below)
            pids = ray.get([ray.remote(num_cpus=1)(_warm).remote(2.0) for _ in range(cpus)])
            warm = time.perf_counter() - t0
            t0 = time.perf_counter()
            summary = run_sweep_ray(spec, out, progress=print)
            wall = time.perf_counter() - t0
        finally:
            ray.shutdown()
        rows.append((cpus, len(set(pids)), warm, wall, summary["done"], summary["failed"], load))
    table = ["| Ray CPUs | worker processes | their start [s] | sweep wall [s] | done | "
             "failed | load (uptime) before |", "|---:|---:|---:|---:|---:|---:|---|"]
    table += [f"| {c} | {p} | {s:.1f} | {w:.1f} | {d} | {f} | {ld} |"
              for c, p, s, w, d, f, ld in rows]
    return (run_header("scripts/bench_distributed.py", sys.argv[1:]) + "\n\n"
            + "\n".join(table) + f"\n\nSpeed-up 1 -> 2 CPUs: {rows[0][3] / rows[1][3]:.2f}x "
            f"({len(spec.cases)} cases of `{shown}`; worker processes started and the "
            "solver stack loaded before the sweep is timed).")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--part", choices=("rl", "sweep"), required=True)
    p.add_argument("--config", default=str(ROOT / "baselines/configs/ppo-selfplay.toml"))
    p.add_argument("--seconds", type=float, default=120.0, help="rl: training wall time")
    p.add_argument("--env-runners", type=int, default=1, help="rl: RLlib env runners")
    p.add_argument("--engines", default="sb3,rllib", help="rl: which of sb3,rllib to run")
    p.add_argument("--episodes", type=int, default=10, help="rl: evaluation episodes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--spec", default=str(ROOT / "envs/studies/smoke.toml"), help="sweep file")
    p.add_argument("--out", type=Path, default=Path("/tmp/f1_marl_bench_distributed"))
    p.add_argument("--docs", action="store_true", help="refresh docs/benchmarks.md")
    args = p.parse_args()
    os.environ.setdefault("RAY_DEDUP_LOGS", "1")
    block = bench_rl(args) if args.part == "rl" else bench_sweep(args)
    print(block)
    if args.docs:
        key = args.part if args.engines == "sb3,rllib" else f"{args.part} {args.engines}"
        if args.part == "rl" and args.env_runners != 1:
            key += f" runners={args.env_runners}"
        refresh_docs(ROOT / "docs/benchmarks.md", "bench_distributed", key, block, SECTION)


if __name__ == "__main__":
    main()
