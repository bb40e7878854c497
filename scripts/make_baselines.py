"""Regenerate the stored reference strategies in ``baselines/``.

Solves algorithm 1 (Nash, then the refined Stackelberg game with each car leading) on
the default scenario (built-in compact circuit, default mesh, B 0.5 s behind A),
writes ``baselines/<game>.npz``, replays every equilibrium in the environment and
writes the table of ``baselines/README.md``.

    python scripts/make_baselines.py                 # about 5 minutes on 2 cores
    python scripts/make_baselines.py --readme-only   # the table from the stored files
    python scripts/make_baselines.py --all           # and the three case studies

``--all`` also runs the case studies' sweeps (``envs/studies/*.toml``, into
``out/<study>/``, resumable: a rerun continues where it stopped) and writes
``baselines/studies/<study>.json`` and ``docs/figures/<study>.png`` from them (hours on
2 cores: the energy sweep is 11 Monza Nash games). ``--jobs`` sets the sweeps' processes.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

from f1_marl.env.replay import replay_solution
from f1_marl.fileio import atomic_write_text
from f1_marl.games.refine import solve_refined
from f1_marl.games.runner import baseline_name
from f1_marl.games.taxonomy import GameCosts, classify
from f1_marl.ocp.solution import Solution
from f1_marl.scenario import load_scenario
from f1_marl.studies.assemble import STUDIES, build_study

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "baselines"
#: The sweep each stored study is assembled from (case study 1 uses its own sweep).
STUDY_SWEEPS = {name: ROOT / "envs" / "studies" / f"{name}.toml" for name in STUDIES}
FILES = ("nash", "stackelberg_A_leads", "stackelberg_B_leads")


def solve_and_save() -> None:
    """Solve the refined set on the default scenario and store it."""
    scenario = load_scenario("default")
    t0 = time.perf_counter()

    def say(text: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {text}", flush=True)

    refined = solve_refined(scenario, progress=say)
    for kind, leader, sol in refined.games():
        sol.save(OUT / baseline_name(kind, leader))


def write_readme() -> None:
    """Replay the stored files and write baselines/README.md."""
    sols = {name: Solution.load(OUT / f"{name}.npz") for name in FILES}
    scenario = sols["nash"].scenario
    lap = {name: sol.lap_times() for name, sol in sols.items()}
    taxonomy = classify(
        GameCosts(
            nash=(lap["nash"]["A"], lap["nash"]["B"]),
            a_leads=(lap["stackelberg_A_leads"]["A"], lap["stackelberg_A_leads"]["B"]),
            b_leads=(lap["stackelberg_B_leads"]["A"], lap["stackelberg_B_leads"]["B"]),
        )
    )
    lines = [
        "# Reference strategies",
        "",
        "Equilibria of the default scenario (`envs/default.toml`: built-in compact circuit,",
        f"N = {scenario.mesh().n}, two identical f1-2025 cars, B 0.5 s behind A), stored as",
        "`Solution` files (`f1_marl.ocp.solution`: `.npz` with a JSON metadata entry). For RL",
        "they are reference opponents and targets: "
        '`f1_marl.drivers.policies.load_baseline("nash")`',
        'gives the solution, `ReplayPolicy(solution, "A")` plays car A\'s equilibrium',
        "controls in the environment's physical action mode (open loop: it reproduces the",
        "equilibrium against the other car's equilibrium strategy, from the solution's start",
        "state, `f1_marl.drivers.policies.start_of`). Regenerate with `python",
        "scripts/make_baselines.py` (algorithm 1: Nash, then each car leading a refined",
        f"Stackelberg game); table made {time.strftime('%Y-%m-%d')} on the 2-core sandbox.",
        "",
        "| file | game | lap A [s] | lap B [s] | exploitability A / B [ms] | "
        "replay lap error [s] | replay max \\|v\\| error [m/s] | projections |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, sol in sols.items():
        replay = replay_solution(sol)
        ex = sol.meta.get("exploitability_s") or {}
        exs = " / ".join(f"{ex[c] * 1e3:.3f}" if ex.get(c) is not None else "-" for c in "AB")
        leader = sol.meta.get("leader")
        game = "Nash" if sol.kind == "nash" else f"Stackelberg, {leader} leads"
        lines.append(
            f"| `{name}.npz` | {game} | {lap[name]['A']:.4f} | {lap[name]['B']:.4f} | {exs} | "
            f"{replay['lap_time_error_s']:.1e} | {replay['max_abs_v_error']:.1e} | "
            f"{replay['projections']} |"
        )
    lines += [
        "",
        "*exploitability*: the best lap gain of the car's best response to the other car's",
        "strategy (`f1_marl.games.verify`, from the thorough starts); for a Stackelberg leader it need",
        "not vanish. Every leader is at or below its Nash lap (algorithm 1).",
        "",
        f"Taxonomy of the set (appendix B): **{taxonomy.case}**: {taxonomy.explanation}.",
    ]
    old = (OUT / "README.md").read_text() if (OUT / "README.md").is_file() else ""
    kept = old[old.index("\n## RL baselines") :] if "\n## RL baselines" in old else ""
    atomic_write_text(OUT / "README.md", "\n".join(lines) + "\n" + kept)  # rl_baselines.py
    print("\n".join(lines))


def run_studies(out: Path, jobs: int) -> None:
    """Every case study: its sweep into ``out/<study>`` (the CLI, resumable), then the
    stored results and figure from it."""
    for name, spec in STUDY_SWEEPS.items():
        folder = out / name
        cmd = [sys.executable, "-m", "f1_marl.cli", "sweep", str(spec), "--out", str(folder),
               "--jobs", str(jobs)]
        print("$", " ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)
        json_out = OUT / "studies" / f"{name}.json"
        figure = ROOT / "docs" / "figures" / f"{name}.png"
        build_study(name, folder, json_out, figure)
        print(f"wrote {json_out} and {figure}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--readme-only", action="store_true")
    parser.add_argument("--all", action="store_true", help="also the three case studies")
    parser.add_argument("--out", default=str(ROOT / "out"), help="the studies' sweep folders")
    parser.add_argument("--jobs", type=int, default=2, help="the studies' sweep processes")
    args = parser.parse_args()
    if not args.readme_only:
        solve_and_save()
    write_readme()
    if args.all:
        run_studies(Path(args.out), args.jobs)


if __name__ == "__main__":
    main()
