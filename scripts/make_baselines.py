"""Regenerate the stored reference strategies in ``baselines/``.

Solves algorithm 1 (Nash, then the refined Stackelberg game with each car leading) on
the default scenario (built-in compact circuit, default mesh, B 0.5 s behind A),
replays every equilibrium in the environment, races each against scripted opponents,
and writes ``baselines/<game>.npz`` and the table of ``baselines/README.md``.

    python scripts/make_baselines.py            # about 5 minutes on 2 cores
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from f1_marl.evaluation import evaluate_policies, replay_solution
from f1_marl.games.refine import solve_refined
from f1_marl.policies import CenterlinePolicy, ReplayPolicy, start_of
from f1_marl.scenario import load_scenario

OUT = Path(__file__).resolve().parents[1] / "baselines"


def main() -> None:
    scenario = load_scenario("default")
    t0 = time.perf_counter()

    def say(text: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {text}", flush=True)

    refined = solve_refined(scenario, progress=say)
    rows = []
    for kind, leader, sol in refined.games():
        name = "nash" if leader is None else f"stackelberg_{leader}_leads"
        sol.save(OUT / f"{name}.npz")
        replay = replay_solution(sol)
        vs_scripted = {}
        for car in scenario.car_names:
            others = {c: CenterlinePolicy(scenario, c) for c in scenario.car_names if c != car}
            result = evaluate_policies(
                {car: ReplayPolicy(sol, car), **others},
                scenario=scenario,
                episodes=1,
                reset_options={"start": start_of(sol)},
            )
            vs_scripted[car] = result["cars"][car]["mean_lap_time_s"]
        rows.append(
            {
                "file": f"{name}.npz",
                "game": kind,
                "leader": leader,
                "lap_time_s": sol.lap_times(),
                "exploitability_s": sol.meta.get("exploitability_s"),
                "replay_lap_time_error_s": replay["lap_time_error_s"],
                "replay_max_abs_v_error": replay["max_abs_v_error"],
                "replay_projections": replay["projections"],
                "lap_vs_scripted_s": vs_scripted,
            }
        )
        print(json.dumps(rows[-1]))
    write_readme(rows, scenario, refined.classification)


def write_readme(rows: list[dict], scenario, classification) -> None:
    """The README of baselines/ with the table of this run."""
    lines = [
        "# Reference strategies",
        "",
        "Equilibria of the default scenario (`envs/default.toml`: built-in compact circuit,",
        f"N = {scenario.mesh().n}, two identical f1-2025 cars, B 0.5 s behind A), stored as",
        "`Solution` files (`f1_marl.ocp.solution`, `.npz` + JSON metadata) for RL:",
        'replay one with `f1_marl.policies.ReplayPolicy(load_baseline("nash"), "A")` as a',
        "reference opponent, or race a learned policy against it. Regenerate with",
        "`python scripts/make_baselines.py` (algorithm 1: Nash, then each car leading a",
        f"refined Stackelberg game); made {time.strftime('%Y-%m-%d')} on the 2-core sandbox.",
        "",
        "| file | game | lap A [s] | lap B [s] | exploitability A / B [ms] | replay error [s] | "
        "replay projections | lap vs scripted A / B [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ex = r["exploitability_s"] or {}
        exs = " / ".join(f"{ex[c] * 1e3:.3f}" if ex.get(c) is not None else "-" for c in ("A", "B"))
        game = r["game"] if r["leader"] is None else f"Stackelberg, {r['leader']} leads"
        vs = r["lap_vs_scripted_s"]
        lines.append(
            f"| `{r['file']}` | {game} | {r['lap_time_s']['A']:.3f} | {r['lap_time_s']['B']:.3f} "
            f"| {exs} | {r['replay_lap_time_error_s']:.1e} | {r['replay_projections']} | "
            f"{vs['A']:.3f} / {vs['B']:.3f} |"
        )
    lines += [
        "",
        "*lap vs scripted*: the car replays its equilibrium strategy while the other car is",
        "driven by `CenterlinePolicy` (a scripted driver on the centerline): its lap in that",
        "race. *exploitability*: the best lap gain of the car's best response to the other",
        "(`f1_marl.games.verify`; for a Stackelberg leader it need not vanish).",
    ]
    if classification is not None:
        lines += [
            "",
            f"Taxonomy of the set (appendix B): **{classification.case}**: "
            f"{classification.explanation}.",
        ]
    (OUT / "README.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
