"""The solving sequence shared by every KKT game (Nash, Stackelberg, refined): start
point, Scholtes stages, verification, repair, statistics, and the error on failure.

1. start point: iterated best response from the solo laps (``options.start_sweeps``
   sweeps, every response from several starts), so each car's strategy is a best
   response to the others and carries its IPOPT multipliers, mapped into the KKT
   variables; with ``options.coarse_mesh_n``, from the same game's equilibrium on a
   coarser mesh instead (:mod:`f1_marl.games.continuation`); with
   ``options.start_fixed_point`` (Nash), a start that is a fixed point of the best
   responses is replayed and verified first, and returned if it passes (status
   :data:`FIXED_POINT`, no KKT solve);
2. the game NLP (:class:`~f1_marl.games.game.GameNLP`) solved stage by stage over
   ``options.eps_schedule``, each stage warm-started from the previous one;
3. verification (:mod:`f1_marl.games.verify`): every car's best response to the others;
   a car that must not gain (every car of a Nash game, the followers of a Stackelberg
   game) but beats its equilibrium lap by more than ``options.exploit_tol`` starts a
   repair (:mod:`f1_marl.games.repair`): the most exploitable car takes its best
   response, the others answer it one at a time until no lap changes, and the KKT
   solve is repeated from there (``repairs`` times at most) with the cost weighted by
   ``options.repair_cost_weight`` (0: the KKT point nearest the repaired start) over
   ``options.repair_eps_schedule`` (a game with a leader keeps its cost and stages:
   the leader optimises its lap against the followers' repaired responses, and only
   the followers answer in the repair); a repair that reaches no fixed point ends the
   solve (the last solution is judged). In a Nash game, when the KKT solve from a
   repair's fixed point is not verified, the fixed point itself (polished by warm
   best responses, then verified) is the result if it passes (status
   ``best_response_fixed_point``): a fixed point of every car's best response is an
   equilibrium by the verification's own test; it is taken only when it also replays
   consistently in the environment (:func:`replay_check`);
4. the verdict: a converged game whose last verification still finds such a car has
   the status ``not_verified`` and ``meta['verified'] = False`` (IPOPT's status stays in
   ``stats['status']``); it is returned, not raised.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from f1_marl.env.replay import replay_solution
from f1_marl.errors import SolverError
from f1_marl.games.continuation import coarse_start
from f1_marl.games.game import GameNLP, game_solution, run_stages
from f1_marl.games.ibr import iterated_best_response
from f1_marl.games.kkt_start import ibr_start
from f1_marl.games.options import GameOptions
from f1_marl.games.parallel import run_beside
from f1_marl.games.repair import repaired_start
from f1_marl.games.response import Progress, ResponseSolvers
from f1_marl.games.verify import format_gains, judge_verification, verify_equilibrium
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.scenario import Scenario

#: status of a Nash solution taken from a repair's fixed point of best responses
FIXED_POINT = "best_response_fixed_point"
#: local IBR sweeps (warm starts) that polish a repair's fixed point, and their tolerance
POLISH_SWEEPS = 4
POLISH_TOL_S = 1e-6


def fixed_point_solution(
    kind: str,
    scenario: Scenario,
    cars: dict[str, CarSolution],
    solvers: ResponseSolvers,
    meta: dict,
) -> Solution:
    """A Nash candidate from a repair's fixed point ``cars``: polished by local best
    responses (warm starts only, until no lap changes by more than ``POLISH_TOL_S``
    [s], so that every car answers the others as they finally are and the pair
    replays consistently), not yet verified (:func:`verify_fixed_point`). Status
    :data:`FIXED_POINT`."""
    polished = iterated_best_response(
        scenario,
        start=cars,
        max_sweeps=POLISH_SWEEPS,
        tol=POLISH_TOL_S,
        solvers=solvers,
        starts=("multipliers",),
        restarts=0,
    )
    solution = Solution(
        kind=kind,
        scenario=scenario,
        s=scenario.mesh().s,
        cars=polished.cars,
        converged=True,
        status=FIXED_POINT,
        stats={"status": FIXED_POINT},
        meta={
            **meta,
            "stages": [],
            "leaders": [],
            "followers": list(scenario.car_names),
            "polish": {"status": polished.status, "sweeps": polished.stats["sweeps"]},
        },
    )
    return solution


def verify_fixed_point(
    solution: Solution, solvers: ResponseSolvers, options: GameOptions, progress: Progress | None
) -> None:
    """Verify a polished fixed point (:func:`fixed_point_solution`) from
    ``options.verify_starts`` (the report in its meta, not yet judged)."""
    report, _ = verify_equilibrium(
        solution, solvers=solvers, starts=options.verify_starts, restarts=options.restarts
    )
    if progress:
        polish = solution.meta["polish"]
        progress(
            f"the fixed point (polished: {polish['status']}, {polish['sweeps']} sweeps): "
            "exploitability " + format_gains(report)
        )


def replay_check(solution: Solution) -> dict:
    """Whether ``solution`` replays in the environment as the solver computed it
    (:func:`f1_marl.env.replay.replay_solution`'s ``consistent``: laps within 1 ms, no
    projection, off-track or collision step), with the largest lap-time error [s] and
    the projected steps. A fixed point of best responses is mutually consistent only
    to the polish's tolerance, not to IPOPT's: where the car behind follows closely
    through a chicane the open-loop replay amplifies a 1e-5 difference in its wake
    into a spin (Monza, N = 250, B 1 MJ, 2026-12-18), so the replay is checked."""
    replay = replay_solution(solution)
    error = replay["max_abs_lap_time_error_s"]
    return {
        "consistent": bool(replay["consistent"]),
        "max_abs_lap_time_error_s": None if not np.isfinite(error) else float(error),
        "projections": int(replay["projections"]),
    }


def solve_kkt_game(
    kind: str,
    label: str,
    scenario: Scenario,
    *,
    leaders: Sequence[str] = (),
    followers: Sequence[str] | None = None,
    leader_bound: float | None = None,
    repairs: int,
    options: GameOptions,
    start: dict[str, CarSolution] | None,
    solvers: ResponseSolvers | None,
    game: GameNLP | None,
    progress: Progress | None,
    raise_on_failure: bool,
    meta: dict,
    coarse_solve: Callable[..., Solution],
) -> Solution:
    """Solve the KKT game with ``leaders`` primal and ``followers`` (default: the other
    cars) as KKT blocks, by the sequence of the module docstring.

    ``kind`` names the Solution (``nash``, ``stackelberg``), ``label`` the game in
    messages; ``leader_bound`` [s] bounds the single leader's lap time (refined
    Stackelberg); ``meta`` seeds the solution's metadata. Raises :class:`SolverError`
    with IPOPT's status and the last iterate (``error.solution``) if the final stage
    does not converge and ``raise_on_failure``. ``coarse_solve`` is the game's own
    solver (``solve_nash``, ``solve_stackelberg``), called on the coarse mesh of the
    continuation (``options.coarse_mesh_n``).
    """
    t0 = time.perf_counter()
    solvers = solvers or ResponseSolvers(scenario, options.car_solver, progress, options.jobs)
    meta = dict(meta)
    built: list[GameNLP] = [] if game is None else [game]

    def build() -> None:
        built.append(
            GameNLP(
                scenario,
                leaders=tuple(leaders),
                followers=followers,
                leader_bound=leader_bound is not None,
                options=options.game_solver,
            )
        )

    if start is None:

        def start_point() -> tuple[dict[str, CarSolution], dict, dict[str, CarSolution]]:
            if options.coarse_mesh_n is not None and leader_bound is None:
                leader = {"leader": leaders[0]} if kind == "stackelberg" else {}
                cars, record = coarse_start(
                    coarse_solve, kind, scenario, options, solvers, progress, **leader
                )
            else:
                cars, record = ibr_start(scenario, options, solvers)
            return cars, record, solvers.solo_laps

        if not built and solvers.jobs > 1:
            # The start point in a child process (its responses in their own pool) while
            # this one builds the game NLP: on 2 cores the build fills the pool's idle
            # time. The child inherits the car solvers, built first; its solo laps come
            # back with the start.
            solvers.build_all()
            start, meta["start"], solo = run_beside(start_point, build)
            solvers.adopt_solo_laps(solo)
        else:
            start, meta["start"], _ = start_point()
    start_s = time.perf_counter() - t0
    bound = np.inf if leader_bound is None else float(leader_bound)
    # the cars whose best-response gain must vanish (a Stackelberg leader's need not)
    judged = set(followers if followers is not None else (
        c for c in scenario.car_names if c not in leaders
    ))
    attempts = []
    fixed: dict[str, CarSolution] | None = None  # the last repair's fixed point (Nash)

    def verified_fixed_point(cars: dict[str, CarSolution]) -> Solution | None:
        """The fixed point ``cars`` as a solution if it replays consistently in the
        environment and passes the verification (the attempt recorded either way),
        else None. The replay (a fraction of a second) comes first: a fixed point that
        does not replay is not taken whatever its verification (Catalunya: 22 s of
        verification saved, docs/benchmarks.md)."""
        candidate = fixed_point_solution(kind, scenario, cars, solvers, meta)
        replay = replay_check(candidate)
        attempts.append({"stages": [], "fixed_point": None, "replay": replay})
        candidate.meta["replay"] = replay
        if not replay["consistent"]:
            if progress:
                error = replay["max_abs_lap_time_error_s"]
                progress(
                    "the fixed point does not replay consistently in the env "
                    f"(lap error {'a car did not finish' if error is None else f'{error:.3g} s'}, "
                    f"{replay['projections']} projected steps): not taken, not verified"
                )
            return None
        verify_fixed_point(candidate, solvers, options, progress)
        attempts[-1]["fixed_point"] = candidate.meta["exploitability_s"]
        if not judge_verification(candidate, options.exploit_tol):
            return None
        return candidate

    solution: Solution | None = None
    result = None
    if (
        options.start_fixed_point
        and options.verify
        and not leaders
        and meta.get("start", {}).get("ibr_status") == "fixed_point"
    ):
        # The start is already a fixed point of every car's best responses: verified
        # from the thorough starts, it is an equilibrium by the verification's own test
        # (Catalunya: 0.000 ms for both cars, while the KKT solve spends 73 iterations
        # moving to a nearby KKT point, docs/benchmarks.md).
        if progress:
            progress("the start point is a fixed point of the best responses: verifying it")
        solution = verified_fixed_point(start)
    if solution is None and not built:
        build()  # the game NLP only when a KKT solve is needed
    game = built[0] if built else None
    for attempt in range(0 if solution is not None else repairs + 1):
        # A game with a leader keeps its cost (the summed laps, the leader's objective)
        # and its stages after a repair: without the cost its leader would not optimise.
        weight, schedule = (
            (1.0, options.eps_schedule)
            if attempt == 0 or game.leaders
            else (options.repair_cost_weight, options.repair_eps_schedule)
        )
        cars, stages, result = run_stages(
            game, start, schedule, leader_bound=bound, weight=weight, progress=progress
        )
        solution = game_solution(kind, scenario, game, cars, result, stages, meta)
        if leader_bound is not None:
            solution.meta["leader_bound_s"] = bound
        attempts.append({"stages": stages})
        if not result.success or not options.verify:
            if fixed is not None and options.verify:  # the KKT solve from it failed
                solution = verified_fixed_point(fixed) or solution
            break
        report, responses = verify_equilibrium(
            solution, solvers=solvers, starts=options.verify_starts, restarts=options.restarts
        )
        if game.leaders:  # a leader may gain by deviating if the followers did not react
            for car, entry in report.items():
                entry["must_vanish"] = car in judged
        attempts[-1]["exploitability_s"] = solution.meta["exploitability_s"]
        if progress:
            what = "best-response gains: " if game.leaders else "exploitability: "
            progress(what + format_gains(report))
        bad = [
            c
            for c, r in report.items()
            if c in judged
            and r["exploitability_s"] is not None
            and r["exploitability_s"] > options.exploit_tol
        ]
        if bad and fixed is not None:
            candidate = verified_fixed_point(fixed)
            if candidate is not None:
                solution = candidate
                break
            fixed = None
        if not bad or attempt == repairs:
            break
        if progress:
            progress(f"repair {attempt + 1}: best-response moves from the responses of {bad}")
        start, attempts[-1]["repair"] = repaired_start(
            cars, report, responses, judged, solvers, options, progress
        )
        # A fixed point of a Nash game's best responses is itself a candidate
        # equilibrium: kept in case the KKT solve from it drifts to an exploitable point
        # (Monza, N = 250, B 1 MJ: 374 iterations, A then 15.9 ms exploitable).
        fixed = start if attempts[-1]["repair"]["fixed_point"] and not game.leaders else None
        if not attempts[-1]["repair"]["fixed_point"]:
            # A KKT solve from a point whose cars still switch answers hit the iteration
            # limit with either cost weight (Monza, full mesh: 1000 it, 815 s): the last
            # solution is kept and judged instead.
            break
    solution.meta["attempts"] = attempts
    taken_fixed = solution.status == FIXED_POINT  # judged (verified) when it was taken
    if taken_fixed and progress:
        progress(f"{label}: verified at a fixed point of the best responses")
    if not taken_fixed:
        solution.meta["verified"] = None  # not checked (verification off, or no convergence)
    if (
        not taken_fixed
        and result is not None
        and result.success
        and options.verify
        and not judge_verification(solution, options.exploit_tol)
    ):
        if progress:
            progress(
                f"{label}: NOT verified, a car can gain more than "
                f"{options.exploit_tol * 1e3:g} ms: " + format_gains(solution.meta["verification"])
            )
    if game is not None:
        solution.stats.setdefault("n_var", game.nlp.n_var)
        solution.stats.setdefault("n_con", game.nlp.n_con)
    solution.stats.update(
        build_s=(game.build_s if game is not None else 0.0) + solvers.build_s,
        start_s=start_s,
        total_s=time.perf_counter() - t0,
        iterations=sum(s["iterations"] for a in attempts for s in a["stages"]),
        solve_s=sum(s["solve_s"] for a in attempts for s in a["stages"]),
    )
    if raise_on_failure and not taken_fixed and not result.success:
        raise SolverError(
            f"{label}: IPOPT did not converge (status {result.status}); the "
            "last iterate is kept in error.solution",
            result.status,
            result,
            solution,
        )
    return solution
