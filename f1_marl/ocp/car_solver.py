"""One car's problem compiled once and solved many times: alone, or as a best response
to other cars whose node times and lateral offsets are given (NLP parameters).

The start of a race (docs/spec.md, "The start of a race"), whose values are parameters
of every car's problem:

* ``flying`` (the default for one car): v, y and phi at the line are the car's own
  values at the end of its lap (periodic), free for the optimizer;
* ``fixed``: each car's given ``v_init``, ``y_init``, ``phi_init``;
* ``common`` (the default for two or more cars): every car crosses the line at the same
  speed and heading, each at its own time ``t_init`` and offset ``y_init``; the lap's
  end is free. The speed is the first car's ``v_init`` when it gives one (> 0), else
  the start speed of the first car's solo flying lap (solved once per scenario and
  process, :func:`reference_start_speed`); the heading is the first car's ``phi_init``.

So in a game no car's start depends on how the lap ends for it (with ``flying`` a car
that ends its lap in clean air with energy to spare would also start faster). ``fixed``
and ``common`` are the same NLP (:func:`nlp_start`); they differ in the values.
"""

from __future__ import annotations

import dataclasses
import json
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from f1_marl.errors import ScenarioError
from f1_marl.ocp.guess import quasi_steady_guess
from f1_marl.ocp.solution import CarSolution
from f1_marl.ocp.solver import (
    WARM_MU_INIT,
    CompiledNlp,
    NlpResult,
    SolverOptions,
    compile_nlp,
    run_nlp,
)
from f1_marl.ocp.transcription import (
    VEHICLE_PARAM_FIELDS,
    AgentProblem,
    build_agent_problem,
    car_variables,
    pack_variables,
)
from f1_marl.physics.aero import collision_floor_on, collision_margin
from f1_marl.scenario import Scenario, scenario_to_dict

#: Fixed trajectories of other cars: name -> (t [s], y [m], v [m/s]) at the N nodes (v
#: may be left out where no collision floor reads it: a pair (t, y)).
OtherTrajectories = Mapping[str, tuple[np.ndarray, ...]]


@dataclass
class StartPoint:
    """Where IPOPT starts: scaled variables and, for a warm start, multipliers."""

    w: np.ndarray
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None


def build_data(scenario: Scenario) -> dict:
    """The scenario as plain data without what no build depends on (its name,
    description and source file), each car's vehicle parameters without the fields
    that are parameter values (:data:`~f1_marl.ocp.transcription.VEHICLE_PARAM_FIELDS`):
    the common part of :func:`build_key` and the sweep's game-NLP key."""
    data = scenario_to_dict(scenario)
    for key in ("name", "description", "source"):
        data.pop(key, None)
    for car in data["cars"]:
        for key in VEHICLE_PARAM_FIELDS:
            car["params"].pop(key, None)
    return data


def build_digest(data: dict) -> str:
    """16 hex digits of sha256 over ``data`` as sorted JSON: a build's key."""
    import hashlib
    import json

    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def build_key(
    scenario: Scenario, car: str, n_others: int, options: SolverOptions
) -> str:
    """What the compiled NLP of ``car``'s problem (with ``n_others`` other cars as
    parameters) depends on, hashed: the scenario without its cars (:func:`build_data`),
    the car's vehicle parameters but those that are parameter values and the preset's
    name, the number of other cars and the IPOPT options. Two solvers with the same key
    solve the same NLP (a car's start, battery and energy target are parameter values)."""
    data = build_data(scenario)
    params = next(c["params"] for c in data.pop("cars") if c["name"] == car)
    params.pop("name", None)
    return build_digest(
        {"scenario": data, "params": params, "others": n_others, "options": repr(options)}
    )


