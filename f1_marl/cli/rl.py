"""The RL commands of ``f1-marl``: ``train``, ``evaluate``, ``exploit``.

torch and stable-baselines3 are imported only when a command needs them (training, a
learned policy, an RL best response).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from f1_marl.cli.arguments import checked
from f1_marl.cli.output import progress_printer
from f1_marl.distributed.rllib_train import load_rllib_config, train_rllib
from f1_marl.drivers import exploit
from f1_marl.drivers.policy_eval import evaluate_drivers
from f1_marl.drivers.specs import policy_usage, resolve_all
from f1_marl.drivers.video import check_video_path, record_race
from f1_marl.rl.config import ConfigError, load_config
from f1_marl.rl.saved import read_scenario
from f1_marl.scenario import load_scenario
from f1_marl.validation import whole_number


def _wall(text: str) -> float:
    """--max-wall-s: a number of seconds > 0 (inf allowed: no budget)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"wants seconds > 0, got {text!r}") from None
    if math.isnan(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"wants seconds > 0, got {text!r}")
    return value


def _policy(text: str) -> tuple[str, str]:
    car, sep, spec = text.partition("=")
    if not sep or not car or not spec:
        raise argparse.ArgumentTypeError(
            f"--policy wants CAR=SPEC (e.g. A=nash, B=ppo:baselines/ppo-selfplay), got {text!r}"
        )
    return car, spec


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Register ``train``, ``evaluate`` and ``exploit`` on the ``f1-marl`` parser."""
    train = sub.add_parser("train", help="train an RL policy from a TOML config")
    train.add_argument("config", help="training config (e.g. baselines/configs/ppo-selfplay.toml)")
    train.add_argument("--out", required=True, help="output folder (the saved model folder)")
    train.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint")
    train.add_argument("--force", action="store_true",
                       help="clear the run already in OUT (its model, checkpoint, logs) first")
    train.add_argument("--steps", type=checked(whole_number, minimum=1),
                       help="total env-steps (overrides the config)")
    train.add_argument("--max-wall-s", type=_wall, help="wall-time budget [s] (overrides)")
    train.add_argument("--seed", type=checked(whole_number), help="seed (overrides the config)")
    train.add_argument("--engine", choices=("sb3", "rllib"), default="sb3",
                       help="stable-baselines3, or RLlib on Ray (extra 'distributed')")
    train.add_argument("--address", help="rllib: Ray cluster address (default: a local one)")
    train.add_argument("--quiet", action="store_true", help="no progress output")
    train.add_argument("--json", action="store_true", help="end with one JSON line")

    for name, text in (
        ("evaluate", "race one policy per car for K seeded episodes"),
        ("exploit", "exploitability of a car's policy against the others"),
    ):
        p = sub.add_parser(name, help=text)
        p.add_argument(
            "--policy",
            type=_policy,
            action="append",
            default=[],
            metavar="CAR=SPEC",
            help=f"one per car: {policy_usage()}",
        )
        p.add_argument(
            "--scenario",
            default="default",
            help="scenario name or TOML path, or a model folder (its training scenario)",
        )
        p.add_argument("--seed", type=checked(whole_number), default=0,
                       help="seed of the first episode")
        p.add_argument("--quiet", action="store_true", help="no progress output")
        p.add_argument("--json", action="store_true", help="end with one JSON line")
        if name == "evaluate":
            p.add_argument("--episodes", type=checked(whole_number, minimum=1), default=10,
                           help="episodes K")
            p.add_argument(
                "--no-reference", action="store_true", help="skip the Nash / solo reference laps"
            )
            p.add_argument("--video", metavar="FILE",
                           help="render the first episode into FILE (.gif, or .mp4 with "
                                "imageio-ffmpeg)")
        else:
            p.add_argument("--car", required=True, help="the car whose policy is exploited")
            p.add_argument("--method", choices=("nlp", "rl"), default="nlp")
            p.add_argument("--steps", type=checked(whole_number, minimum=1),
                           help=f"rl: env-steps per seed (default {RL_DEFAULTS['steps']})")
            p.add_argument("--seeds", type=checked(whole_number, minimum=1),
                           help=f"rl: number of seeds, >= 1 (default {RL_DEFAULTS['seeds']})")
            p.add_argument("--races", type=checked(whole_number, minimum=1),
                           help=f"rl: races of the training env (default {RL_DEFAULTS['races']})")
            p.add_argument("--out", help="rl: folder for the best responses")


#: defaults of the options of ``exploit --method rl`` (refused with --method nlp)
RL_DEFAULTS = {"steps": 200_000, "seeds": 3, "races": 16, "out": None}


def check_exploit_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Refuse (usage error, exit 2) an ``exploit`` option its method ignores; fill the
    rl options' defaults."""
    for name, default in RL_DEFAULTS.items():
        value = getattr(args, name)
        if value is not None and args.method != "rl":
            parser.error(f"argument --{name}: only for --method rl, not for {args.method!r}")
        setattr(args, name, default if value is None else value)


