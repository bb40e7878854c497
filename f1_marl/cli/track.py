"""The ``track`` command of ``f1-marl``: a track's summary and its map."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from f1_marl import plotting
from f1_marl.cli.arguments import checked
from f1_marl.fileio import check_writable_dir, file_part, inside
from f1_marl.track import load_track
from f1_marl.validation import whole_number


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register ``track`` on the ``f1-marl`` parser."""
    track = sub.add_parser("track", help="print a track's summary and save its map")
    track.add_argument("name", nargs="?", default="compact", help="track name or path")
    track.add_argument("--n", type=checked(whole_number, minimum=10), help="mesh size N")
    track.add_argument("--out", default="out", help="output folder")
    track.add_argument("--json", action="store_true", help="end with one JSON line")


def cmd_track(args: argparse.Namespace) -> dict[str, Any]:
    """Run ``f1-marl track NAME``; returns the JSON summary."""
    out_dir = check_writable_dir(args.out)
    track = load_track(args.name)
    mesh = track.mesh(args.n)
    print(track.summary())
    print(f"mesh: N = {mesh.n}, steps {mesh.ds.min():.2f}-{mesh.ds.max():.2f} m")
    out = {"name": track.name, "length_m": track.length, "n": mesh.n}
    try:
        path = inside(out_dir, f"track_{file_part(Path(track.name).stem, 'track')}.png")
        plotting.plot_track(track, mesh, path=path)
        print(f"saved {path}")
        out["figure"] = str(path)
    except ImportError as exc:
        print(f"no figure ({exc})")
    return out
