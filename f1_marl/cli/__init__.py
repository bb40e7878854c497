"""Command line: ``f1-marl solve ...``, ``f1-marl replay ...``, ``f1-marl track ...``.

Every command works with no arguments on the built-in default scenario
(``envs/default.toml``: two cars on the compact circuit). With ``--json`` the last line
printed is one JSON object (progress lines come before it).

This module assembles the parser and runs a command (:func:`main`); each command group
is its own module: ``solve``, ``replay``, ``track``, ``sweep``, ``rl`` (train,
evaluate, exploit) and ``study``; ``arguments`` holds the argparse types, ``output``
the progress printer and the error line.
"""

from __future__ import annotations

import argparse
import sys

from f1_marl.cli import replay as cli_replay
from f1_marl.cli import rl as cli_rl
from f1_marl.cli import solve as cli_solve
from f1_marl.cli import study as cli_study
from f1_marl.cli import sweep as cli_sweep
from f1_marl.cli import track as cli_track
from f1_marl.cli.output import fail
from f1_marl.cli.replay import cmd_replay
from f1_marl.cli.solve import GAMES, check_solve_arguments, cmd_solve, scenario_from_args
from f1_marl.cli.sweep import cmd_sweep
from f1_marl.cli.track import cmd_track
from f1_marl.errors import F1MarlError, SolverError
from f1_marl.fileio import dumps_strict

__all__ = ["GAMES", "cmd_replay", "cmd_solve", "cmd_sweep", "cmd_track", "main"]
#: the solve's scenario from its parsed arguments, by its former name here
_scenario = scenario_from_args


def _parser() -> argparse.ArgumentParser:
    """The ``f1-marl`` parser: every command group's subcommands."""
    parser = argparse.ArgumentParser(prog="f1-marl", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    cli_solve.add_parser(sub)
    cli_replay.add_parser(sub)
    cli_track.add_parser(sub)
    cli_sweep.add_parser(sub)
    cli_rl.add_parsers(sub)  # train, evaluate, exploit
    cli_study.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``f1-marl``."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "solve":
        check_solve_arguments(parser, args)
    if args.command == "exploit":
        cli_rl.check_exploit_arguments(parser, args)
    handlers = {"solve": cmd_solve, "replay": cmd_replay, "track": cmd_track,
                "sweep": cmd_sweep, "train": cli_rl.cmd_train,
                "evaluate": cli_rl.cmd_evaluate, "exploit": cli_rl.cmd_exploit,
                "study": cli_study.cmd_study}
    try:
        result = handlers[args.command](args)
    except KeyboardInterrupt:  # Ctrl-C: stop, record nothing, no traceback
        print("f1-marl: interrupted; the unfinished work was not saved", file=sys.stderr)
        return 130
    except SolverError as exc:
        # IPOPT did not converge: exit 2 (README); options IPOPT refused: input, exit 1
        refused = exc.status == "Invalid_Option"
        text = str(exc).split("; the last iterate is kept in error.")[0]
        return fail(args, text, exc.status, 1 if refused else 2)
    except (F1MarlError, ValueError, FileNotFoundError) as exc:
        return fail(args, str(exc), getattr(exc, "status", None), 1)
    except OSError as exc:  # any other file system error: named, no traceback
        where = f"{exc.filename}: " if exc.filename else ""
        return fail(args, f"{where}{exc.strerror or exc}", "error", 1)
    if getattr(args, "json", False):
        print(dumps_strict(result))
    done = result if isinstance(result, dict) else {}
    if done.get("interrupted"):  # Ctrl-C during training: the checkpoint was saved
        print("f1-marl: interrupted; resume with --resume", file=sys.stderr)
        return 130
    # 2: the solve did not converge, a game converged but failed its verification, or a
    # replay did not reproduce its solution
    ok = (
        done.get("converged", True)
        and done.get("verified") is not False
        and done.get("consistent") is not False
    )
    return 0 if ok else 2
