"""Best responses from several starts, with compiled solvers shared across a run.

A car's best response to fixed other cars is a nonconvex NLP: which side to pass on,
whether to sit in the wake through a corner, are separate local optima, often tens to
hundreds of milliseconds apart (see docs/games.md). IPOPT finds the one whose basin it
starts in, so every best response here is the best converged solve over several
starts:

* ``multipliers``: the car's current strategy with its multipliers (IPOPT warm start;
  the primal start when the strategy has no multipliers of this problem's layout);
* ``primal``: the same primal point with fresh multipliers (IPOPT's barrier start
  perturbs the point enough to leave a shallow basin);
* ``solo``: the car's solo lap;
* ``solo:+1.0`` / ``primal:-1.0``: the same, with the lateral offset y shifted by the
  given metres (clipped to the track limits). Two identical cars on the same line sit
  exactly on the crest of the lateral wake curves, where the wake has no lateral
  gradient: a shifted start breaks that symmetry;
* ``follow:+2.5``: the nearest other car's current lap (by start time), moved to this
  car's start time and battery and shifted sideways by the metres given: the car's own
  lap alongside or behind the other's all the way round. Why: on Monza with B 0.1 s
  behind and 0.4 MJ more to spend, B's response to A's solo lap from B's own solo lap
  (which drives through A) ended "infeasible" from every start (1263-1500 iterations);
* ``noisy_solo:7`` / ``noisy_primal:7``: the solo lap (or the current strategy) with its
  lateral offset moved by a seeded random, piecewise-linear profile (seed 7, at most
  :data:`NOISE_AMPLITUDE_M` either side, a new value every :data:`NOISE_SPACING_M`):
  a start in another basin of the same line, drawn the same on every machine (numpy's
  PCG64 and linear interpolation only, no CPU-dependent kernel). Why: the stored
  default Nash's B has responses faster than its lap (3.74 ms, from the solo lap on one
  floating-point path only; 116 ms, from ``noisy_solo:1``) that the five earlier
  starts did not reach on every machine (issue 21, docs/benchmarks.md);

then, optionally, restarts: a primal-only re-solve from the best result so far, kept
while it improves by more than ``tol``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from f1_marl.games.parallel import fork_available, respond_each_in_parallel
from f1_marl.games.start_kinds import SEEDED_KINDS, Attempt, parse_start
from f1_marl.ocp.car_solver import CarSolver, StartPoint, build_key, warm_options
from f1_marl.ocp.solution import STATE_NAMES, CarSolution
from f1_marl.ocp.solver import NlpResult, SolverError, SolverOptions
from f1_marl.scenario import Scenario

Progress = Callable[[str], None]
#: Largest lateral move of a seeded start [m], and the spacing of its random values [m].
NOISE_AMPLITUDE_M = 1.5
NOISE_SPACING_M = 150.0
#: Starts of a thorough best response (verification, docs/spec.md): the strategy with and
#: without its multipliers, the solo lap and that lap 1 m to either side, the other car's
#: line 2.5 m to either side, and a seeded random line of the solo lap and of the
#: strategy. The exploitability is the best gain over all of them (and the restarts).
THOROUGH_STARTS = (
    "multipliers",
    "primal",
    "solo",
    "solo:+1.0",
    "solo:-1.0",
    "follow:+2.5",
    "follow:-2.5",
    "noisy_solo:1",
    "noisy_primal:2",
)


@dataclass
class ResponseSolvers:
    """Compiled single-car solvers of a scenario (built on first use) and the cars'
    solo laps (solved on first use)."""

    scenario: Scenario
    options: SolverOptions = field(default_factory=SolverOptions)
    progress: Progress | None = None
    jobs: int = 1  # processes for the starts of one response (f1_marl.games.parallel)
    #: starts tried when none of a response's own starts converged: the other car's line
    #: either side (see ``follow``), the solo lap and a seeded line of it (a car ahead
    #: whose warm starts all end infeasible once the car behind passes, IBR at N = 60)
    fallback_starts: Sequence[str] = ("follow:+2.5", "follow:-2.5", "solo", "noisy_solo:1")
    #: compiled solvers by :func:`~f1_marl.ocp.car_solver.build_key`: a car whose NLP is
    #: another's (identical cars; cars that differ only in battery or energy target)
    #: shares its build; a sweep worker passes one dict to all its cases
    compiled: dict[str, CarSolver] = field(default_factory=dict)
    _response: dict[str, CarSolver] = field(default_factory=dict)
    _solo_solver: dict[str, CarSolver] = field(default_factory=dict)
    _solo: dict[str, CarSolution] = field(default_factory=dict)

    def build_all(self) -> None:
        """Build every car's best-response solver (with its warm-start variant, for the
        ``multipliers`` starts) and solo solver now: before a fork, so that the forked
        processes inherit them and none builds its own."""
        for car in self.scenario.car_names:
            self.solver(car)._compiled(warm_options(self.options))
            if car not in self._solo_solver:
                self._solo_solver[car] = self._build(car, ())

    @property
    def solo_laps(self) -> dict[str, CarSolution]:
        """The solo laps solved so far, by car (a copy)."""
        return dict(self._solo)

    def adopt_solo_laps(self, laps: dict[str, CarSolution]) -> None:
        """Take solo laps solved elsewhere (a forked process's, :func:`~f1_marl.games.
        parallel.run_beside`) as this scenario's, so they are not solved again."""
        for car, lap in laps.items():
            self._solo.setdefault(car, lap)

    def solver(self, car: str) -> CarSolver:
        """The best-response solver of ``car`` (every other car fixed)."""
        if car not in self._response:
            others = [c for c in self.scenario.car_names if c != car]
            self._response[car] = self._build(car, others)
        return self._response[car]

    def _build(self, car: str, others: Sequence[str]) -> CarSolver:
        """A solver of ``car`` against ``others``, sharing the compiled NLP of one of the
        same build key if there is one."""
        key = build_key(self.scenario, car, len(others), self.options)
        solver = CarSolver(self.scenario, car, others, self.options,
                           compiled_from=self.compiled.get(key))
        self.compiled.setdefault(key, solver)
        return solver

    def solo(self, car: str) -> CarSolution:
        """The solo lap of ``car`` (raises SolverError if it does not converge)."""
        if car not in self._solo:
            if car not in self._solo_solver:
                self._solo_solver[car] = self._build(car, ())
            sol, res = self._solo_solver[car].solve()
            self.say(f"solo lap {car}: {sol.lap_time:.4f} s ({res.iterations} it, {res.status})")
            if not res.success:
                raise SolverError(
                    f"solo lap of {car!r} did not converge ({res.status})", res.status, res
                )
            self._solo[car] = sol
        return self._solo[car]

    @property
    def build_s(self) -> float:
        """Total build time of the solvers built so far [s]."""
        return sum(s.build_s for s in [*self._response.values(), *self._solo_solver.values()])

    def respond(
        self,
        car: str,
        current: dict[str, CarSolution],
        *,
        starts: Sequence[str] = ("multipliers", "primal"),
        restarts: int = 0,
        tol: float = 1e-4,
        jobs: int | None = None,
    ) -> tuple[CarSolution | None, NlpResult | None, list[Attempt]]:
        """Best response of ``car`` to the other cars of ``current`` (fixed), the best
        converged solve over ``starts`` and ``restarts`` (see module docstring), the
        starts in ``jobs`` processes (default ``self.jobs``; the same result); when
        none converged, over ``fallback_starts``.
        Returns (best solution or None, its result, every attempt)."""
        return self.respond_each([car], current, starts=starts, restarts=restarts, tol=tol,
                                 jobs=jobs)[car]

    def respond_each(
        self,
        cars: Sequence[str],
        current: dict[str, CarSolution],
        *,
        starts: Sequence[str] = ("multipliers", "primal"),
        restarts: int = 0,
        tol: float = 1e-4,
        jobs: int | None = None,
    ) -> dict[str, tuple[CarSolution | None, NlpResult | None, list[Attempt]]]:
        """:meth:`respond` of each of ``cars`` to the others as they are in ``current``
        (the responses are independent: a verification's). With ``jobs`` > 1 every
        start of every car goes into one pool of processes (the same results as car by
        car, in less time: the cars' short solves fill the gaps of the long ones)."""
        jobs = self.jobs if jobs is None else jobs
        if jobs > 1 and len(cars) * len(starts) > 1 and fork_available():
            results = respond_each_in_parallel(
                self, cars, current, starts, restarts, tol, jobs
            )
        else:
            results = {c: self.respond_here(c, current, starts, restarts, tol) for c in cars}
        extra = [s for s in self.fallback_starts if s not in starts]
        for car, (best, res, attempts) in results.items():
            if best is None and extra:  # no start converged: alongside or behind the other car
                self.say(f"  best response {car}: no start converged, trying {extra}")
                best, res, more = self.respond_here(car, current, extra, restarts, tol)
                results[car] = (best, res, attempts + more)
        return results

    def respond_here(
        self,
        car: str,
        current: dict[str, CarSolution],
        starts: Sequence[str],
        restarts: int,
        tol: float,
    ) -> tuple[CarSolution | None, NlpResult | None, list[Attempt]]:
        """:meth:`respond` in this process, over ``starts`` only (no fallback starts):
        what the parallel starts run in each process."""
        parsed = [parse_start(kind) for kind in starts]
        solver = self.solver(car)
        others = {
            n: (c.state("t"), c.state("y"), c.state("v")) for n, c in current.items() if n != car
        }
        best: tuple[CarSolution, NlpResult] | None = None
        attempts: list[Attempt] = []

        def run(label: str, point: StartPoint) -> None:
            nonlocal best
            sol, res = solver.solve(others=others, start=point)
            attempts.append(Attempt(label, sol.lap_time, res.status, res.iterations, res.success))
            self.say(
                f"  best response {car} from {label}: {sol.lap_time:.4f} s "
                f"({res.iterations} it, {res.status})"
            )
            if res.success and (best is None or sol.lap_time < best[0].lap_time):
                best = (sol, res)

        for kind, (base, shift) in zip(starts, parsed, strict=True):
            if base in ("solo", "noisy_solo"):
                source = self.solo(car)
            elif base == "follow":
                source = followed(current, car, self.scenario)
            else:
                source = current[car]
            if base in SEEDED_KINDS:
                source = perturbed(source, int(shift), self.scenario)
            elif shift:
                source = shifted(source, shift, self.scenario)
            point = solver.start_from(source, with_multipliers=base == "multipliers")
            if base == "multipliers" and point.lam_x is None:
                if "primal" in starts:
                    continue  # no multipliers of this layout: the primal start covers it
                kind = "primal"
            run(kind, point)
        for i in range(restarts):
            if best is None:
                break
            before = best[0].lap_time
            run(f"restart {i + 1}", StartPoint(best[0].w))
            if before - best[0].lap_time <= tol:
                break
        if best is None:
            return None, None, attempts
        return best[0], best[1], attempts

    def say(self, text: str) -> None:
        """Pass one progress line to ``progress`` (if given)."""
        if self.progress:
            self.progress(text)


def followed(current: dict[str, CarSolution], car: str, scenario: Scenario) -> CarSolution:
    """A start point for ``car``: the lap of the other car nearest to it by start time,
    moved to ``car``'s start time and start battery (states t and E_b offset), without
    solver vectors."""
    spec = scenario.car(car)
    other = min(
        (c for c in scenario.cars if c.name != car),
        key=lambda c: (abs(c.t_init - spec.t_init), c.t_init),
    )
    lap = current[other.name]
    states = lap.states.copy()
    states[STATE_NAMES.index("t")] += spec.t_init - other.t_init
    states[STATE_NAMES.index("E_b")] += spec.params.E_b0 - lap.params.E_b0
    return replace(current[car], states=states, controls=lap.controls.copy(), w=None,
                   lam_x=None, lam_g=None)


def shifted(car: CarSolution, dy: float | np.ndarray, scenario: Scenario) -> CarSolution:
    """A copy of ``car`` with its lateral offset shifted by ``dy`` [m] (a number, or one
    value per node; clipped to the track limits, 5 cm inside), without solver vectors: a
    start point only."""
    y_min, y_max = scenario.mesh().y_bounds(car.params.w_car)
    states = car.states.copy()
    states[5] = np.clip(states[5] + dy, y_min + 0.05, y_max - 0.05)
    return replace(car, states=states, w=None, lam_x=None, lam_g=None)


def lateral_noise(s: np.ndarray, length: float, seed: int) -> np.ndarray:
    """A seeded lateral move [m] at the arc lengths ``s`` [m]: uniform random values in
    [-NOISE_AMPLITUDE_M, NOISE_AMPLITUDE_M] about every NOISE_SPACING_M, joined linearly
    and periodic over the lap ``length`` [m]. Exact operations only, so that every
    machine draws the same start."""
    count = max(4, int(length // NOISE_SPACING_M))
    knots = np.arange(count + 1) * (length / count)
    knots[-1] = length  # the lap closes exactly
    values = np.random.default_rng(seed).uniform(-1.0, 1.0, count) * NOISE_AMPLITUDE_M
    return np.interp(s, knots, np.append(values, values[0]))


def perturbed(car: CarSolution, seed: int, scenario: Scenario) -> CarSolution:
    """A copy of ``car`` with its lateral offset moved by :func:`lateral_noise` of
    ``seed`` (clipped to the track limits), without solver vectors: a start point."""
    mesh = scenario.mesh()
    return shifted(car, lateral_noise(mesh.s, float(mesh.s[-1]), seed), scenario)
