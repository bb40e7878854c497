"""The starts of a best response by name (``solo:+1.0``, ``noisy_primal:2``, ...) and
the record of one solve from one of them (:class:`Attempt`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

START_KINDS = ("multipliers", "primal", "solo", "follow", "noisy_solo", "noisy_primal")
#: Starts whose number is a seed (a whole number >= 0), not a shift in metres.
SEEDED_KINDS = ("noisy_solo", "noisy_primal")


@dataclass
class Attempt:
    """One best-response solve: where it started and what it reached."""

    start: str
    lap_s: float
    status: str
    iterations: int
    converged: bool

    def as_dict(self) -> dict:
        """Plain-data form for reports."""
        return dict(
            start=self.start,
            lap_s=self.lap_s,
            status=self.status,
            iterations=self.iterations,
            converged=self.converged,
        )


def parse_start(kind: str) -> tuple[str, float]:
    """("base", lateral shift [m]) of a start kind such as ``solo:+1.0``."""
    base, _, shift = kind.partition(":") if isinstance(kind, str) else (kind, "", "")
    if base not in START_KINDS or (shift and base == "multipliers"):
        raise ValueError(
            f"unknown start {kind!r}; known: {START_KINDS}, optionally "
            "'primal:<metres>', 'solo:<metres>', 'follow:<metres>', "
            "'noisy_solo:<seed>' or 'noisy_primal:<seed>'"
        )
    if base in SEEDED_KINDS:
        if not shift.isdigit():
            raise ValueError(f"start {kind!r}: the seed must be a whole number >= 0")
        return base, float(int(shift))
    try:
        value = float(shift) if shift else 0.0
    except ValueError:
        raise ValueError(f"start {kind!r}: the shift must be a number of metres") from None
    if not np.isfinite(value):
        raise ValueError(f"start {kind!r}: the shift must be a finite number of metres")
    return base, value
