"""The RL table of ``baselines/README.md``: every stored policy pair evaluated next to
the equilibria, with both exploitability measures, and the figure of the self-play
pair against the Nash replay (speed, line, time lost along the lap).

    python scripts/rl_baselines.py                  # about 10 minutes on 2 cores
    python scripts/rl_baselines.py --rl-steps 0     # no RL best responses (faster)

Every row is also one command (printed in the table), e.g.
``f1-marl evaluate --policy A=ppo:baselines/ppo-selfplay --policy B=ppo:baselines/ppo-selfplay``.
Results go to ``baselines/rl_table.json`` (the table's numbers), the block between the
``rl_baselines`` markers of ``baselines/README.md`` (section "RL baselines") and
``docs/figures/rl_selfplay_vs_nash.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from f1_marl.benchmarking import refresh_docs
from f1_marl.drivers.exploit import ExploitError, open_loop_regret
from f1_marl.drivers.policies import load_baseline, start_of
from f1_marl.drivers.policy_eval import evaluate_drivers, race_env, race_once
from f1_marl.drivers.specs import resolve_all
from f1_marl.fileio import atomic_write_text, dumps_strict
from f1_marl.rl.curves import plot_against_solution
from f1_marl.rl.exploit import approximate_exploitability
from f1_marl.rl.saved import read_meta, read_scenario
from f1_marl.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
BASE = ROOT / "baselines"
#: (row name, {car: spec}, scenario: None = default, else a model folder)
ROWS = (
    ("Nash vs Nash", {"A": "nash", "B": "nash"}, None),
    ("Stackelberg A leads (refined)", {"A": "refined:A", "B": "refined:A"}, None),
    ("scripted centerline pair", {"A": "centerline", "B": "centerline"}, None),
    ("scripted racing-line pair", {"A": "racingline", "B": "racingline"}, None),
    ("PPO self-play, plan map",
     {"A": "ppo:baselines/ppo-plan-selfplay", "B": "ppo:baselines/ppo-plan-selfplay"}, None),
    ("Nash A vs PPO B, plan map", {"A": "nash", "B": "ppo:baselines/ppo-plan-vs-nash"}, None),
    ("PPO self-play, racing map (no plan given)",
     {"A": "ppo:baselines/ppo-selfplay", "B": "ppo:baselines/ppo-selfplay"}, None),
    ("SAC single car A, plan map", {"A": "sac:baselines/sac-single"}, "baselines/sac-single"),
)
#: the stored two-car models, each as car B behind every car A of CROSS_A
TWO_CAR_MODELS = ("ppo:baselines/ppo-plan-selfplay", "ppo:baselines/ppo-plan-vs-nash",
                  "ppo:baselines/ppo-selfplay")
CROSS_A = ("nash", "racingline", "centerline", *TWO_CAR_MODELS)


def _say(t0: float):
    def say(text: str) -> None:
        print(f"[{time.perf_counter() - t0:7.1f} s] {text}", flush=True)

    return say


def evaluate_row(name, specs, where, episodes, rl_steps, say) -> dict | None:
    """Evaluation, open-loop regret per learned car and (optionally) the RL measure."""
    folders = [s.split(":", 1)[1] for s in specs.values() if s.startswith(("ppo:", "sac:"))]
    if any(not (ROOT / f / "meta.json").is_file() for f in folders):
        say(f"{name}: model folder missing, row skipped")
        return None
    scenario = read_scenario(ROOT / where) if where else load_scenario("default")
    drivers = resolve_all(specs, scenario, progress=say)
    result = evaluate_drivers(drivers, scenario, episodes=episodes, seed=0, progress=None)
    row = {"name": name, "specs": specs, "scenario": where or "default", "eval": result}
    row["regret"], row["approx"] = {}, {}
    for car, spec in specs.items():
        if not spec.startswith(("ppo:", "sac:")):
            continue  # the equilibria's own regret: f1-marl exploit (README table above)
        try:
            row["regret"][car] = open_loop_regret(drivers, car, scenario, progress=None)["gain_s"]
        except ExploitError as exc:
            say(f"{name}: no open-loop regret of {car} ({exc})")
            row["regret"][car] = None
        if rl_steps and spec.startswith("ppo:") and len(specs) > 1:
            approx = approximate_exploitability(
                drivers, car, scenario, specs=specs, steps=rl_steps, seeds=(0, 1, 2), progress=None
            )
            row["approx"][car] = {
                "gain_s": approx["gain_s"],
                "seeds": [s["gain_s"] for s in approx["seeds"]],
                "closed_loop_vs_open_loop": approx["closed_loop_vs_open_loop"],
            }
    row["training"] = {
        f: {k: read_meta(ROOT / f).get(k) for k in ("steps", "wall_s")} for f in folders
    }
    say(
        f"{name}: "
        + ", ".join(
            f"{c} {r['finish_rate']:.0%} {r['mean_lap_time_s']:.3f} s"
            for c, r in result["cars"].items()
        )
    )
    return row


def _missing(value) -> bool:
    return value is None or (isinstance(value, float) and math.isnan(value))


def _gain(value) -> str:
    """A gain: ms below a second, else seconds; n/a when there is none."""
    if _missing(value):
        return "n/a"
    return f"{value * 1e3:.3f} ms" if value < 1.0 else f"{value:.2f} s"


def table(rows: list[dict]) -> str:
    """The markdown table of the rows."""
    lines = [
        "| pair | finish A / B | lap A / B [s] (95 % CI) | gap to Nash A / B [s] | wins A / B "
        "| collisions / overtakes | open-loop regret | RL best-response gain "
        "| training (steps, wall) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        cars = row["eval"]["cars"]

        def each(fmt, cars=cars):
            return " / ".join(fmt(c, r) for c, r in cars.items())

        def lap(c, r):
            ci = r["lap_time_ci95_s"]
            half = f" +- {(ci[1] - ci[0]) / 2:.3f}" if ci else ""
            mean = r["mean_lap_time_s"]
            return "-" if _missing(mean) else f"{mean:.3f}{half}"

        def finish(c, r):
            return f"{r['finish_rate']:.0%}"

        def gap(c, r):
            g = r.get("gap_to_nash_s")
            return "-" if _missing(g) else f"{g:+.3f}"

        def approx(c, a):
            if _missing(a["gain_s"]):
                return f"{c}: no response finished its races as often as the policy"
            loop = " (closed vs open loop)" if a["closed_loop_vs_open_loop"] else ""
            return f"{c} {_gain(a['gain_s'])}{loop}"

        regret = ", ".join(f"{c} {_gain(v)}" for c, v in row["regret"].items()) or "-"
        gains = ", ".join(approx(c, a) for c, a in row["approx"].items()) or "-"
        training = (
            "; ".join(
                f"{t['steps'] / 1e6:.1f} M, {t['wall_s'] / 60:.0f} min"
                for t in row["training"].values()
            )
            or "-"
        )
        coll = sum(r["collisions"] for r in cars.values())
        over = sum(r["overtakes"] for r in cars.values())
        lines.append(
            f"| {row['name']} | {each(finish)} | {each(lap)} "
            f"| {each(gap)} | {each(lambda c, r: str(r['wins']))} | {coll} / {over} | {regret} "
            f"| {gains} | {training} |"
        )
    return "\n".join(lines)


def cross_table(episodes: int, say) -> list[dict]:
    """Every stored two-car model as car B behind every driver of CROSS_A as car A (the
    open-loop ``nash`` replay cannot avoid a car, so it is an opponent only ahead):
    B's finish rate and lap, seeds 100 .. (not the table's)."""
    scenario = load_scenario("default")
    out = []
    for b in TWO_CAR_MODELS:
        if not (ROOT / b.split(":", 1)[1] / "meta.json").is_file():
            continue
        for a in CROSS_A:
            if a.startswith("ppo:") and not (ROOT / a.split(":", 1)[1] / "meta.json").is_file():
                continue
            drivers = resolve_all({"A": a, "B": b}, scenario, progress=say)
            cars = evaluate_drivers(drivers, scenario, episodes=episodes, seed=100,
                                    reference=False)["cars"]
            out.append({"A": a, "B": b, "finish_B": cars["B"]["finish_rate"],
                        "lap_B_s": cars["B"]["mean_lap_time_s"],
                        "finish_A": cars["A"]["finish_rate"], "retired_B": cars["B"]["retired"]})
            say(f"cross: A={a} B={b}: B {cars['B']['finish_rate']:.0%}, A "
                f"{cars['A']['finish_rate']:.0%}")
    return out


def cross_markdown(rows: list[dict]) -> str:
    """The cross-table as markdown: B's finish rate (and lap) per (A, B) pair."""
    if not rows:
        return ""
    models = list(dict.fromkeys(r["B"] for r in rows))
    opponents = list(dict.fromkeys(r["A"] for r in rows))
    cell = {(r["A"], r["B"]): r for r in rows}
    lines = ["| car A \\ car B | " + " | ".join(f"`{m}`" for m in models) + " |",
             "|---|" + "---|" * len(models)]
    for a in opponents:
        cells = []
        for m in models:
            r = cell.get((a, m))
            lap = "" if r is None or _missing(r["lap_B_s"]) else f", {r['lap_B_s']:.2f} s"
            cells.append("-" if r is None else f"{r['finish_B']:.0%}{lap}")
        lines.append(f"| `{a}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(say) -> dict | None:
    """The plan-map self-play pair raced from the Nash start, against the Nash replay."""
    folder = BASE / "ppo-plan-selfplay"
    if not (folder / "meta.json").is_file():
        return None
    scenario = load_scenario("default")
    nash = load_baseline("nash")
    drivers = resolve_all({"A": f"ppo:{folder}", "B": f"ppo:{folder}"}, scenario)
    env = race_env(drivers, scenario)
    runs = race_once(drivers, env, 0, starts=start_of(nash, ["A", "B"]))
    path = ROOT / "docs" / "figures" / "rl_selfplay_vs_nash.png"
    segments = plot_against_solution(runs, nash, env.model.s, path,
                                     label="PPO self-play (plan map)")
    say(f"saved {path}")
    return {
        c: {"lap_s": r.lap_time_s, "retired": r.retired, "segments": segments[c]}
        for c, r in runs.items()
    }


def readme_block(out: dict, argv: list[str]) -> str:
    """The block of baselines/README.md: the table, its date and command."""
    rows = out["rows"]
    episodes = rows[0]["eval"]["episodes"] if rows else 0
    command = "python scripts/rl_baselines.py " + " ".join(argv)
    cross = cross_markdown(out.get("cross", []))
    cross_text = (
        "\n\nEvery stored two-car model as car B behind each car A (finish rate of B and its "
        "mean lap; 10 episodes from seed 100, not the table's):\n\n" + cross
        if cross else ""
    )
    return (
        f"Made {out['date']} UTC on the 2-core sandbox with `{command.strip()}` "
        f"({episodes} seeded episodes per row; numbers in `baselines/rl_table.json`).\n\n"
        + table(rows) + cross_text
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--rl-steps", type=int, default=300_000, help="per seed; 0: skip")
    parser.add_argument("--cross-episodes", type=int, default=10,
                        help="episodes per pair of the cross-table; 0: skip")
    parser.add_argument(
        "--readme-only", action="store_true", help="rewrite the README block from rl_table.json"
    )
    args = parser.parse_args()
    os.chdir(ROOT)  # the specs name the model folders relative to the repository
    say = _say(time.perf_counter())
    if args.readme_only:
        out = json.loads((BASE / "rl_table.json").read_text())
    else:
        rows = [
            r
            for r in (evaluate_row(*spec, args.episodes, args.rl_steps, say) for spec in ROWS)
            if r
        ]
        out = {
            "date": time.strftime("%Y-%m-%d %H:%M"),
            "argv": sys.argv[1:],
            "rows": rows,
            "cross": cross_table(args.cross_episodes, say) if args.cross_episodes else [],
        }
        # the table first: a failing figure must not lose the rows' minutes of work
        atomic_write_text(BASE / "rl_table.json", dumps_strict(out, indent=1))
        out["figure"] = figure(say)
        atomic_write_text(BASE / "rl_table.json", dumps_strict(out, indent=1))
    block = readme_block(out, out.get("argv", sys.argv[1:]))
    refresh_docs(BASE / "README.md", "rl_baselines", "table", block, "## RL baselines")
    print(block)
    print(json.dumps(out.get("figure"), indent=1, default=str))


if __name__ == "__main__":
    main()