class CarSolver:
    """The NLP of car ``car`` of ``scenario``, with the cars ``others`` as parameters.

    ``compiled_from``: a solver of the same :func:`build_key` (another car, or another
    case of a sweep) whose compiled NLPs this one shares instead of building its own:
    its problem is this car's own (names, vehicle parameters), the NLP the same."""

    def __init__(
        self,
        scenario: Scenario,
        car: str,
        others: Sequence[str] = (),
        options: SolverOptions | None = None,
        *,
        compiled_from: CarSolver | None = None,
    ) -> None:
        t0 = time.perf_counter()
        spec = scenario.car(car)
        self.scenario = scenario
        self.car = car
        self.others = tuple(others)
        self.options = options or SolverOptions()
        self.mesh = scenario.mesh()
        if self.others:
            check_start_clear(scenario)
        self.problem: AgentProblem = build_agent_problem(
            self.mesh,
            spec.params,
            name=car,
            others=self.others,
            wake=scenario.wake,
            collision=scenario.collision,
            start=nlp_start(scenario),
        )
        pr = self.problem
        self.n_h = int(pr.h.shape[0])
        self.key = build_key(scenario, car, len(self.others), self.options)
        if compiled_from is not None:
            if compiled_from.key != self.key:
                raise ValueError(
                    f"car {car!r}: the solver of {compiled_from.car!r} solves another NLP "
                    "(mesh, vehicle, other cars or options differ); it cannot be shared"
                )
            self.nlp = compiled_from.nlp
            self._variants = compiled_from._variants  # one dict: a variant built once
            self._build_s = time.perf_counter() - t0
            return
        self.nlp: CompiledNlp = compile_nlp(*response_nlp(pr), self.options, name=f"car_{car}")
        self._variants: dict[str, CompiledNlp] = {repr(self.options): self.nlp}
        self._build_s = time.perf_counter() - t0

    @property
    def build_s(self) -> float:
        """Time this solver spent building its problem and IPOPT's derivatives (its
        problem only, when it shares another's compiled NLP) [s]."""
        return self._build_s

    def param_vector(self, others: OtherTrajectories | None = None) -> np.ndarray:
        """NLP parameters: this car's (t_init, E_b0, dE_b_target[, v0, y0, phi0]) then the
        other cars' t and y at the nodes."""
        spec = self.scenario.car(self.car)
        own = self.problem.param_values(
            spec.t_init, spec.params, **start_values(self.scenario, self.car)
        )
        parts = [own]
        for name in self.others:
            if others is None or name not in others:
                raise ValueError(f"best response of {self.car!r} needs the trajectory of {name!r}")
            parts += self._other_nodes(name, others[name])
        return np.concatenate(parts)

    def _other_nodes(self, name: str, trajectory: tuple[np.ndarray, ...]) -> list[np.ndarray]:
        """The q entries of car ``name``: its t, y and v at the nodes, checked (v may be
        left out where this car has no collision floor: zeros, read by nothing)."""
        n = self.mesh.n
        if len(trajectory) not in (2, 3):
            raise ValueError(
                f"trajectory of {name!r} must be (t, y) or (t, y, v), got {len(trajectory)} arrays"
            )
        values = [np.asarray(a, float) for a in trajectory]
        if len(values) == 2:
            if collision_floor_on(self.scenario.car(self.car).params):
                raise ValueError(
                    f"best response of {self.car!r}: its collision ellipse has a distance "
                    f"floor, which reads the other car's speed: give {name!r} as (t, y, v)"
                )
            values.append(np.zeros(n))
        for key, a in zip(("t", "y", "v"), values, strict=True):
            if a.shape != (n,):
                raise ValueError(
                    f"trajectory of {name!r} must have {n} node values, got {key} {a.shape}"
                )
            if not np.all(np.isfinite(a)):
                raise ValueError(f"trajectory of {name!r} holds NaN or infinite values ({key})")
        return values

    def default_start(self) -> StartPoint:
        """Quasi-steady centerline guess (see :mod:`f1_marl.ocp.guess`)."""
        spec = self.scenario.car(self.car)
        X, U, F_acc = quasi_steady_guess(
            self.mesh.s, self.mesh.curvature, self.mesh.slope, spec.params, t_init=spec.t_init
        )
        w = pack_variables(self.problem, X, np.vstack([U, F_acc[None, :]]))
        return StartPoint(np.clip(w, self.problem.lbw, self.problem.ubw))

    def start_from(self, car: CarSolution, with_multipliers: bool = True) -> StartPoint:
        """Start point from a car solution on the same mesh (its multipliers too, when it
        has them for this problem's layout and ``with_multipliers``)."""
        w = car_variables(self.problem, car)
        lam_ok = (
            with_multipliers
            and car.lam_x is not None
            and car.lam_g is not None
            and car.lam_x.shape == (self.nlp.n_var,)
            and car.lam_g.shape == (self.nlp.n_con,)
        )
        return StartPoint(w, car.lam_x if lam_ok else None, car.lam_g if lam_ok else None)

    def solve(
        self,
        others: OtherTrajectories | None = None,
        start: StartPoint | None = None,
        options: SolverOptions | None = None,
    ) -> tuple[CarSolution, NlpResult]:
        """Solve from ``start`` (default: the quasi-steady guess). A start with
        multipliers runs IPOPT's warm start (see :func:`warm_options`). Returns the car's
        solution and IPOPT's result; check ``result.success``."""
        start = start or self.default_start()
        if options is None and start.lam_x is not None:
            options = warm_options(self.options)
        nlp = self._compiled(options or self.options)
        params = self.param_vector(others)
        result = run_nlp(nlp, start.w, params, lam_x0=start.lam_x, lam_g0=start.lam_g)
        return self.car_solution(result.x, params, result), result

    def _compiled(self, options: SolverOptions) -> CompiledNlp:
        """The NLP compiled with ``options`` (IPOPT options are fixed at build time, so
        each distinct set is built once and kept, with the first build's derivatives)."""
        key = repr(options)
        if key not in self._variants:
            pr = self.problem
            self._variants[key] = compile_nlp(
                *response_nlp(pr), options, name=f"car_{self.car}", derivatives_of=self.nlp
            )
        return self._variants[key]

    def car_solution(
        self, w: np.ndarray, params: np.ndarray, result: NlpResult | None = None
    ) -> CarSolution:
        """A :class:`CarSolution` from scaled variables ``w`` and parameters."""
        n_p = int(self.problem.p.shape[0])
        return make_car_solution(
            self.problem,
            w,
            params[:n_p],
            params[n_p:],
            lam_x=None if result is None else result.lam_x,
            lam_g=None if result is None else result.lam_g,
        )


