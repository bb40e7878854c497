"""What the command line prints besides its JSON line: progress lines stamped with the
seconds since the command started."""

from __future__ import annotations

import time
from collections.abc import Callable


def progress_printer(quiet: bool) -> Callable[[str], None]:
    """A progress callback printing ``[  12.3 s] text`` (seconds since this call), or
    nothing when ``quiet``."""
    start = time.perf_counter()

    def say(text: str) -> None:
        if not quiet:
            print(f"[{time.perf_counter() - start:7.1f} s] {text}", flush=True)

    return say
