"""The one NLP behind every KKT game: cars whose problems are stacked either as primal
constraints (leaders) or as KKT conditions (followers), cost = sum of lap times (times
a weight parameter: 0 makes a feasibility problem, the KKT point nearest the start).

* Nash (paper problem 5): every car a follower (its KKT block), no leader.
* Stackelberg (problem 3): one leader (its own constraints), the others followers.
* Single leader, several followers (appendix A): one leader, n followers, each
  follower's KKT block taken with every other car held constant.

The games differ only in which blocks are stacked: that is the paper's point, and the
reason this module is the only place where an outer NLP is assembled.

Outer variables: every car's scaled variables ``w``, then each follower's multipliers
(``lam`` free, ``mu >= 0``). Outer parameters: every car's own parameters, then the
Scholtes relaxation ``eps``, the leader's lap-time bound (refined Stackelberg,
``inf`` when unused) and the weight of the cost (1; 0 for a repaired Nash solve,
:mod:`f1_marl.games.strategy`). The other cars' symbols ``q`` in each problem are replaced by
their node times and offsets, after the KKT gradients are taken (so those gradients
hold the other cars constant, as the KKT conditions require).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from f1_marl.games.ibr import position_order
from f1_marl.games.response import Progress
from f1_marl.ocp.car_solver import (
    check_start_clear,
    make_car_solution,
    nlp_start,
    start_values,
)
from f1_marl.ocp.kkt import KKTBlock, kkt_block
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.ocp.solver import CompiledNlp, NlpResult, SolverOptions, compile_nlp, run_nlp
from f1_marl.ocp.transcription import AgentProblem, build_agent_problem, car_variables
from f1_marl.scenario import Scenario


@dataclass
class Segment:
    """A named slice of the outer variable or constraint vector."""

    name: str
    start: int
    stop: int

    @property
    def slice(self) -> slice:
        """The slice itself."""
        return slice(self.start, self.stop)


@dataclass
class Layout:
    """Where every block lives in the outer vectors."""

    variables: dict[str, Segment] = field(default_factory=dict)
    constraints: dict[str, Segment] = field(default_factory=dict)

    def add(self, table: dict[str, Segment], name: str, size: int) -> Segment:
        last = max((seg.stop for seg in table.values()), default=0)
        seg = Segment(name, last, last + size)
        table[name] = seg
        return seg


def block_order(
    scenario: Scenario, leaders: Sequence[str], followers: Sequence[str]
) -> tuple[str, ...]:
    """The order of the cars' blocks in a game NLP: the leaders, then the followers,
    each in position order (the car ahead, smallest ``t_init``, first; ties in the
    scenario's order). Two games that differ only in the cars' names (identical cars,
    names swapped) get the same NLP up to those names."""
    ahead = position_order(scenario)
    return tuple(n for n in ahead if n in leaders) + tuple(n for n in ahead if n in followers)


class GameNLP:
    """Outer NLP of a game on ``scenario``: ``leaders`` primal, ``followers`` as KKT."""

    def __init__(
        self,
        scenario: Scenario,
        leaders: Sequence[str] = (),
        followers: Sequence[str] | None = None,
        *,
        leader_bound: bool = False,
        options: SolverOptions | None = None,
    ) -> None:
        t0 = time.perf_counter()
        names = scenario.car_names
        leaders = tuple(leaders)
        followers = (
            tuple(n for n in names if n not in leaders) if followers is None else tuple(followers)
        )
        if sorted(leaders + followers) != sorted(names) or len(set(leaders + followers)) != len(
            names
        ):
            raise ValueError(
                f"leaders {leaders} and followers {followers} must partition the cars {names}"
            )
        if not followers:
            raise ValueError("a game needs at least one follower (a KKT block)")
        if leader_bound and len(leaders) != 1:
            raise ValueError("a leader lap-time bound needs exactly one leader")
        self.scenario = scenario
        # The blocks in a canonical order, so that a game's solve does not depend on the
        # cars' names: IPOPT's path follows the order of the variables (on Catalunya,
        # Stackelberg with B leading from behind hit the iteration limit with A's block
        # first and converged with B's first; docs/games.md, "The order of the blocks").
        names = block_order(scenario, leaders, followers)
        self.names = names
        self.leaders = tuple(n for n in names if n in leaders)
        self.followers = tuple(n for n in names if n in followers)
        self.options = options or SolverOptions()
        self.problems: dict[str, AgentProblem] = self._build_problems(scenario, names)
        self.blocks: dict[str, KKTBlock] = {n: kkt_block(self.problems[n]) for n in followers}
        self.eps = ca.SX.sym("eps")
        self.bound = ca.SX.sym("J_leader_max")
        self.weight = ca.SX.sym("cost_weight")

        layout = Layout()
        z_parts, lbz, ubz = [], [], []
        for n in names:
            pr = self.problems[n]
            layout.add(layout.variables, f"w_{n}", int(pr.w.shape[0]))
            z_parts.append(pr.w)
            lbz.append(pr.lbw)
            ubz.append(pr.ubw)
        for n in followers:
            b = self.blocks[n]
            layout.add(layout.variables, f"lam_{n}", int(b.lam.shape[0]))
            layout.add(layout.variables, f"mu_{n}", int(b.mu.shape[0]))
            z_parts += [b.lam, b.mu]
            lbz += [np.full(b.lam.shape[0], -np.inf), np.zeros(b.mu.shape[0])]
            ubz += [np.full(b.lam.shape[0], np.inf), np.full(b.mu.shape[0], np.inf)]

        g_parts, lbg, ubg = [], [], []

        def add(name: str, expr: ca.SX, lo: np.ndarray | float, hi: np.ndarray | float) -> None:
            m = int(expr.shape[0])
            layout.add(layout.constraints, name, m)
            g_parts.append(expr)
            lbg.append(np.broadcast_to(lo, (m,)).astype(float))
            ubg.append(np.broadcast_to(hi, (m,)).astype(float))

        for n in names:
            pr = self.problems[n]
            add(f"h_{n}", pr.h, 0.0, 0.0)
            add(f"g_{n}", pr.g, pr.lbg, pr.ubg)
        for n in followers:
            b = self.blocks[n]
            add(f"stationarity_{n}", b.stationarity, 0.0, 0.0)
            # Scholtes: mu_j c_j >= -eps (mu >= 0 and c <= 0 make mu_j c_j <= 0 already)
            add(f"complementarity_{n}", b.mu * b.c + self.eps, 0.0, np.inf)
        # Weight 0: a feasibility problem, the KKT point nearest the start. The sum of the
        # laps selects among KKT points one that is best for the team, where a car may
        # give up time to the other and can take it back (Monza, docs/games.md).
        cost = self.weight * sum(self.problems[n].J for n in names)
        if leader_bound:
            add("leader_bound", self.problems[leaders[0]].J - self.bound, -np.inf, 0.0)

        # The other cars' symbols become their node expressions (after the gradients).
        q_syms, q_values = [], []
        for n in names:
            pr = self.problems[n]
            for other, (t_sl, y_sl, v_sl) in pr.others.items():
                q_syms += [pr.q[t_sl], pr.q[y_sl], pr.q[v_sl]]
                o = self.problems[other]
                q_values += [o.t_nodes, o.y_nodes, o.v_nodes]
        q_all, q_expr = ca.vertcat(*q_syms), ca.vertcat(*q_values)
        g_all = ca.substitute(ca.vertcat(*g_parts), q_all, q_expr)
        cost = ca.substitute(cost, q_all, q_expr)
        self._q_all, self._q_expr = q_all, q_expr

        self.z = ca.vertcat(*z_parts)
        self.p = ca.vertcat(*(self.problems[n].p for n in names), self.eps, self.bound, self.weight)
        self.layout = layout
        self.transcription_s = time.perf_counter() - t0
        self._nlp_args = (
            self.z,
            self.p,
            cost,
            g_all,
            np.concatenate(lbz),
            np.concatenate(ubz),
            np.concatenate(lbg),
            np.concatenate(ubg),
        )
        self.nlp: CompiledNlp = compile_nlp(*self._nlp_args, self.options, name="game")
        self._cold: CompiledNlp | None = None
        self._node_values = ca.Function("nodes", [self.z, self.p], [q_expr])

    def _build_problems(self, scenario: Scenario, names: Sequence[str]) -> dict[str, AgentProblem]:
        """Every car's problem on the scenario's lap, the others as symbols (a game on
        another stretch of track builds its own: :mod:`f1_marl.games.horizon`)."""
        check_start_clear(scenario)
        mesh = scenario.mesh()
        return {
            n: build_agent_problem(
                mesh,
                scenario.car(n).params,
                name=n,
                others=[o for o in names if o != n],
                wake=scenario.wake,
                collision=scenario.collision,
                start=nlp_start(scenario),
            )
            for n in names
        }

    @property
    def build_s(self) -> float:
        """Transcription, KKT and IPOPT derivative build time [s]."""
        return self.transcription_s + self.nlp.build_s

    def param_vector(
        self, eps: float, leader_bound: float = np.inf, weight: float = 1.0
    ) -> np.ndarray:
        """Outer parameters: each car's own (from the scenario), eps, the leader bound [s],
        the weight of the summed lap times in the cost (0: no cost, a feasibility
        problem)."""
        parts = []
        for n in self.names:
            spec = self.scenario.car(n)
            parts.append(
                self.problems[n].param_values(
                    spec.t_init, spec.params, **start_values(self.scenario, n)
                )
            )
        return np.concatenate(parts + [[eps, leader_bound, weight]])

    def pack(self, cars: dict[str, CarSolution], *, with_multipliers: bool = True) -> np.ndarray:
        """Outer start point from car solutions in the best-response layout (multipliers
        of followers mapped into lam, mu; zeros where a car has none)."""
        z = np.zeros(self.nlp.n_var)
        var = self.layout.variables
        for n in self.names:
            car = cars[n]
            pr = self.problems[n]
            z[var[f"w_{n}"].slice] = np.clip(car_variables(pr, car), pr.lbw, pr.ubw)
        for n in self.followers:
            car, b = cars[n], self.blocks[n]
            if (
                with_multipliers
                and car.lam_x is not None
                and car.lam_g is not None
                and b.matches_ipopt(car.lam_x, car.lam_g)
            ):
                lam, mu = b.multipliers_from_ipopt(car.lam_x, car.lam_g)
                z[var[f"lam_{n}"].slice] = lam
                z[var[f"mu_{n}"].slice] = mu
        return z

    def solve(
        self,
        z0: np.ndarray,
        eps: float,
        *,
        leader_bound: float = np.inf,
        weight: float = 1.0,
        lam_x0: np.ndarray | None = None,
        lam_g0: np.ndarray | None = None,
    ) -> NlpResult:
        """One IPOPT solve of the outer NLP at relaxation ``eps`` (cost ``weight`` times
        the summed lap times)."""
        params = self.param_vector(eps, leader_bound, weight)
        return run_nlp(self.nlp, z0, params, lam_x0=lam_x0, lam_g0=lam_g0)

    @property
    def warm(self) -> bool:
        """Whether the game's IPOPT settings warm start (and so a cold retry differs)."""
        return bool(self.options.warm_start or self.options.mu_init is not None)

    def solve_cold(
        self, z0: np.ndarray, eps: float, *, leader_bound: float = np.inf, weight: float = 1.0
    ) -> NlpResult:
        """:meth:`solve` from ``z0`` without multipliers, IPOPT's default barrier start
        and no warm-start options (the same NLP, built once on first use with the warm
        build's derivatives)."""
        if self._cold is None:
            cold = replace(self.options, warm_start=False, mu_init=None)
            self._cold = compile_nlp(
                *self._nlp_args, cold, name="game_cold", derivatives_of=self.nlp
            )
        return run_nlp(self._cold, z0, self.param_vector(eps, leader_bound, weight))

    def cars(self, z: np.ndarray, eps: float = 0.0) -> dict[str, CarSolution]:
        """Every car's solution at outer point z (followers carry their multipliers in
        the best-response layout, for warm starts and verification)."""
        p_all = self.param_vector(eps)
        q_all = np.array(self._node_values(z, p_all).full()).ravel()
        out, offset, p_offset = {}, 0, 0
        var = self.layout.variables
        for n in self.names:
            pr = self.problems[n]
            n_p, n_q = int(pr.p.shape[0]), int(pr.q.shape[0])
            p_n = p_all[p_offset : p_offset + n_p]
            q_n = q_all[offset : offset + n_q]
            lam_x = lam_g = None
            if n in self.blocks:
                lam_x, lam_g = self.blocks[n].multipliers_to_ipopt(
                    z[var[f"lam_{n}"].slice], z[var[f"mu_{n}"].slice]
                )
            out[n] = make_car_solution(pr, z[var[f"w_{n}"].slice], p_n, q_n, lam_x, lam_g)
            offset += n_q
            p_offset += n_p
        return {n: out[n] for n in self.scenario.car_names}

    def residuals(self, result: NlpResult) -> dict[str, float]:
        """Max violation of each constraint block at a result (for reports)."""
        out = {}
        for name, seg in self.layout.constraints.items():
            g = result.g[seg.slice]
            lo, hi = self.nlp.lbg[seg.slice], self.nlp.ubg[seg.slice]
            out[name] = float(np.max(np.maximum(lo - g, 0) + np.maximum(g - hi, 0), initial=0.0))
        return out


def run_stages(
    game: GameNLP,
    start: dict[str, CarSolution],
    eps_schedule: Sequence[float],
    *,
    leader_bound: float = np.inf,
    weight: float = 1.0,
    progress: Progress | None = None,
) -> tuple[dict[str, CarSolution], list[dict], object]:
    """Solve the game NLP stage by stage from ``start`` (cost ``weight`` times the summed
    lap times). Returns the cars at the last stage, one stats row per stage, and the
    last IPOPT result."""
    z = game.pack(start)
    lam_x = lam_g = None
    stages, result = [], None
    for eps in eps_schedule:
        result = game.solve(
            z, eps, leader_bound=leader_bound, weight=weight, lam_x0=lam_x, lam_g0=lam_g
        )
        retry = None
        if not result.success and game.warm:
            # A warm start at a small barrier parameter from a point that is primal but
            # not dual feasible can creep into the infeasible region with tiny steps
            # (the default scenario at N = 60, leader A, on a CPU without AVX-512: 1000
            # iterations, constraint violation 0.14); cold from the same point it took
            # 90 iterations.
            cold = game.solve_cold(z, eps, leader_bound=leader_bound, weight=weight)
            retry = {"warm_status": result.status, "warm_iterations": result.iterations,
                     "warm_solve_s": result.solve_s}
            if progress:
                progress(f"KKT stage eps={eps:g}: {result.status} warm started, "
                         f"{result.iterations} it; cold retry: {cold.status}, {cold.iterations} it")
            if cold.success:
                result = cold
        cars = game.cars(result.x, eps)
        row = {
            "eps": eps,
            "cost_weight": weight,
            "status": result.status,
            "iterations": result.iterations + (retry["warm_iterations"] if retry else 0),
            "solve_s": result.solve_s + (retry["warm_solve_s"] if retry else 0.0),
            "lap_time_s": {n: c.lap_time for n, c in cars.items()},
            "max_residual": max(game.residuals(result).values()),
        }
        if retry:
            row["cold_retry"] = retry
        stages.append(row)
        if progress:
            laps = ", ".join(f"{n} {t:.4f}" for n, t in row["lap_time_s"].items())
            progress(
                f"KKT stage eps={eps:g}: {result.status}, {result.iterations} it, "
                f"{result.solve_s:.1f} s; laps {laps}"
            )
        if not result.success:
            break
        z, lam_x, lam_g = result.x, result.lam_x, result.lam_g
    return game.cars(result.x, eps_schedule[-1]), stages, result


def game_solution(
    kind: str, scenario: Scenario, game: GameNLP, cars: dict, result, stages: list, meta: dict
) -> Solution:
    """A Solution of a game from its last stage (statistics and metadata filled in)."""
    return Solution(
        kind=kind,
        scenario=scenario,
        s=scenario.mesh().s,
        cars=cars,
        converged=bool(result.success),
        status=result.status,
        stats={
            "status": result.status,
            "n_var": game.nlp.n_var,
            "n_con": game.nlp.n_con,
            "ipopt": result.stats,
        },
        meta={
            **meta,
            "stages": stages,
            "leaders": list(game.leaders),
            "followers": list(game.followers),
        },
    )
