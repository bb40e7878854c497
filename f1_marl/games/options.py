"""Settings of the KKT games (Nash, Stackelberg, refined Stackelberg): the start point,
the Scholtes stages, verification and repair (see :mod:`f1_marl.games.strategy`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from f1_marl.errors import InvalidParameterError
from f1_marl.games.response import THOROUGH_STARTS
from f1_marl.games.start_kinds import parse_start
from f1_marl.ocp.solver import SolverOptions, game_solver_options
from f1_marl.validation import finite_number, flag, names, positive_number, whole_number


@dataclass
class GameOptions:
    """Settings of a KKT game solve (times in s)."""

    eps_schedule: Sequence[float] = (1e-6,)  # Scholtes relaxation per stage
    start_sweeps: int = 2  # IBR sweeps for the start point ...
    start_first: Sequence[str] = ("solo", "solo:+1.0", "solo:-1.0")  # ... first sweep from
    start_later: Sequence[str] = ("multipliers",)  # ... and later sweeps from these starts
    verify: bool = True  # compute every car's exploitability ...
    verify_starts: Sequence[str] = THOROUGH_STARTS  # ... from these
    restarts: int = 1  # extra primal restarts in every verification response
    exploit_tol: float = 1e-3  # repair the start when a car can gain more than this
    repairs: int = 2  # at most this many repaired re-solves
    # Cost weight of the KKT solves after a repair: 0 finds the KKT point nearest the
    # repaired start (the summed laps pulled it to one where a car can gain; Monza).
    repair_cost_weight: float = 0.0
    # ... and their Scholtes stages. A last stage at 1e-8 took Catalunya's A from 0.95 ms
    # (the relaxation's slack) to 0.01 ms exploitable but moved B to a stationary point
    # 3.3 ms from its best response: not the default.
    repair_eps_schedule: Sequence[float] = (1e-6,)
    jobs: int = 1  # processes for the starts of every best response (same results)
    # Nash: when the start point is a fixed point of the best responses, replay and
    # verify it first and, replaying and verified, return it without the KKT solve (status
    # best_response_fixed_point; the game NLP is then not built). On by default: a
    # fixed point of every car's best response passing the verification's own test is
    # an equilibrium, and on the compact track at its default mesh (N = 430) the KKT
    # solve from such a fixed point ran into its 1000-iteration limit (538 s,
    # docs/games.md "The fixed point as the result").
    start_fixed_point: bool = True
    repair_responses: int = 6  # best responses a repair computes before the KKT re-solve, at most
    # Mesh continuation (f1_marl.games.continuation): the game first solved on a mesh of
    # this many nodes, its equilibrium the start of the solve on the scenario's mesh
    coarse_mesh_n: int | None = None
    # the outer NLP's IPOPT settings (a relaxed MPCC: f1_marl.ocp.solver.game_solver_options)
    game_solver: SolverOptions = field(default_factory=game_solver_options)
    car_solver: SolverOptions = field(default_factory=SolverOptions)

    def __post_init__(self) -> None:
        where = "GameOptions: field"
        if isinstance(self.eps_schedule, str) or not isinstance(self.eps_schedule, Sequence):
            raise InvalidParameterError(
                f"{where} 'eps_schedule' must be a list of numbers > 0, got {self.eps_schedule!r}"
            )
        if not self.eps_schedule:
            raise InvalidParameterError(f"{where} 'eps_schedule' needs at least one stage")
        for i, eps in enumerate(self.eps_schedule):
            positive_number(eps, f"{where} 'eps_schedule' (stage {i + 1})")
        repair = self.repair_eps_schedule
        if isinstance(repair, str) or not isinstance(repair, Sequence) or not repair:
            raise InvalidParameterError(
                f"{where} 'repair_eps_schedule' must be a non-empty list of numbers > 0, "
                f"got {repair!r}"
            )
        for i, eps in enumerate(repair):
            positive_number(eps, f"{where} 'repair_eps_schedule' (stage {i + 1})")
        whole_number(self.start_sweeps, f"{where} 'start_sweeps'", minimum=1)
        for name in ("start_first", "start_later", "verify_starts"):
            for kind in names(getattr(self, name), f"{where} {name!r}"):
                try:
                    parse_start(kind)
                except ValueError as exc:
                    raise InvalidParameterError(f"{where} {name!r}: {exc}") from None
        flag(self.verify, f"{where} 'verify'")
        flag(self.start_fixed_point, f"{where} 'start_fixed_point'")
        whole_number(self.restarts, f"{where} 'restarts'", minimum=0)
        finite_number(self.exploit_tol, f"{where} 'exploit_tol'", minimum=0.0)
        whole_number(self.repairs, f"{where} 'repairs'", minimum=0)
        whole_number(self.repair_responses, f"{where} 'repair_responses'", minimum=1)
        whole_number(self.jobs, f"{where} 'jobs'", minimum=1)
        if self.coarse_mesh_n is not None:
            whole_number(self.coarse_mesh_n, f"{where} 'coarse_mesh_n'", minimum=10)
        finite_number(self.repair_cost_weight, f"{where} 'repair_cost_weight'", minimum=0.0)
        for name in ("game_solver", "car_solver"):
            if not isinstance(getattr(self, name), SolverOptions):
                raise InvalidParameterError(
                    f"{where} {name!r} must be a SolverOptions, got {getattr(self, name)!r}"
                )
