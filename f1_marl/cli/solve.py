"""The ``solve`` command of ``f1-marl``: a single-car problem or a game on a scenario,
run by :func:`f1_marl.games.runner.run_game`; its solution files, figures and summary."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from f1_marl import plotting
from f1_marl.checks import failed_checks, solution_checks
from f1_marl.cli.arguments import checked, ipopt_option, with_ipopt
from f1_marl.cli.output import progress_printer
from f1_marl.errors import InvalidParameterError, OutputPathError, ScenarioError
from f1_marl.fileio import check_writable_dir, file_part, folder_lock, inside
from f1_marl.games.options import GameOptions
from f1_marl.games.registry import game_names
from f1_marl.games.response import ResponseSolvers
from f1_marl.games.runner import run_game
from f1_marl.games.verify import combined_verdict
from f1_marl.ocp.solver import LINEAR_SOLVER, SolverOptions, game_solver_options
from f1_marl.scenario import MODELS, START_MODES, Scenario, load_scenario, on_preset
from f1_marl.validation import finite_number, positive_number, whole_number

GAMES = game_names()


def _energy_target(text: str) -> tuple[str, float]:
    car, sep, value = text.partition("=")
    try:
        if not sep or not car:
            raise ValueError
        return car, finite_number(float(value), "MJ") * 1e6
    except (ValueError, InvalidParameterError):
        raise argparse.ArgumentTypeError(
            f"wants CAR=MJ with a finite number of MJ (e.g. B=-1.0), got {text!r}"
        ) from None


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``solve`` on the ``f1-marl`` parser."""
    solve = sub.add_parser("solve", help="solve a single-car problem or a game")
    solve.add_argument("game", choices=GAMES, help="what to solve")
    solve.add_argument("--scenario", default="default", help="scenario name or TOML path")
    solve.add_argument("--track", help="track name or path (overrides the scenario's)")
    solve.add_argument(
        "--preset", help="vehicle preset of every car, e.g. f1-2026 (overrides the scenario's)"
    )
    solve.add_argument(
        "--model",
        choices=sorted(MODELS),
        help="interaction model of every car: 'paper' (the paper's wake, whole-envelope "
        "grip loss, time collision ellipse) or 'preset' (the presets' own, the default)",
    )
    solve.add_argument(
        "--start",
        choices=START_MODES,
        help="start of the lap: 'common' (every car at the first car's solo flying-lap "
        "start speed; the default for 2+ cars), 'flying' (each car's own end of lap; the "
        "default for one car) or 'fixed' (the scenario's v_init, y_init, phi_init)",
    )
    solve.add_argument(
        "--n",
        type=checked(whole_number, minimum=10),
        help="mesh size N (default: the track's rule)",
    )
    solve.add_argument(
        "--gap",
        type=checked(finite_number),
        help="initial gap time [s]: car i starts i*GAP after the first car (negative: "
        "the last car ahead, at the first car's start time)",
    )
    solve.add_argument("--leader", help="leader of a Stackelberg game (default: first car)")
    solve.add_argument("--car", help="the car of a single-car solve (default: first car)")
    solve.add_argument(
        "--energy-target",
        type=_energy_target,
        action="append",
        default=[],
        metavar="CAR=MJ",
        help="battery change over the lap, per car [MJ]",
    )
    solve.add_argument(
        "--eps",
        type=checked(positive_number),
        nargs="+",
        help="Scholtes relaxation schedule of the KKT games (each > 0)",
    )
    solve.add_argument("--no-verify", action="store_true", help="skip the exploitability check")
    solve.add_argument(
        "--jobs",
        type=checked(whole_number, minimum=1),
        help="games: processes for the best responses' starts (default: the core count; "
        "the same result as 1)",
    )
    solve.add_argument(
        "--kkt",
        action="store_true",
        help="nash: always solve the KKT game, even when the start point is a fixed point "
        "of the best responses that passes the verification and replays (by default that "
        "fixed point is the result, without building the game NLP)",
    )
    solve.add_argument(
        "--start-fixed-point",
        action="store_true",
        help=argparse.SUPPRESS,  # the default since 2026-12-20 (--kkt turns it off)
    )
    solve.add_argument("--linear-solver", default=LINEAR_SOLVER, help="IPOPT linear solver")
    solve.add_argument(
        "--ipopt",
        type=ipopt_option,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a raw IPOPT option of every solve (repeatable), e.g. --ipopt tol=1e-9",
    )
    solve.add_argument(
        "--max-iter",
        type=checked(whole_number, minimum=0),
        help="IPOPT's iteration limit of every solve (default: the solver options')",
    )
    solve.add_argument(
        "--checks",
        action="store_true",
        help="add each car's solution checks (energy end conditions, friction ellipses, "
        "corners; f1_marl.checks) to the summary",
    )
    solve.add_argument("--out", default="out", help="output folder (solution .npz and .png)")
    solve.add_argument(
        "--force",
        action="store_true",
        help="replace a result of the same name already in --out (refused without it)",
    )
    solve.add_argument("--no-plot", action="store_true", help="do not save a figure")
    solve.add_argument("--quiet", action="store_true", help="no progress output")
    solve.add_argument("--json", action="store_true", help="end with one JSON line")