def _drivers(args: argparse.Namespace, say):

    folder = Path(args.scenario)
    if (folder / "scenario.json").is_file():  # a model folder: the scenario it trained on

        scenario = read_scenario(folder)
    else:
        scenario = load_scenario(args.scenario)
    specs = dict(args.policy)
    if len(specs) != len(args.policy):
        raise ValueError("--policy: a car is given twice")
    return scenario, specs, resolve_all(specs, scenario, progress=say)


def cmd_train(args: argparse.Namespace) -> dict[str, Any]:
    """Run ``f1-marl train CONFIG --out DIR``; returns the run summary."""
    if args.engine == "rllib":
        if args.force:
            raise ValueError("--force: only for --engine sb3 (clear the RLlib run folder "
                             "yourself, or use another --out)")

        cfg, settings = load_rllib_config(args.config)
    else:
        cfg = load_config(args.config)
    changes = {
        k: v
        for k, v in (
            ("total_steps", args.steps),
            ("max_wall_s", args.max_wall_s),
            ("seed", args.seed),
        )
        if v is not None
    }
    if changes:
        try:
            cfg = cfg.replace(**changes)
        except ConfigError as exc:
            flags = {"total_steps": "--steps", "max_wall_s": "--max-wall-s", "seed": "--seed"}
            text = str(exc).replace("<replace>: ", "")
            for field, flag in flags.items():
                text = text.replace(f"train.{field}", f"{flag} (train.{field})")
            raise ConfigError(f"{args.config}: {text}") from None
    from f1_marl.rl.train import train  # deferred: torch and SB3, for training only

    say = progress_printer(args.quiet)
    if args.engine == "rllib":
        return train_rllib(cfg, settings, Path(args.out), resume=args.resume,
                           address=args.address, progress=say)
    summary = train(cfg, Path(args.out), resume=args.resume, force=args.force, progress=say)
    return summary


def cmd_evaluate(args: argparse.Namespace) -> dict[str, Any]:
    """Run ``f1-marl evaluate --policy A=SPEC ...``; returns the evaluation."""
    say = progress_printer(args.quiet)
    if args.video:
        check_video_path(args.video)  # before any racing
    scenario, _, drivers = _drivers(args, say)
    result = evaluate_drivers(
        drivers,
        scenario,
        episodes=args.episodes,
        seed=args.seed,
        reference=not args.no_reference,
        progress=say,
    )
    for car, r in result["cars"].items():
        ref = (
            f", Nash {r['nash_lap_time_s']:.3f} s (gap {r['gap_to_nash_s']:+.3f} s)"
            if r.get("nash_lap_time_s") is not None
            else ""
        )
        say(
            f"{car} ({drivers[car].spec}): finished {r['finish_rate']:.0%}, lap "
            f"{r['mean_lap_time_s']:.4f} s{ref}, wins {r['wins']}, collisions "
            f"{r['collisions']}, overtakes {r['overtakes']}, retired {r['retired'] or 'none'}"
        )
    if args.video:
        result["video"] = record_race(drivers, scenario, args.video, seed=args.seed)
        say(f"wrote {result['video']['video']} ({result['video']['frames']} frames, "
            f"episode seed {args.seed})")
    return result


def cmd_exploit(args: argparse.Namespace) -> dict[str, Any]:
    """Run ``f1-marl exploit --car CAR --policy ...``; returns the measure."""
    say = progress_printer(args.quiet)
    scenario, specs, drivers = _drivers(args, say)
    if args.method == "nlp":
        result = exploit.open_loop_regret(drivers, args.car, scenario, seed=args.seed, progress=say)
        label = "open-loop regret"
    else:
        from f1_marl.rl.exploit import approximate_exploitability  # torch, SB3

        result = approximate_exploitability(
            drivers,
            args.car,
            scenario,
            specs=specs,
            steps=args.steps,
            seeds=tuple(range(args.seed, args.seed + args.seeds)),
            n_races=args.races,
            out=args.out,
            progress=say,
        )
        label = "approximate exploitability (RL best response, a lower bound)"
    gain = result["gain_s"]
    say(f"{label} of {args.car}: " + ("n/a" if gain is None else f"{gain * 1e3:.3f} ms"))
    return result
