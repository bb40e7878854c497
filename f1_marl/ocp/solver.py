"""IPOPT through CasADi: options, progress, statistics and a clear error on failure."""

from __future__ import annotations

import re
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from f1_marl.errors import InvalidParameterError, SolverError
from f1_marl.validation import flag, positive_number, whole_number

__all__ = [
    "CONVERGED",
    "CompiledNlp",
    "NlpResult",
    "SolverError",  # defined in f1_marl.errors, re-exported here
    "LINEAR_SOLVER",
    "WARM_MU_INIT",
    "SolverOptions",
    "check_ipopt_options",
    "compile_nlp",
    "game_solver_options",
    "raise_if_failed",
    "run_nlp",
]

#: IPOPT's linear solver by default (CasADi's bundled IPOPT has it; ``--linear-solver``).
LINEAR_SOLVER = "mumps"
#: Initial barrier parameter of a warm-started solve (a start with good multipliers is
#: already nearly complementary): the best responses' and the game NLP's.
WARM_MU_INIT = 1e-6

#: IPOPT return statuses that count as converged.
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


@dataclass
class SolverOptions:
    """Settings of one IPOPT solve (fields documented; defaults tuned for this model)."""

    linear_solver: str = LINEAR_SOLVER  # any linear solver IPOPT was built with (ma27, spral...)
    # Tight by default: the replay of a solution's controls is open loop, and braking at
    # a given power is unstable in s (a car slightly too fast brakes slightly less), so a
    # 1e-8 defect grows to ~10 ms over a Catalunya lap; 1e-10 replays to 1e-6 s, for a
    # few more iterations (docs/benchmarks.md).
    tol: float = 1e-10  # IPOPT's overall tolerance (scaled NLP error)
    acceptable_tol: float = 1e-10
    constr_viol_tol: float = 1e-10  # unscaled constraint violation at termination
    max_iter: int = 1500
    verbose: bool = False  # print IPOPT's iteration table
    print_every: int = 1  # with verbose: print every n-th iteration line
    warm_start: bool = False  # IPOPT warm-start options (primal-dual start point)
    mu_init: float | None = None  # initial barrier parameter (None: IPOPT's default)
    warm_bound_push: float = 1e-9  # bound_push/frac with warm_start
    extra: dict[str, Any] = field(default_factory=dict)  # raw IPOPT options

    def __post_init__(self) -> None:
        where = "SolverOptions: field"
        if not isinstance(self.linear_solver, str) or not self.linear_solver:
            raise InvalidParameterError(
                f"{where} 'linear_solver' must be a solver name, got {self.linear_solver!r}"
            )
        for name in ("tol", "acceptable_tol", "constr_viol_tol", "warm_bound_push"):
            positive_number(getattr(self, name), f"{where} {name!r}")
        if self.mu_init is not None:
            positive_number(self.mu_init, f"{where} 'mu_init'")
        whole_number(self.max_iter, f"{where} 'max_iter'", minimum=0)
        whole_number(self.print_every, f"{where} 'print_every'", minimum=1)
        flag(self.verbose, f"{where} 'verbose'")
        flag(self.warm_start, f"{where} 'warm_start'")
        if not isinstance(self.extra, dict) or not all(isinstance(k, str) for k in self.extra):
            raise InvalidParameterError(
                f"{where} 'extra' must be a dict of IPOPT option names to values, got "
                f"{self.extra!r}"
            )
        check_ipopt_options(self.ipopt_options())

    def ipopt_options(self) -> dict[str, Any]:
        """IPOPT option dict for CasADi's nlpsol."""
        opts: dict[str, Any] = {
            "linear_solver": self.linear_solver,
            "tol": self.tol,
            "acceptable_tol": self.acceptable_tol,
            "constr_viol_tol": self.constr_viol_tol,
            "max_iter": self.max_iter,
            "print_level": 5 if self.verbose else 0,
            "print_frequency_iter": max(1, self.print_every),
            "sb": "yes",
        }
        if self.warm_start:
            push = self.warm_bound_push
            opts.update(
                warm_start_init_point="yes",
                warm_start_bound_push=push,
                warm_start_bound_frac=push,
                warm_start_slack_bound_push=push,
                warm_start_slack_bound_frac=push,
                warm_start_mult_bound_push=push,
            )
        if self.mu_init is not None:
            opts["mu_init"] = self.mu_init
        opts.update(self.extra)
        return opts


_ACCEPTED_OPTIONS: set[str] = set()  # option sets IPOPT took already (checked once each)


