"""Verification of a claimed equilibrium: every car's exploitability.

Fix every other car on its equilibrium trajectory and solve the car's own problem (its
best response) from several starts (:data:`~f1_marl.games.response.THOROUGH_STARTS`:
the equilibrium with and without its multipliers, the car's solo lap and that lap 1 m
to either side, the other car's line 2.5 m to either side, seeded random lines of the
solo lap and of the equilibrium), then restarts from the best found. The best lap-time
improvement found is the car's *exploitability* (0 for an exact equilibrium): a lower
bound of the true one, the best gain over the starts tried, which the report counts.
A KKT point is only a local equilibrium, and the multiplier warm start alone only
confirms local stationarity, so the other starts matter (docs/spec.md, "Games"): which
basin a single start ends in can hinge on the last bit of a floating-point path.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

from f1_marl.games.response import THOROUGH_STARTS, ResponseSolvers
from f1_marl.ocp.solution import CarSolution, Solution

#: Status of a solution whose solve converged but whose verification found a car that
#: can gain more than the tolerance (or could not be checked).
NOT_VERIFIED = "not_verified"


def verify_equilibrium(
    solution: Solution,
    *,
    starts: Sequence[str] = THOROUGH_STARTS,
    restarts: int = 1,
    cars: Sequence[str] | None = None,
    solvers: ResponseSolvers | None = None,
) -> tuple[dict[str, dict], dict[str, CarSolution]]:
    """Best responses of each car (default: all) to the others' equilibrium trajectories.

    Returns (report, best responses). The report holds per car ``equilibrium_lap_s``,
    ``best_response_lap_s`` (best converged solve), ``exploitability_s`` (equilibrium
    minus best, floored at 0; None if no solve converged) and every attempt. It is also
    stored in ``solution.meta['verification']`` and ``solution.meta['exploitability_s']``.
    """
    solvers = solvers or ResponseSolvers(solution.scenario)
    report: dict[str, dict] = {}
    responses: dict[str, CarSolution] = {}
    chosen = list(cars or solution.scenario.car_names)
    answers = solvers.respond_each(chosen, solution.cars, starts=starts, restarts=restarts)
    for car in chosen:
        eq = solution.cars[car]
        best, _, attempts = answers[car]
        converged = [a for a in attempts if a.converged]
        report[car] = {
            "equilibrium_lap_s": eq.lap_time,
            "best_response_lap_s": None if best is None else best.lap_time,
            "exploitability_s": None if best is None else max(0.0, eq.lap_time - best.lap_time),
            "starts_tried": len(attempts),
            "starts_converged": len(converged),
            "best_start": min(converged, key=lambda a: a.lap_s).start if converged else None,
            "attempts": [a.as_dict() for a in attempts],
        }
        if best is not None:
            responses[car] = best
    solution.meta["verification"] = report
    solution.meta["exploitability_s"] = {c: r["exploitability_s"] for c, r in report.items()}
    return report, responses


def within_tolerance(
    exploitability: Mapping[str, float | None], must: Iterable[str], tol: float
) -> bool:
    """The one rule of "verified": every car of ``must`` (those whose gain must vanish)
    has a best-response gain of at most ``tol`` [s]; a car without a value (no
    converged best response, or absent) fails."""
    return all(
        exploitability.get(car) is not None and exploitability[car] <= tol for car in must
    )


def combined_verdict(verdicts: Iterable[bool | None]) -> bool | None:
    """The verdict of several games (a refined set): False when one failed, True when
    every one passed, else None (one was not verified)."""
    verdicts = list(verdicts)
    return False if False in verdicts else (True if all(verdicts) else None)


def judge_verification(solution: Solution, tol: float) -> bool:
    """Whether the verified ``solution`` is an equilibrium within ``tol`` [s]: every car
    whose gain must vanish (all cars, or those marked ``must_vanish``) has a converged
    best response at most ``tol`` faster. Stores ``meta['verified']`` and
    ``meta['verify_tol_s']``; a failed check sets ``solution.status = "not_verified"``
    (IPOPT's status stays in ``solution.stats['status']``)."""
    report = solution.meta["verification"]
    must = [car for car, entry in report.items() if entry.get("must_vanish", True)]
    gains = {car: entry["exploitability_s"] for car, entry in report.items()}
    verified = within_tolerance(gains, must, tol)
    solution.meta["verified"] = verified
    solution.meta["verify_tol_s"] = tol
    if not verified:
        solution.status = NOT_VERIFIED
    return verified


def format_gains(report: dict[str, dict]) -> str:
    """One line of every car's best-response gain [ms] from a verification report
    (a Stackelberg leader's marked, since it need not vanish)."""
    parts = []
    counts = set()
    for car, entry in report.items():
        gain = entry["exploitability_s"]
        text = f"{car} {gain * 1e3:.3f} ms" if gain is not None else f"{car} n/a"
        parts.append(text + (" (leader)" if entry.get("must_vanish") is False else ""))
        if "starts_tried" in entry:
            counts.add((entry["starts_converged"], entry["starts_tried"]))
    line = ", ".join(parts)
    if counts:  # the best gain found: a lower bound over the starts tried
        line += " (best gain over " + ", ".join(f"{c}/{t}" for c, t in sorted(counts))
        line += " converged starts)"
    return line
