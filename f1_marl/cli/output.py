"""What the command line prints besides its JSON line: progress lines stamped with the
seconds since the command started, and an error as one line (:func:`fail`)."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import Any

from f1_marl.fileio import dumps_strict


def progress_printer(quiet: bool) -> Callable[[str], None]:
    """A progress callback printing ``[  12.3 s] text`` (seconds since this call), or
    nothing when ``quiet``."""
    start = time.perf_counter()

    def say(text: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - start:7.1f} s] {text}", flush=True)

    return say


def fail(args: argparse.Namespace, text: str, status: Any, code: int) -> int:
    """Print an error as one line (and, with --json, the last JSON line); returns the
    exit code ``code``."""
    if getattr(args, "json", False):
        print(dumps_strict({"error": text, "status": status or "error", "converged": False}))
    print(f"f1-marl: error: {text}", file=sys.stderr)
    return code