def response_nlp(problem: AgentProblem) -> tuple:
    """The NLP of a car's problem with the other cars as parameters, as
    :func:`~f1_marl.ocp.solver.compile_nlp` takes it: variables w, parameters [p; q],
    cost, constraints [h; g] and their bounds (h = 0)."""
    pr = problem
    n_h = int(pr.h.shape[0])
    return (
        pr.w,
        ca.vertcat(pr.p, pr.q),
        pr.J,
        ca.vertcat(pr.h, pr.g),
        pr.lbw,
        pr.ubw,
        np.concatenate([np.zeros(n_h), pr.lbg]),
        np.concatenate([np.zeros(n_h), pr.ubg]),
    )


def make_car_solution(
    problem: AgentProblem,
    w: np.ndarray,
    p: np.ndarray,
    q: np.ndarray,
    lam_x: np.ndarray | None = None,
    lam_g: np.ndarray | None = None,
) -> CarSolution:
    """A :class:`CarSolution` of ``problem`` at scaled variables ``w``, parameters ``p``
    and other cars' node values ``q`` (multipliers in the single-car NLP layout)."""
    cache = problem.functions()
    if "trajectory" not in cache:
        outputs = [problem.X, problem.U]
        if problem.wake_x is not None:
            outputs += [problem.wake_x, problem.wake_z]
        cache["trajectory"] = ca.Function("trajectory", [problem.w, problem.p, problem.q], outputs)
    out = cache["trajectory"](w, p, q)
    X = np.array(out[0].full())
    U = np.array(out[1].full())
    zeros = np.zeros(U.shape[1])
    return CarSolution(
        name=problem.name,
        params=problem.params,
        states=X,
        controls=U[:5],
        F_acc=U[5],
        c_x_int=np.array(out[2].full()).ravel() if len(out) > 2 else zeros,
        c_z_int=np.array(out[3].full()).ravel() if len(out) > 2 else zeros,
        w=np.array(w, float),
        lam_x=lam_x,
        lam_g=lam_g,
    )


def warm_options(options: SolverOptions, mu_init: float = WARM_MU_INIT) -> SolverOptions:
    """``options`` with IPOPT's primal-dual warm start on and a small initial barrier
    parameter (a start with good multipliers is already nearly complementary)."""
    from dataclasses import replace

    return replace(options, warm_start=True, mu_init=options.mu_init or mu_init)


# --- the start of a race ------------------------------------------------------------


def nlp_start(scenario: Scenario) -> str:
    """The transcription's start mode for ``scenario``: "flying" or "fixed" (a
    "common" start is a fixed start at the common values)."""
    return "flying" if scenario.start == "flying" else "fixed"


_REFERENCE: dict[str, float] = {}
_LOCK = threading.Lock()