def game_solver_options(**changes: Any) -> SolverOptions:
    """The IPOPT settings of a game's outer NLP (``GameOptions.game_solver``), with
    ``changes``: warm started (``mu_init`` :data:`WARM_MU_INIT`), at most 1000
    iterations, ``tol`` 1e-8 and ``acceptable_tol`` 1e-6. The outer NLP is a relaxed
    MPCC: its overall error stalls near 1e-9, so it stops at 1e-8 (the constraint
    violation, which the replay needs small, stays at the default 1e-10)."""
    settings: dict[str, Any] = {
        "warm_start": True, "mu_init": WARM_MU_INIT, "max_iter": 1000, "tol": 1e-8,
        "acceptable_tol": 1e-6,
    }
    return SolverOptions(**{**settings, **changes})


def _ipopt_refusal(options: dict[str, Any]) -> str | None:
    """IPOPT's reason for refusing ``options`` on a one-variable NLP, or None. Only
    builds the solver (no solve): a linear solver is loaded at the first solve."""
    x = ca.SX.sym("x")
    settings = {"ipopt": {**options, "print_level": 0, "sb": "yes"}, "print_time": False}
    try:
        ca.nlpsol("option_check", "ipopt", {"x": x, "f": x * x}, settings)
    except RuntimeError as exc:
        lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
        # the last line is IPOPT's reason, after CasADi's "file.cpp:123: " prefix
        return re.sub(r"^\S+:\d+: ", "", lines[-1]) if lines else "refused"
    return None


def check_ipopt_options(options: dict[str, Any]) -> None:
    """Raise :class:`InvalidParameterError` naming every option IPOPT refuses (an unknown
    name, a value of the wrong type or out of range, an unknown linear solver) before
    any problem is built."""
    key = repr(sorted(options.items()))
    if key in _ACCEPTED_OPTIONS:
        return
    if _ipopt_refusal(options) is not None:
        refused = [
            f"{name}={value!r} ({reason})"
            for name, value in options.items()
            if (reason := _ipopt_refusal({name: value})) is not None
        ]
        hint = (
            " (CasADi's bundled IPOPT has the linear solvers 'mumps' and 'spral'; HSL "
            "solvers need libhsl)"
            if any(text.startswith("linear_solver=") for text in refused)
            else ""
        )
        raise InvalidParameterError(
            "SolverOptions: IPOPT rejected its options: "
            + ("; ".join(refused) or repr(options))
            + hint
        )
    _ACCEPTED_OPTIONS.add(key)


@dataclass
class NlpResult:
    """Outcome of one IPOPT solve: primal-dual point and statistics."""

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    f: float
    g: np.ndarray
    status: str
    success: bool
    iterations: int
    solve_s: float  # wall time of the IPOPT call [s]
    stats: dict[str, Any]


@dataclass
class CompiledNlp:
    """An NLP given to IPOPT once (the build), solvable many times."""

    solver: Any
    n_var: int
    n_con: int
    build_s: float
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray


def compile_nlp(
    x: ca.SX,
    p: ca.SX,
    f: ca.SX,
    g: ca.SX,
    lbx,
    ubx,
    lbg,
    ubg,
    options: SolverOptions,
    name: str = "nlp",
    derivatives_of: CompiledNlp | None = None,
) -> CompiledNlp:
    """Build the IPOPT solver for ``min f(x, p) s.t. lbg <= g(x, p) <= ubg, lbx <= x <= ubx``.

    ``derivatives_of``: an earlier build of the same ``x, p, f, g`` (other IPOPT
    options), whose gradient, Jacobian and Hessian functions this one takes instead
    of deriving them again: the symbolic derivatives are most of a build (a Catalunya
    best response: 0.9 s instead of 3.5 s), and the solves are the same bit for bit."""
    t0 = time.perf_counter()
    nlp = {"x": x, "p": p, "f": f, "g": g}
    settings = {
        "ipopt": options.ipopt_options(),
        "print_time": False,
        "error_on_fail": False,
        "record_time": True,
    }
    if derivatives_of is not None:
        built = derivatives_of.solver
        settings.update(
            grad_f=built.get_function("nlp_grad_f"),
            jac_g=built.get_function("nlp_jac_g"),
            hess_lag=built.get_function("nlp_hess_l"),
        )
    try:
        solver = ca.nlpsol(name, "ipopt", nlp, settings)
    except RuntimeError as exc:  # options are checked in SolverOptions; this is a fallback
        reason = [line for line in str(exc).splitlines() if line.strip()][-1:]
        raise SolverError(
            f"IPOPT rejected its options (linear_solver={options.linear_solver!r}, extra "
            f"{options.extra}): {''.join(reason).strip()}",
            status="Invalid_Option",
        ) from None
    return CompiledNlp(
        solver=solver,
        n_var=int(x.shape[0]),
        n_con=int(g.shape[0]),
        build_s=time.perf_counter() - t0,
        lbx=np.asarray(lbx, float),
        ubx=np.asarray(ubx, float),
        lbg=np.asarray(lbg, float),
        ubg=np.asarray(ubg, float),
    )


