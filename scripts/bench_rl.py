"""RL training benchmark: a training config (default
``baselines/configs/ppo-selfplay.toml``, PPO self-play on the default scenario) for a
fixed wall-time budget per seed; end-to-end env-steps/s, the share of the wall time
spent in the simulator's VecEnv (the rest is SB3: policy forward passes, rollout
buffer, gradient steps), and the deterministic evaluation's learning curve of every
learner car against steps and wall time, one line per seed, with the Nash laps of
``baselines/nash.npz`` as reference.

    python scripts/bench_rl.py                       # 3 seeds x 3 minutes
    python scripts/bench_rl.py --seconds 60 --docs   # and refresh docs/benchmarks.md
    python scripts/bench_rl.py --config baselines/configs/ppo-plan-selfplay.toml --docs
    python scripts/bench_rl.py --config A.toml B.toml --seconds 120   # interleaved

With several configs the seeds run interleaved (seed 0 of each config, then seed 1 of
each, ...), so that their ratios come from one run on a shared machine; each config
has its own table and figure.

The table goes between the ``bench_rl`` markers of docs/benchmarks.md keyed by the
config's name (``table`` for the default config), the figure to
``docs/figures/rl_learning_curves[_NAME].png``.

Runs go to ``--out`` (default /tmp/f1_marl_bench_rl); a seed already finished there is
read back, not rerun (Ctrl-C stops a run cleanly with its checkpoint; run again to go
on). The machine load (``os.getloadavg``) is recorded before and after each seed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from f1_marl.benchmarking import refresh_docs, run_header
from f1_marl.drivers.policies import load_baseline
from f1_marl.fileio import atomic_path, atomic_write_text
from f1_marl.rl.config import load_config
from f1_marl.rl.curves import read_eval_csv
from f1_marl.rl.train import train

ROOT = Path(__file__).resolve().parents[1]
DONE = "bench.json"
DEFAULT_CONFIG = ROOT / "baselines/configs/ppo-selfplay.toml"


def learner_cars(data: dict) -> list[str]:
    """The cars with a race-time column in an eval.csv (its learners)."""
    return [k[len("race_time_"):-len("_s")] for k in data if k.startswith("race_time_")]


def run_seed(config: Path, seed: int, seconds: float, out: Path) -> dict:
    """One seed's run (or its stored result)."""
    done = out / DONE
    if done.is_file():
        return json.loads(done.read_text())
    cfg = load_config(config).replace(
        seed=seed, max_wall_s=seconds, eval_every=500_000, eval_races=16, checkpoint_every=0
    )
    load_before = os.getloadavg()[0]
    summary = train(cfg, out, progress=lambda text: print(f"  seed {seed}: {text}", flush=True))
    result = {
        "seed": seed,
        "steps": summary["steps"],
        "wall_s": summary["wall_s"],
        "steps_per_s": summary["steps_per_s"],
        "sim_share": summary["sim_share"],
        "load_before": load_before,
        "load_after": os.getloadavg()[0],
        "eval": summary["eval"],
    }
    if not summary["interrupted"]:
        atomic_write_text(done, json.dumps(result, default=str))
    return result