def check_solve_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse (argparse's usage error, exit 2) an option the chosen game would ignore."""
    only = {
        "--leader": (args.leader, ("stackelberg",)),
        "--car": (args.car, ("single",)),
        "--eps": (args.eps, ("nash", "stackelberg", "refined")),
        "--jobs": (args.jobs, ("nash", "stackelberg", "refined", "ibr")),
        "--start-fixed-point": (args.start_fixed_point or None, ("nash",)),
        "--kkt": (args.kkt or None, ("nash",)),
    }
    for option, (value, games) in only.items():
        if value is not None and args.game not in games:
            parser.error(
                f"argument {option}: only for {', '.join(games)}, not for {args.game!r}"
            )


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario of ``f1-marl solve``: ``--scenario`` with ``--track``, ``--n``,
    ``--start``, ``--preset``, ``--model``, ``--gap`` [s] and ``--energy-target`` [MJ]
    applied (the model after the preset: ``--preset f1-2025 --model paper`` is the 2025
    car with the paper's interaction)."""
    changes: dict[str, Any] = {}
    if args.track:
        changes["track"] = args.track
    if args.n:
        changes["mesh_n"] = args.n
    if getattr(args, "start", None):
        changes["start"] = args.start
    scenario = load_scenario(args.scenario, **changes)
    if args.preset:
        scenario = on_preset(scenario, args.preset)
    if getattr(args, "model", None):
        scenario = load_scenario(scenario, model=args.model)
    if args.gap is not None:
        try:
            scenario = scenario.with_gap(args.gap)
        except ScenarioError as exc:
            raise ScenarioError(f"--gap {args.gap:g}: {exc}") from None
    for car, target in args.energy_target:
        flag = f"--energy-target {car}={target / 1e6:g}"
        try:
            spec = scenario.car(car)
            # the solver starts every car at E_b0: the env's reset range is narrowed to
            # the starts from which the target is reachable (dropped if there is none)
            scenario = scenario.with_car(
                car, dE_b_target=target, E_b0_range=_reachable_range(spec, target)
            )
        except ScenarioError as exc:
            raise ScenarioError(f"{flag}: {exc}") from None
    return scenario


def _reachable_range(spec, target: float) -> tuple[float, float] | None:
    """The part of ``spec``'s reset range ``E_b0_range`` [J] from which a lap can end
    ``target`` [J] later inside [0, E_b_max]; None when the car has no range or no
    start of it can."""
    if spec.E_b0_range is None:
        return None
    lo = max(spec.E_b0_range[0], -target, 0.0)
    hi = min(spec.E_b0_range[1], spec.params.E_b_max - target, spec.params.E_b_max)
    return (lo, hi) if lo <= hi else None


def _summary(solution, path: Path, checks: bool = False) -> dict[str, Any]:
    stats = solution.stats
    out = {
        "game": solution.kind,
        "leader": solution.meta.get("leader"),
        "status": solution.status,
        "converged": bool(solution.converged),
        "lap_time_s": solution.lap_times(),
        "solve_s": stats.get("solve_s"),
        "build_s": stats.get("build_s"),
        "iterations": stats.get("iterations"),
        "n_var": stats.get("n_var"),
        "n_con": stats.get("n_con"),
        "solution": str(path),
    }
    if "exploitability_s" in solution.meta:
        out["exploitability_s"] = solution.meta["exploitability_s"]
    if solution.kind != "single":  # True, False (status not_verified) or None (unchecked)
        out["verified"] = solution.meta.get("verified")
    if "total_s" in stats:
        out["total_s"] = stats["total_s"]
    if checks:
        mesh = solution.scenario.mesh()
        out["checks"] = {n: solution_checks(car, mesh) for n, car in solution.cars.items()}
        out["checks_failed"] = {n: failed_checks(c) for n, c in out["checks"].items()}
    return out


def _save(solution, out: Path, stem: str, plot: bool, say) -> Path:
    path = solution.save(inside(out, f"{stem}.npz"))
    say(f"saved {path}")
    if plot:
        try:
            fig_path = inside(out, f"{stem}.png")
            if len(solution.cars) > 1:
                plotting.plot_game(solution, path=fig_path)
            else:
                plotting.plot_solution(solution, path=fig_path)
            say(f"saved {fig_path}")
        except ImportError as exc:
            say(f"no figure ({exc}); install the 'plot' extra for figures")
    return path


def _check_targets(out: Path, stem: str, results: list[str], force: bool) -> None:
    """Refuse, before solving, a folder standing where a result file ``stem*.npz`` or
    ``stem*.png`` is to be written, and (unless ``force``) a finished result: a file
    of ``results`` (names in ``out``; a name ending in ``*`` a prefix) already there."""
    for entry in out.iterdir():
        if entry.name.startswith(stem) and entry.suffix in (".npz", ".png") and entry.is_dir():
            raise OutputPathError(f"{entry}: is a folder where a result file is to be written")
    if force:
        return
    for name in results:
        inside(out, name.rstrip("*") or ".")
        found = sorted(out.glob(name)) if name.endswith("*") else [out / name]
        for path in found:
            if path.is_file():
                raise OutputPathError(
                    f"{path}: a finished result is already there; pass --force to replace "
                    "it, or --out another folder"
                )


def _print_result(summary: dict[str, Any], say) -> None:
    laps = ", ".join(f"{car} {t:.3f} s" for car, t in summary["lap_time_s"].items())
    say(
        f"{summary['game']}{' (leader ' + summary['leader'] + ')' if summary.get('leader') else ''}"
        f": {summary['status']}, laps {laps}"
    )
    if "exploitability_s" in summary:
        say(
            "exploitability: "
            + ", ".join(
                f"{c} {v * 1e3:.3f} ms" if v is not None else f"{c} n/a"
                for c, v in summary["exploitability_s"].items()
            )
        )


def cmd_solve(args: argparse.Namespace) -> dict[str, Any]:
    """Run ``f1-marl solve GAME``; returns the JSON summary. A result file of the same
    name already in ``--out`` is refused unless ``--force``; one solve per folder at a
    time (its lock)."""
    scenario = scenario_from_args(args)
    out = check_writable_dir(args.out)  # before the solve, not after it
    with folder_lock(out, f"f1-marl solve {args.game}"):
        return _solve_into(args, scenario, out)


def _solve_into(args: argparse.Namespace, scenario: Scenario, out: Path) -> dict[str, Any]:
    """The solve of ``cmd_solve``, with ``out``'s lock held."""
    from dataclasses import replace

    say = progress_printer(args.quiet)
    stem = f"{args.game}_{file_part(Path(scenario.track_name).stem, 'track')}"
    if args.game == "stackelberg":
        results = [f"{stem}_{scenario.car(scenario.car_or_first(args.leader)).name}.npz"]
    elif args.game == "refined":
        results = [f"{stem}_*.npz"]
    else:
        results = [f"{stem}.npz"]
    _check_targets(out, stem, results, args.force)
    car_opts = with_ipopt(
        SolverOptions(linear_solver=args.linear_solver), args.ipopt, args.max_iter
    )
    say(
        f"scenario {scenario.name!r} on {scenario.track_name!r}, N = {scenario.mesh().n}, "
        f"cars {', '.join(f'{c.name} (t0 {c.t_init:+.2f} s)' for c in scenario.cars)}"
    )
    if args.game == "single":
        car = scenario.car_or_first(args.car)
        solution = run_game(
            "single", scenario, car=car, car_options=replace(car_opts, verbose=not args.quiet),
            raise_on_failure=True,
        ).solution
        summary = _summary(solution, _save(solution, out, stem, not args.no_plot, say), args.checks)
        energy = solution.cars[car].energy_summary()
        say(
            f"energy: fuel {energy['E_f'] / 1e6:.2f} MJ, battery {energy['dE_b'] / 1e6:+.3f} MJ, "
            f"K2ES {energy['E_K2ES'] / 1e6:.2f} MJ; {summary['iterations']} iterations, "
            f"IPOPT {summary['solve_s']:.2f} s, build {summary['build_s']:.2f} s"
        )
        summary["energy_J"] = {car: energy}
        _print_result(summary, say)
        return summary

    game_opts = GameOptions(
        verify=not args.no_verify,
        car_solver=car_opts,
        game_solver=with_ipopt(
            game_solver_options(linear_solver=args.linear_solver), args.ipopt, args.max_iter
        ),
        jobs=args.jobs or os.cpu_count() or 1,
        start_fixed_point=not args.kkt,
    )
    if args.eps:
        game_opts = replace(game_opts, eps_schedule=tuple(args.eps))
    if args.game == "ibr":
        result = run_game(
            "ibr", scenario, options=game_opts, progress=say, verify=not args.no_verify,
            solvers=ResponseSolvers(scenario, car_opts, say, game_opts.jobs),
        )
    else:
        leader = args.leader if args.game == "stackelberg" else None
        result = run_game(args.game, scenario, options=game_opts, leader=leader, progress=say)
    if args.game == "refined":
        games = []
        for part in result.parts:
            path = _save(part.solution, out, stem + part.label("_"), not args.no_plot, say)
            games.append(_summary(part.solution, path, args.checks))
            _print_result(games[-1], say)
        summary = dict(games[0])
        summary.update(game="refined", games=games, converged=all(g["converged"] for g in games))
        summary["verified"] = combined_verdict(g.get("verified") for g in games)
        taxonomy = result.taxonomy()
        if taxonomy is not None:
            summary["taxonomy"] = taxonomy
            say(f"taxonomy: {taxonomy['case']} ({taxonomy['explanation']})")
        return summary
    solution = result.solution
    if args.game == "stackelberg":
        stem += f"_{result.parts[0].leader}"
    summary = _summary(solution, _save(solution, out, stem, not args.no_plot, say), args.checks)
    _print_result(summary, say)
    return summary