def run_nlp(
    nlp: CompiledNlp,
    x0: np.ndarray,
    p: np.ndarray,
    *,
    lam_x0: np.ndarray | None = None,
    lam_g0: np.ndarray | None = None,
    lbx: np.ndarray | None = None,
    ubx: np.ndarray | None = None,
    lbg: np.ndarray | None = None,
    ubg: np.ndarray | None = None,
) -> NlpResult:
    """Solve a compiled NLP from x0 (and multipliers, for a warm start). Never raises on
    non-convergence: check ``result.success`` (see :func:`raise_if_failed`)."""
    args = dict(
        x0=x0,
        p=p,
        lbx=nlp.lbx if lbx is None else lbx,
        ubx=nlp.ubx if ubx is None else ubx,
        lbg=nlp.lbg if lbg is None else lbg,
        ubg=nlp.ubg if ubg is None else ubg,
    )
    if lam_x0 is not None:
        args["lam_x0"] = lam_x0
    if lam_g0 is not None:
        args["lam_g0"] = lam_g0
    t0 = time.perf_counter()
    with _interrupts_stop_ipopt() as interrupted:
        out = nlp.solver(**args)
    if interrupted:  # Ctrl-C during the solve: a request to stop, never a result
        raise interrupted[0]
    elapsed = time.perf_counter() - t0
    stats = dict(nlp.solver.stats())
    status = str(stats.get("return_status", "unknown"))
    x = np.array(out["x"].full()).ravel()
    finite = bool(np.all(np.isfinite(x)))
    return NlpResult(
        x=x,
        lam_x=np.array(out["lam_x"].full()).ravel(),
        lam_g=np.array(out["lam_g"].full()).ravel(),
        f=float(out["f"]),
        g=np.array(out["g"].full()).ravel(),
        status=status,
        success=status in CONVERGED and finite,
        iterations=int(stats.get("iter_count", -1)),
        solve_s=elapsed,
        stats=_plain_stats(stats),
    )


@contextmanager
def _interrupts_stop_ipopt() -> Iterator[list[BaseException]]:
    """Around an IPOPT call: Ctrl-C stops the solve and is raised after it.

    CasADi checks for signals between IPOPT iterations; the KeyboardInterrupt that
    Python's handler raises there is caught by IPOPT and becomes the return status
    ``NonIpopt_Exception_Thrown``, i.e. an ordinary failed solve (measured with casadi
    3.8.2). This wraps the SIGINT handler so that the exception it raises is also kept
    (in the yielded list) for the caller to raise once IPOPT has returned. A handler
    that does not raise (a caller's own "stop after this job") is left to act alone;
    SIG_IGN and non-main threads (no signal handlers there) are left as they are.
    """
    caught: list[BaseException] = []
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return
    previous = signal.getsignal(signal.SIGINT)
    if not callable(previous):
        yield caught
        return

    def handler(signum: int, frame: Any) -> None:
        try:
            previous(signum, frame)
        except BaseException as exc:
            caught.append(exc)
            raise

    signal.signal(signal.SIGINT, handler)
    try:
        yield caught
    finally:
        signal.signal(signal.SIGINT, previous)


def _plain_stats(stats: dict[str, Any]) -> dict[str, Any]:
    keep = (
        "return_status",
        "iter_count",
        "success",
        "t_wall_total",
        "t_proc_total",
        "n_call_nlp_f",
        "n_call_nlp_grad_f",
        "n_call_nlp_jac_g",
        "n_call_nlp_hess_l",
        "t_wall_nlp_f",
        "t_wall_nlp_g",
        "t_wall_nlp_grad_f",
        "t_wall_nlp_jac_g",
        "t_wall_nlp_hess_l",
        "unified_return_status",
    )
    out = {}
    for key in keep:
        if key in stats:
            value = stats[key]
            out[key] = value if isinstance(value, (int, float, str, bool)) else str(value)
    return out


def raise_if_failed(result: NlpResult, what: str, solution: Any = None) -> None:
    """Raise :class:`SolverError` (with IPOPT's status and the last iterate) unless the
    solve converged."""
    if result.success:
        return
    if result.status == "Invalid_Option":
        raise SolverError(
            f"{what}: IPOPT refused its options (status Invalid_Option), e.g. a linear solver"
            " this IPOPT does not have (CasADi's bundled IPOPT has 'mumps' and 'spral'; HSL"
            " solvers need libhsl)",
            status=result.status,
            result=result,
            solution=solution,
        )
    raise SolverError(
        f"{what}: IPOPT did not converge (status {result.status}, "
        f"{result.iterations} iterations); the last iterate is kept in error.result"
        + (" and error.solution" if solution is not None else ""),
        status=result.status,
        result=result,
        solution=solution,
    )