def figure(outs: list[Path], path: Path, title: str) -> None:
    """Every learner car's race time (finished races of each evaluation) of every seed
    against steps and wall time, the Nash laps dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nash = load_baseline("nash")
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), sharey=True)
    colors = {}
    for out in outs:
        data = read_eval_csv(out / "eval.csv")
        for car in learner_cars(data):
            for ax, key in zip(axes, ("steps", "wall_s"), strict=True):
                (line,) = ax.plot(data[key], data[f"race_time_{car}_s"], "o-", ms=3,
                                  label=f"{out.name} {car}")
                colors.setdefault(car, line.get_color())
    for ax, label in zip(axes, ("env-steps", "wall time [s]"), strict=True):
        for car in colors:
            ax.axhline(nash.car(car).lap_time, color="k", ls="--" if car == "A" else ":",
                       lw=0.8, label=f"Nash {car}" if ax is axes[0] else None)
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("race time [s] (finished races)")
    axes[0].legend(fontsize=7, ncol=2)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90)
    plt.close(fig)


def markdown(results: list[dict], outs: list[Path], header: str) -> str:
    """The benchmark's table and learning-curve rows."""
    lines = [
        header,
        "",
        "| seed | env-steps | wall [s] | env-steps/s | simulator share | load before / after "
        "| last eval: clean races | lead car race time [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        ev = r["eval"] or {}
        lines.append(
            f"| {r['seed']} | {r['steps']:,} | {r['wall_s']:.0f} | {r['steps_per_s']:,.0f} "
            f"| {r['sim_share']:.0%} | {r['load_before']:.1f} / {r['load_after']:.1f} "
            f"| {ev.get('clean_rate', float('nan')):.0%} | {ev.get('lead_time_s', float('nan')):.2f} |"
        )
    rates = [r["steps_per_s"] for r in results]
    lines += ["", f"Mean {np.mean(rates):,.0f} env-steps/s end to end.", "", "Learning curves:", ""]
    lines += [
        "| seed | car | (env-steps, wall s, finished %, race time s) per evaluation |",
        "|---|---|---|",
    ]
    for out, r in zip(outs, results, strict=True):
        d = read_eval_csv(out / "eval.csv")
        for car in learner_cars(d):
            points = ", ".join(
                f"({s / 1e6:.1f} M, {w:.0f}, {c:.0%}, {t:.2f})"
                for s, w, c, t in zip(
                    d["steps"], d["wall_s"], d[f"finish_rate_{car}"], d[f"race_time_{car}_s"],
                    strict=True,
                )
            )
            lines.append(f"| {r['seed']} | {car} | {points} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", nargs="+", default=[str(DEFAULT_CONFIG)])
    parser.add_argument("--seconds", type=float, default=180.0, help="wall budget per seed")
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--out", default="/tmp/f1_marl_bench_rl")
    parser.add_argument("--docs", action="store_true", help="refresh docs/benchmarks.md")
    args = parser.parse_args()
    configs = [Path(c) for c in args.config]
    for config in configs:
        if not config.is_file():
            parser.error(f"--config: no training config {config}")
    if len({c.stem for c in configs}) < len(configs):
        parser.error("--config: two configs of the same name")
    several = len(configs) > 1
    outs = {
        c: [Path(args.out) / (f"{c.stem}/seed_{s}" if several else f"seed_{s}")
            for s in range(args.seeds)]
        for c in configs
    }
    results: dict[Path, list[dict]] = {c: [] for c in configs}
    for seed in range(args.seeds):
        for config in configs:
            out = outs[config][seed]
            print(f"seed {seed}: {args.seconds:.0f} s of {config.name} into {out}", flush=True)
            results[config].append(run_seed(config, seed, args.seconds, out))
    for config in configs:
        default = config.resolve() == DEFAULT_CONFIG.resolve()
        key = "table" if default else config.stem
        name = "rl_learning_curves.png" if default else f"rl_learning_curves_{config.stem}.png"
        # the docs' figure only with --docs: a trial run must not replace a stored one
        fig = (ROOT / "docs" / "figures" if args.docs else Path(args.out)) / name
        figure(outs[config], fig, f"{config.name}, {args.seconds:.0f} s per seed")
        text = markdown(results[config], outs[config], run_header("scripts/bench_rl.py", sys.argv[1:]))
        if several:
            text += f"\n\nConfig `{config.name}`, interleaved with " + ", ".join(
                f"`{c.name}`" for c in configs if c != config
            ) + " (seed by seed)."
        text += f"\n\nFigure: `docs/figures/{name}`." if args.docs else f"\n\nFigure: `{fig}`."
        print(text)
        if args.docs:
            refresh_docs(ROOT / "docs" / "benchmarks.md", "bench_rl", key, text, "## RL training")
        print(f"figure {fig}")
    print(f"finished {time.strftime('%H:%M')}")


if __name__ == "__main__":
    main()
