"""The ``replay`` command of ``f1-marl``: a saved solution replayed in the environment
(:func:`f1_marl.env.replay.replay_solution`)."""

from __future__ import annotations

import argparse
from typing import Any

from f1_marl.drivers.policies import ReplayPolicy, start_of
from f1_marl.drivers.specs import Driver
from f1_marl.drivers.video import check_video_path, record_race
from f1_marl.env import replay
from f1_marl.ocp.solution import Solution


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``replay`` on the ``f1-marl`` parser."""
    replay = sub.add_parser("replay", help="replay a saved solution in the environment")
    replay.add_argument("solution", help="path of a saved solution (.npz)")
    replay.add_argument("--json", action="store_true", help="end with one JSON line")
    replay.add_argument("--video", metavar="FILE",
                        help="render the replay into FILE (.gif, or .mp4 with imageio-ffmpeg)")


def cmd_replay(args: argparse.Namespace) -> dict[str, Any]:
    """Run ``f1-marl replay SOLUTION``; returns the JSON summary."""

    if args.video:
        check_video_path(args.video)  # before any work
    solution = Solution.load(args.solution)
    report = replay.replay_solution(solution)
    report["solution"] = str(args.solution)
    if args.video:
        drivers = {
            car: Driver(f"replay:{car}", car, ReplayPolicy(solution, car), solution=solution)
            for car in solution.cars
        }
        report["video"] = record_race(drivers, solution.scenario, args.video,
                                      starts=start_of(solution))
    if not args.json:
        print(
            f"replayed {args.solution}: lap time error {report['lap_time_error_s'] * 1e3:.4f} ms"
            f", max |v| error {report['max_abs_v_error']:.2e} m/s, "
            f"projections {report['projections']}"
        )
    return report