def _reference_key(solo: Scenario) -> str:
    data = scenario_to_dict(solo)
    for key in ("name", "description", "source"):
        data.pop(key, None)
    return json.dumps(data, sort_keys=True, default=str)


def reference_start_speed(scenario: Scenario) -> float:
    """Start speed [m/s] of the first car's solo flying lap on the scenario's track and
    mesh (the ``common`` start's speed when no ``v_init`` is given): the first car
    alone, with its own parameters and battery target; solved once per process and
    kept (the scenario's ``_cache`` and a table keyed by the solo scenario's data)."""
    if "reference_start_speed" in scenario._cache:
        return scenario._cache["reference_start_speed"]
    first = scenario.cars[0]
    solo = scenario.replace(
        cars=(dataclasses.replace(first, v_init=0.0, phi_init=0.0, y_init=0.0),),
        start="flying",
    )
    key = _reference_key(solo)
    with _LOCK:
        v0 = _REFERENCE.get(key)
    if v0 is None:
        solo._cache["mesh"] = scenario.mesh()  # same mesh: do not rebuild it
        solver = CarSolver(solo, first.name)
        car, result = solver.solve()
        if not result.success:
            raise ScenarioError(
                f"{scenario.source}: start = 'common' takes the start speed of car "
                f"{first.name!r}'s solo flying lap, and that solve failed ({result.status}); "
                "give the first car a start speed v_init [m/s] instead"
            )
        v0 = float(car.state("v")[0])
        with _LOCK:
            _REFERENCE[key] = v0
    scenario._cache["reference_start_speed"] = v0
    return v0


def common_start_speed(scenario: Scenario) -> float:
    """The speed [m/s] every car of a ``common`` start crosses the line at: the first
    car's v_init if > 0, else :func:`reference_start_speed`."""
    first = scenario.cars[0]
    return first.v_init if first.v_init > 0 else reference_start_speed(scenario)


def start_values(scenario: Scenario, car: str) -> dict[str, float]:
    """The fixed start of ``car`` as NLP parameter values ``v0`` [m/s], ``y0`` [m],
    ``phi0`` [rad] (:data:`~f1_marl.ocp.transcription.FIXED_START_PARAMS`); for a
    ``flying`` start they are not parameters and these are the scenario's values."""
    spec = scenario.car(car)
    if scenario.start == "common":
        first = scenario.cars[0]
        return {"v0": common_start_speed(scenario), "y0": spec.y_init, "phi0": first.phi_init}
    return {"v0": spec.v_init, "y0": spec.y_init, "phi0": spec.phi_init}


def check_start_clear(scenario: Scenario) -> None:
    """ScenarioError when two cars of a fixed or common start begin inside each other's
    collision ellipse (their start times, offsets and speed are given, so the solver
    cannot move them apart: the transcription drops that node's constant constraint)."""
    if scenario.start == "flying" or not scenario.collision or len(scenario.cars) < 2:
        return
    values = {c.name: start_values(scenario, c.name) for c in scenario.cars}
    for i, a in enumerate(scenario.cars):
        for b in scenario.cars[i + 1 :]:
            v_pair = 0.5 * (values[a.name]["v0"] + values[b.name]["v0"])
            t_gap = a.t_init - b.t_init
            y_gap = values[a.name]["y0"] - values[b.name]["y0"]
            for p in (a.params, b.params):
                margin = collision_margin(t_gap, y_gap, p, v=v_pair if v_pair > 0 else None)
                if margin < -1e-9:
                    raise ScenarioError(
                        f"{scenario.source}: cars {a.name!r} and {b.name!r} start inside "
                        f"each other's collision ellipse (time gap {t_gap:g} s, lateral gap "
                        f"{y_gap:g} m at {v_pair:.3g} m/s; the ellipse needs "
                        f"(t_gap/T)^2 + (y_gap/{p.y_gap_min:g} m)^2 >= 1): move one in "
                        "t_init or y_init"
                    )


def resolve_start(scenario: Scenario) -> Scenario:
    """The scenario with a ``common`` start's speed written into every car's v_init
    (unchanged otherwise): a part of it (one car of a game, for a solo lap or a
    training run) then starts as the whole race does, whichever car comes first."""
    if scenario.start != "common" or scenario.cars[0].v_init > 0:
        return scenario
    v0 = common_start_speed(scenario)
    cars = tuple(dataclasses.replace(c, v_init=v0) for c in scenario.cars)
    out = dataclasses.replace(scenario, cars=cars, _cache=dict(scenario._cache))
    return out
