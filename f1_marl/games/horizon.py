"""The game over the next stretch of track from the race's current state (receding
horizon, docs/closed-loop.md): the window's values, its best responses and its KKT
Nash game, built once per window size and warm started from the previous window.

A window is the lap mesh's nodes ``k0 .. k0 + n - 1``; it ends at the lap's line at
the latest (each lap is planned to its line: the race's end, where the cost is the
time at the line, as in the lap game). Elsewhere its end is free and valued by the
car's solo optimum (its plan): the time to go changes linearly with the end speed and
the energies used (the plan's costates there, from the multipliers of its Euler
defects: first order in the end state), and the window may use what the lap's budgets
have left.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from f1_marl.games.game import GameNLP, run_stages
from f1_marl.ocp.car_solver import (
    build_data,
    build_digest,
    make_car_solution,
    response_nlp,
    warm_options,
)
from f1_marl.ocp.solution import CarSolution
from f1_marl.ocp.solver import (
    CompiledNlp,
    NlpResult,
    SolverOptions,
    compile_nlp,
    game_solver_options,
    run_nlp,
)
from f1_marl.ocp.transcription import (
    STATE_SCALE,
    WINDOW_SCALARS,
    AgentProblem,
    build_window_problem,
    pack_variables,
)
from f1_marl.physics import STATE_NAMES
from f1_marl.physics.aero_modes import aero_mask, aero_modes_active
from f1_marl.scenario import Scenario
from f1_marl.vehicle import VehicleParams

_ROW = {key: i for i, key in enumerate(STATE_NAMES)}
#: Scholtes relaxation of the window game (one stage, as the lap game's default).
WINDOW_EPS = 1e-6
#: A car absent from the race (retired, finished) is put this far behind [s]: no wake,
#: no collision, so every window problem keeps its other cars.
ABSENT_GAP_S = 30.0


@dataclass(frozen=True)
class CarNow:
    """One car at the window's start: its state there (t [s], v [m/s], y [m], phi
    [rad], E_b [J]), what it used of this lap's budgets so far (E_f, E_K2ES [J]) and its
    battery at this lap's line [J]. For another car the unobserved parts (battery and
    budgets) are its plan's (:func:`estimated_now`)."""

    t: float
    v: float
    y: float
    phi: float
    E_b: float
    E_f_used: float
    E_K2ES_used: float
    E_b_lap_start: float


#: The states whose end values a window's terminal value prices (their costates).
VALUED_STATES = ("v", "E_f", "E_b", "E_K2ES")


@dataclass
class CarPlan:
    """A car's reference: its solo optimum on the lap mesh and its costates at every
    node (``value[key]``: the change of its time to go per unit of state ``key`` added
    there, [s per m/s] for v and [s/J] for the energies; 0 at the line)."""

    solution: CarSolution
    value: dict[str, np.ndarray]

    @classmethod
    def of(cls, solution: CarSolution) -> CarPlan:
        """The plan of a solo-optimum solution (it needs the solve's multipliers)."""
        return cls(solution, costates(solution))

    def state(self, key: str) -> np.ndarray:
        """The plan's state ``key`` at the lap's nodes."""
        return self.solution.state(key)


def costates(car: CarSolution) -> dict[str, np.ndarray]:
    """The costates of :data:`VALUED_STATES` at the N nodes of a car's optimum: the
    change of its remaining lap time per unit of a state added at a node, from the
    multipliers of the Euler defects (defect k is (x_{k+1} - step(x_k)) / scale, so
    adding dx to x_{k+1} changes the optimal cost by -lam_k dx / scale) [s per unit].
    Node 0 repeats node 1; the last node (the line) is 0."""
    if car.lam_g is None:
        raise ValueError(
            f"car {car.name!r}: its solution has no multipliers, so no costates; solve it "
            "again (f1_marl.ocp.car_solver.CarSolver) rather than loading an old file"
        )
    n = car.states.shape[1]
    lam = np.asarray(car.lam_g[: 7 * (n - 1)], float).reshape(n - 1, 7)
    out = {}
    for key in VALUED_STATES:
        value = np.zeros(n)
        value[1:] = -lam[:, _ROW[key]] / STATE_SCALE[_ROW[key]]
        value[0] = value[1]
        value[-1] = 0.0
        out[key] = value
    return out


@dataclass(frozen=True)
class Window:
    """Nodes ``k0 .. k0 + n_nodes - 1`` of the lap mesh."""

    k0: int
    n_nodes: int

    @property
    def k_end(self) -> int:
        """The window's last node."""
        return self.k0 + self.n_nodes - 1


def window_at(k0: int, steps: int, mesh_nodes: int) -> Window:
    """The window of ``steps`` steps from node ``k0``, cut at the line (node N-1)."""
    if not 0 <= k0 < mesh_nodes - 1:
        raise ValueError(f"window start node {k0} outside the lap's 0..{mesh_nodes - 2}")
    if steps < 1:
        raise ValueError(f"a window needs at least 1 step, got {steps}")
    return Window(k0, min(steps, mesh_nodes - 1 - k0) + 1)


def steps_for(horizon_m: float, mesh: object) -> int:
    """Steps of the lap mesh that cover ``horizon_m`` [m] (at least 2)."""
    return max(2, int(round(horizon_m / float(np.mean(mesh.ds)))))


#: share of a battery shortfall (against the plan's path to the lap's target) that one
#: window must make up
RECOVER_SHARE = 0.5
#: nodes over which a window's track margin grows from 0 at its start to its full
#: width (the start is where the car is, perhaps on the limit)
MARGIN_NODES = 4


def window_values(
    mesh: object,
    window: Window,
    params: VehicleParams,
    now: CarNow,
    plan: CarPlan,
    track_margin: float = 0.0,
    clear_margin: float = 0.0,
) -> np.ndarray:
    """The parameter vector of one car's window problem
    (:func:`~f1_marl.ocp.transcription.build_window_problem`): the start ``now``; a
    window that ends at the line has the lap's budgets left (fuel, K2ES, the battery
    target) and no terminal value, one that ends before it the fuel and K2ES the lap
    has left as caps and the plan's costates at its end as the value of its end speed
    and energies; both a battery floor at the end: what the plan's rest of the lap
    needs to meet the target (less :data:`RECOVER_SHARE` of a shortfall).
    ``track_margin`` [m] narrows the track limits from both sides (from
    :data:`MARGIN_NODES` on): a plan that rides the limits leaves them in the env at the
    first deviation from what it predicted of the other cars; ``clear_margin`` widens
    the collision ellipse kept clear of (by sqrt(1 + clear_margin) in both
    semi-axes), for the same reason."""
    k0, k1 = window.k0, window.k_end
    at_line = k1 == mesh.n - 1
    E_b = plan.state("E_b")
    # The battery the plan's rest of the lap needs to meet the target (the plan's slack
    # at the line may be used); a car short of that by more than its plan's window
    # makes up is asked for half the shortfall per window (all of it may not be
    # reachable in one window, and an infeasible window drives nothing).
    needed = now.E_b_lap_start + params.dE_b_target - (E_b[-1] - E_b[k1])
    on_plan = now.E_b + (E_b[k1] - E_b[k0])
    E_b_end_min = needed if needed <= on_plan else on_plan + RECOVER_SHARE * (needed - on_plan)
    values = {key: 0.0 if at_line else float(plan.value[key][k1]) for key in VALUED_STATES}
    scalars = {
        "t_init": now.t,
        "E_b0": now.E_b,
        "dE_b_target": E_b_end_min - now.E_b,
        "v0": now.v,
        "y0": now.y,
        "phi0": now.phi,
        "E_f_cap": max(params.E_f_max - now.E_f_used, 0.0),
        "E_K2ES_cap": max(params.E_K2ES_max - now.E_K2ES_used, 0.0),
        "value_v": values["v"],
        "v_ref": 0.0 if at_line else float(plan.state("v")[k1]),
        "value_E_f": values["E_f"],
        "value_E_b": values["E_b"],
        "value_E_K2ES": values["E_K2ES"],
        "clear_margin": clear_margin,
    }
    steps = slice(k0, k1)
    arrays = [mesh.ds[steps], mesh.curvature[steps], mesh.slope[steps]]
    if aero_modes_active(params):
        arrays.append(aero_mask(mesh, params)[steps])
    y_min, y_max = mesh.y_bounds(params.w_car)
    inset = track_margin * np.minimum(np.arange(window.n_nodes) / MARGIN_NODES, 1.0)
    arrays += [y_min[k0 : k1 + 1] + inset, y_max[k0 : k1 + 1] - inset]
    return np.concatenate([[scalars[k] for k in WINDOW_SCALARS], *arrays])


def estimated_now(plan: CarPlan, k0: int, t: float, v: float, y: float, phi: float) -> CarNow:
    """Another car at node ``k0`` as a team sees it: its observed time, speed, offset
    and heading; its battery and what it used of the lap's budgets are its plan's at
    that node (not observed)."""
    return CarNow(
        t=t,
        v=v,
        y=y,
        phi=phi,
        E_b=float(plan.state("E_b")[k0]),
        E_f_used=float(plan.state("E_f")[k0]),
        E_K2ES_used=float(plan.state("E_K2ES")[k0]),
        E_b_lap_start=float(plan.state("E_b")[0]),
    )


def plan_guess(plan: CarPlan, window: Window, now: CarNow) -> np.ndarray:
    """States (7 x n) and interval variables (6 x n-1), stacked as (13, n) with the
    last column of the controls' rows unused, of the plan on the window, moved to
    ``now``'s time, battery and budgets."""
    k0, n = window.k0, window.n_nodes
    X = plan.solution.states[:, k0 : k0 + n].copy()
    X[_ROW["t"]] += now.t - X[_ROW["t"], 0]
    X[_ROW["E_f"]] -= X[_ROW["E_f"], 0]
    X[_ROW["E_K2ES"]] -= X[_ROW["E_K2ES"], 0]
    X[_ROW["E_b"]] += now.E_b - X[_ROW["E_b"], 0]
    U = np.vstack([plan.solution.controls, plan.solution.F_acc])[:, k0 : k0 + n - 1]
    return anchored(_stack(X, U), now)


def shifted_guess(
    previous: CarSolution, k_prev: int, plan: CarPlan, window: Window, now: CarNow
) -> np.ndarray:
    """The previous window's solution moved to the new window (the nodes they share),
    the plan beyond it continued from the previous window's last node."""
    out = plan_guess(plan, window, now)
    d = window.k0 - k_prev
    X_prev = previous.states
    shared = min(X_prev.shape[1] - d, window.n_nodes)
    if d < 0 or shared < 2:
        return out
    X_old = X_prev[:, d : d + shared].copy()
    for key in ("E_f", "E_K2ES"):
        X_old[_ROW[key]] -= X_old[_ROW[key], 0]
    U_old = np.vstack([previous.controls, previous.F_acc])[:, d : d + shared - 1]
    X, U = _unstack(out)
    tail_shift = X_old[:, -1] - X[:, shared - 1]
    for key in ("t", "E_f", "E_K2ES", "E_b"):
        X[_ROW[key], shared - 1 :] += tail_shift[_ROW[key]]
    X[:, :shared] = X_old
    U[:, : shared - 1] = U_old
    return anchored(_stack(X, U), now)


#: nodes over which a guess's speed, offset and heading are blended from the measured
#: start into the guess (a prediction that starts elsewhere than the car is would put
#: it, in another car's problem, where it cannot be: inside that car's ellipse)
ANCHOR_NODES = 20


def anchored(guess: np.ndarray, now: CarNow) -> np.ndarray:
    """``guess`` (13, n) moved to start at ``now``: time and battery by a constant
    offset, speed, offset and heading by one that fades out over :data:`ANCHOR_NODES`."""
    out = np.array(guess, float)
    X = out[:7]
    n = X.shape[1]
    X[_ROW["t"]] += now.t - X[_ROW["t"], 0]
    X[_ROW["E_b"]] += now.E_b - X[_ROW["E_b"], 0]
    fade = np.clip(1.0 - np.arange(n) / ANCHOR_NODES, 0.0, 1.0)
    for key in ("v", "y", "phi"):
        X[_ROW[key]] += (getattr(now, key) - X[_ROW[key], 0]) * fade
    return out


def _stack(X: np.ndarray, U: np.ndarray) -> np.ndarray:
    return np.vstack([X, np.hstack([U, np.zeros((U.shape[0], 1))])])


def _unstack(guess: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    X = guess[:7].copy()
    U = guess[7:, :-1].copy()
    return X, U


def node_tyv(guess_or_car: np.ndarray | CarSolution) -> tuple[np.ndarray, ...]:
    """(t, y, v) at the nodes of a guess (13, n) or a car solution."""
    X = guess_or_car.states if isinstance(guess_or_car, CarSolution) else guess_or_car[:7]
    return X[_ROW["t"]], X[_ROW["y"]], X[_ROW["v"]]


def constant_speed(now: CarNow, mesh: object, window: Window) -> tuple[np.ndarray, ...]:
    """(t, y, v) at the window's nodes of a car that keeps its speed and offset: the
    prediction of the single-car receding horizon (``mpc``) for the other cars."""
    s = mesh.s[window.k0 : window.k_end + 1] - mesh.s[window.k0]
    v = max(now.v, 1.0)
    n = window.n_nodes
    return now.t + s / v, np.full(n, now.y), np.full(n, now.v)


def absent(now: CarNow, window: Window) -> tuple[np.ndarray, ...]:
    """(t, y, v) of a car not in the race any more: far behind, out of every ellipse."""
    n = window.n_nodes
    return np.full(n, now.t + ABSENT_GAP_S), np.zeros(n), np.full(n, now.v)


def keep_clear(car: str, nows: Mapping[str, CarNow | None]) -> dict[str, float]:
    """Which other cars car ``car``'s response keeps clear of (1) or not (0): those that
    start the window ahead of it or level. Keeping clear is the car behind's part (as
    the sporting rules have it): with a prediction of the car behind held fixed, the car
    ahead's response is infeasible wherever that prediction runs into it (a car behind
    predicted to brake later than the car ahead can). The car behind's wake still acts
    on it (it may pass within the window). A fixed point of such responses is an
    equilibrium of the game in which every car keeps clear of every other: each car's
    rows hold there (the pair's rows are the same inequality), and a response optimal
    without some rows is optimal with them."""
    mine = nows[car]
    return {
        other: float(now is None or now.t <= mine.t) for other, now in nows.items() if other != car
    }


# --- warm starts: the previous window's primal-dual point, shifted -------------------

#: Constraint blocks of a window problem with one row per step, and with one row per
#: free node (1 .. n-1); the others are single rows (budgets, caps).
_STEP_BLOCKS = (
    "mguk_power",
    "k2es_counts_harvest",
    "force_split",
    "envelope_acc",
    "envelope_dec",
    "mguk_derating",
)
_NODE_BLOCKS = ("track_left", "track_right")


@dataclass(frozen=True)
class Positions:
    """What each entry of a window problem's vectors is (``kind``, an integer code) and
    where along the window (``pos``: node or step index; -1 for single rows), for the
    variables w and the constraints [h; g] (Euler defects, then the rows)."""

    w: tuple[np.ndarray, np.ndarray]
    hg: tuple[np.ndarray, np.ndarray]


def positions(problem: AgentProblem) -> Positions:
    """The :class:`Positions` of a window problem."""
    m = problem.w_map
    w_kind = np.where(m.is_state, m.row, 100 + m.row).astype(int)
    n_steps = problem.n_nodes - 1
    h_kind = np.tile(np.arange(7), n_steps)
    h_pos = np.repeat(np.arange(n_steps), 7)
    n_g = int(problem.g.shape[0])
    g_kind = np.zeros(n_g, int)
    g_pos = np.full(n_g, -1)
    for code, block in enumerate(problem.g_blocks):
        rows = np.arange(block.start, block.stop)
        g_kind[rows] = 1000 + code
        collision = block.name.startswith("collision_")
        if block.name in _STEP_BLOCKS and rows.size == n_steps:
            g_pos[rows] = np.arange(n_steps)
        elif (block.name in _NODE_BLOCKS or collision) and rows.size == n_steps:
            g_pos[rows] = np.arange(1, n_steps + 1)
    return Positions(
        (w_kind, m.col.astype(int)),
        (np.concatenate([h_kind, g_kind]), np.concatenate([h_pos, g_pos])),
    )


def shift_index(
    old: tuple[np.ndarray, np.ndarray], new: tuple[np.ndarray, np.ndarray], d: int
) -> np.ndarray:
    """For each entry of ``new`` the index of the entry of ``old`` of the same kind at
    position + ``d`` (single rows: the same kind), -1 where the old vector has none."""
    table = {(int(k), int(p)): i for i, (k, p) in enumerate(zip(*old, strict=True))}
    kinds, pos = new
    return np.array(
        [
            table.get((int(k), int(p) + d if p >= 0 else -1), -1)
            for k, p in zip(kinds, pos, strict=True)
        ],
        dtype=int,
    )


def _moved(values: np.ndarray, index: np.ndarray, fill: np.ndarray | float) -> np.ndarray:
    out = np.broadcast_to(np.asarray(fill, float), index.shape).copy()
    have = index >= 0
    out[have] = values[index[have]]
    return out


# --- the compiled problems, one per window size ---------------------------------------


def _now_of(values: np.ndarray) -> CarNow:
    """The start a window's parameter vector holds (time, speed, offset, heading,
    battery; the budgets are not needed where this is used)."""
    p = dict(zip(WINDOW_SCALARS, values[: len(WINDOW_SCALARS)], strict=True))
    return CarNow(p["t_init"], p["v0"], p["y0"], p["phi0"], p["E_b0"], 0.0, 0.0, 0.0)


class WindowResponse:
    """One car's window problem with the other cars' node (t, y, v) as parameters: the
    best response on a window, and the single-car receding horizon's problem."""

    def __init__(self, scenario: Scenario, car: str, n_nodes: int, options: SolverOptions) -> None:
        t0 = time.perf_counter()
        others = [c for c in scenario.car_names if c != car]
        self.car = car
        self.others = tuple(others)
        self.problem: AgentProblem = build_window_problem(
            n_nodes,
            scenario.car(car).params,
            name=car,
            others=others,
            wake=scenario.wake,
            collision=scenario.collision,
        )
        pr = self.problem
        self._args = response_nlp(pr)
        self.nlp: CompiledNlp = compile_nlp(*self._args, options, name=f"window_{car}")
        self.warm_nlp: CompiledNlp = compile_nlp(
            *self._args,
            warm_options(options),
            name=f"window_{car}_warm",
            derivatives_of=self.nlp,
        )
        self.positions = positions(pr)
        self.build_s = time.perf_counter() - t0

    def shifted_duals(
        self, old: WindowResponse, car: CarSolution, d: int
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """The multipliers of ``car`` (a solution of ``old``'s problem) moved ``d`` steps
        into this problem's layout (0 where the old window has none), or None."""
        if car.lam_x is None or car.lam_g is None:
            return None
        (w_new, g_new), (w_old, g_old) = (
            (self.positions.w, self.positions.hg),
            (old.positions.w, old.positions.hg),
        )
        return (
            _moved(car.lam_x, shift_index(w_old, w_new, d), 0.0),
            _moved(car.lam_g, shift_index(g_old, g_new, d), 0.0),
        )

    def solve(
        self,
        values: np.ndarray,
        others: Mapping[str, tuple[np.ndarray, ...]],
        guess: np.ndarray,
        duals: tuple[np.ndarray, np.ndarray] | None = None,
        clear: Mapping[str, float] | None = None,
        deadline: float | None = None,
    ) -> tuple[CarSolution, NlpResult]:
        """Solve from ``guess`` (13, n) for window parameters ``values``
        (:func:`window_values`) and the other cars' (t, y, v) at the nodes, keeping
        clear of those ``clear`` gives 1 (default: all); with ``duals`` (lam_x, lam_g)
        IPOPT's warm start, cold from the same point if that fails. No retry starts
        after ``deadline`` (a ``time.perf_counter()`` value)."""
        def in_time() -> bool:
            return deadline is None or time.perf_counter() < deadline

        clear = clear or {}
        values = np.concatenate([values, [float(clear.get(o, 1.0)) for o in self.others]])
        X, U = _unstack(guess)
        pr = self.problem
        w0 = np.clip(pack_variables(pr, X, U), pr.lbw, pr.ubw)
        q = (
            np.concatenate([np.concatenate(others[o]) for o in self.others])
            if self.others
            else np.zeros(0)
        )
        p = np.concatenate([values, q])
        iterations = 0
        if duals is not None:
            result = run_nlp(self.warm_nlp, w0, p, lam_x0=duals[0], lam_g0=duals[1])
            iterations = result.iterations
        if duals is None or (not result.success and in_time()):
            result = run_nlp(self.nlp, w0, p)
            iterations += result.iterations
        if not result.success and self.others and in_time():
            # IPOPT can stop at a point of local infeasibility from a guess near another
            # car (measured: a car 0.44 s behind another before a hairpin, from the
            # previous window's guess); alone first, then from there with the others,
            # it converged (35 + 43 iterations).
            far = np.concatenate(absent(_now_of(values), Window(0, pr.n_nodes)))
            alone = np.concatenate([far for _ in self.others])
            first = run_nlp(self.nlp, w0, np.concatenate([values, alone]))
            iterations += first.iterations
            if first.success:
                result = run_nlp(self.warm_nlp, first.x, p, lam_x0=first.lam_x, lam_g0=first.lam_g)
                iterations += result.iterations
        result.iterations = iterations
        car = make_car_solution(pr, result.x, values, q, result.lam_x, result.lam_g)
        return car, result


class HorizonGame(GameNLP):
    """The Nash game of every car of ``scenario`` on windows of ``n_nodes`` nodes (the
    lap game's stacking, :class:`~f1_marl.games.game.GameNLP`, on window problems);
    :meth:`set_values` gives the window's parameters before each solve."""

    def __init__(
        self, scenario: Scenario, n_nodes: int, options: SolverOptions | None = None
    ) -> None:
        self.n_nodes = int(n_nodes)
        self._values: dict[str, np.ndarray] = {}
        super().__init__(scenario, leaders=(), options=options)

    def _build_problems(self, scenario: Scenario, names: Sequence[str]) -> dict[str, AgentProblem]:
        return {
            n: build_window_problem(
                self.n_nodes,
                scenario.car(n).params,
                name=n,
                others=[o for o in names if o != n],
                wake=scenario.wake,
                collision=scenario.collision,
            )
            for n in names
        }

    def set_values(self, values: Mapping[str, np.ndarray]) -> None:
        """Every car's window parameters (:func:`window_values`; in the game every car
        keeps clear of every other)."""
        ones = np.ones(len(self.names) - 1)
        self._values = {n: np.concatenate([values[n], ones]) for n in self.names}

    def param_vector(
        self, eps: float, leader_bound: float = np.inf, weight: float = 1.0
    ) -> np.ndarray:
        return np.concatenate([self._values[n] for n in self.names] + [[eps, leader_bound, weight]])


@dataclass
class WindowBuilds:
    """The compiled window problems of one scenario, by window size (built on first use
    and kept for the process: a race visits a few sizes near the line)."""

    scenario: Scenario
    options: SolverOptions = field(default_factory=lambda: SolverOptions(tol=1e-8, max_iter=500))
    game_options: SolverOptions = field(default_factory=lambda: game_solver_options(max_iter=500))
    games: dict[int, HorizonGame] = field(default_factory=dict)
    responses: dict[tuple[str, int], WindowResponse] = field(default_factory=dict)
    build_s: float = 0.0

    def game(self, n_nodes: int) -> HorizonGame:
        """The window game of ``n_nodes`` nodes."""
        if n_nodes not in self.games:
            t0 = time.perf_counter()
            self.games[n_nodes] = HorizonGame(self.scenario, n_nodes, self.game_options)
            self.build_s += time.perf_counter() - t0
        return self.games[n_nodes]

    def response(self, car: str, n_nodes: int) -> WindowResponse:
        """Car ``car``'s window problem of ``n_nodes`` nodes (others as parameters)."""
        key = (car, n_nodes)
        if key not in self.responses:
            t0 = time.perf_counter()
            self.responses[key] = WindowResponse(self.scenario, car, n_nodes, self.options)
            self.build_s += time.perf_counter() - t0
        return self.responses[key]


_BUILDS: dict[str, WindowBuilds] = {}


def window_builds(scenario: Scenario, max_solve_s: float | None = None) -> WindowBuilds:
    """The process's :class:`WindowBuilds` of ``scenario`` (one per scenario build and
    time limit; ``max_solve_s`` [s]: IPOPT's wall-time limit per solve)."""
    key = build_digest({"scenario": build_data(scenario), "max_solve_s": max_solve_s})
    if key not in _BUILDS:
        extra = {} if max_solve_s is None else {"max_wall_time": float(max_solve_s)}
        _BUILDS[key] = WindowBuilds(
            scenario,
            options=SolverOptions(tol=1e-8, max_iter=500, extra=extra),
            game_options=game_solver_options(max_iter=500, extra=extra),
        )
    return _BUILDS[key]


@dataclass
class WindowResult:
    """A window's solution: every car's (``cars``, the window's nodes), whether it
    converged, IPOPT's status, the wall time of the solves [s] and their iterations,
    the best-response sweeps it took, whether the stacked KKT stage was needed and
    whether the deadline stopped the sweeps (then ``cars`` holds each car's last
    response, to the others' iterates before it)."""

    window: Window
    cars: dict[str, CarSolution]
    success: bool
    status: str
    solve_s: float
    iterations: int
    sweeps: int = 0
    kkt: bool = False
    timed_out: bool = False  # the sweeps stopped at the re-plan's deadline
    response_failed: bool = False  # a best response did not converge


def solve_window_nash(
    builds: WindowBuilds,
    window: Window,
    nows: Mapping[str, CarNow],
    plans: Mapping[str, CarPlan],
    guesses: Mapping[str, np.ndarray],
    *,
    previous: WindowResult | None = None,
    sweeps: int = 4,
    tol: float = 1e-4,
    eps: float = WINDOW_EPS,
    track_margin: float = 0.0,
    clear_margin: float = 0.0,
    kkt: bool = True,
    deadline: float | None = None,
) -> WindowResult:
    """The Nash game on ``window`` from the cars' states ``nows``.

    Best responses in turn (Gauss-Seidel, the car ahead first), each warm started from
    the car's ``guesses`` and, with a converged ``previous`` window, its multipliers
    shifted to this window. When a sweep leaves every car's response within ``tol``
    (its node times [s], and 100 ``tol`` in offset [m] and speed [m/s]) of what the
    other cars saw, every car's own KKT conditions hold at once: a Nash point of the
    window. If ``sweeps`` sweeps do not get there, the stacked KKT conditions are
    solved from the last responses (:func:`~f1_marl.games.game.run_stages` on the
    :class:`HorizonGame`, with its cold retry), unless ``kkt`` is false (then the
    result is not converged). No response starts after ``deadline`` (a
    ``time.perf_counter()`` value; the result is then not converged, ``timed_out``)."""
    scenario = builds.scenario
    mesh = scenario.mesh()
    t0 = time.perf_counter()
    names = sorted(scenario.car_names, key=lambda n: nows[n].t)
    values = {
        n: window_values(
            mesh, window, scenario.car(n).params, nows[n], plans[n], track_margin, clear_margin
        )
        for n in names
    }
    current = {n: np.asarray(guesses[n], float) for n in names}
    duals: dict[str, tuple[np.ndarray, np.ndarray] | None] = dict.fromkeys(names)
    if previous is not None and (previous.success or not previous.kkt):
        # a window stopped by its deadline holds each car's last converged response,
        # whose multipliers are as good a warm start as a converged game's
        d = window.k0 - previous.window.k0
        for n in (n for n in names if n in previous.cars):
            old = builds.response(n, previous.window.n_nodes)
            duals[n] = builds.response(n, window.n_nodes).shifted_duals(old, previous.cars[n], d)
    cars: dict[str, CarSolution] = {}
    iterations, status, done, sweep = 0, "not solved", False, 0
    timed_out = response_failed = False
    for sweep in range(1, sweeps + 1):  # noqa: B007 (the count is reported)
        change = 0.0
        for n in names:
            if deadline is not None and time.perf_counter() >= deadline:
                timed_out, status = True, "deadline"
                break
            others = {o: node_tyv(current[o]) for o in names if o != n}
            car, result = builds.response(n, window.n_nodes).solve(
                values[n], others, current[n], duals[n], keep_clear(n, nows), deadline
            )
            iterations += result.iterations
            status = result.status
            if not result.success:
                response_failed = True
                break
            new = _stack(car.states, np.vstack([car.controls, car.F_acc]))
            change = max(change, _change(current[n], new, tol))
            current[n], duals[n], cars[n] = new, (car.lam_x, car.lam_g), car
        else:
            if change <= 1.0:
                done = True
                break
            continue
        break  # a response failed, or the deadline
    if done or len(cars) < len(names) or not kkt or timed_out:
        # an equilibrium, a failed response, the sweeps' last responses
        return WindowResult(
            window,
            cars,
            done,
            status,
            time.perf_counter() - t0,
            iterations,
            sweep,
            timed_out=timed_out,
            response_failed=response_failed,
        )
    game = builds.game(window.n_nodes)
    game.set_values(values)
    kkt_cars, stages, result = run_stages(game, cars, (eps,))
    iterations += sum(row["iterations"] for row in stages)
    return WindowResult(
        window,
        kkt_cars,
        bool(result.success),
        result.status,
        time.perf_counter() - t0,
        iterations,
        sweep,
        kkt=True,
    )


def _change(old: np.ndarray, new: np.ndarray, tol: float) -> float:
    """The largest change of node time, offset and speed, each in units of its
    tolerance (``tol`` [s]; 100 ``tol`` [m] and [m/s])."""
    return max(
        float(np.max(np.abs(new[_ROW["t"]] - old[_ROW["t"]]))) / tol,
        float(np.max(np.abs(new[_ROW["y"]] - old[_ROW["y"]]))) / (100 * tol),
        float(np.max(np.abs(new[_ROW["v"]] - old[_ROW["v"]]))) / (100 * tol),
    )


def solve_window_single(
    builds: WindowBuilds,
    car: str,
    window: Window,
    now: CarNow,
    plan: CarPlan,
    others: Mapping[str, tuple[np.ndarray, ...]],
    guess: np.ndarray,
    *,
    previous: WindowResult | None = None,
    clear: Mapping[str, float] | None = None,
    track_margin: float = 0.0,
    clear_margin: float = 0.0,
    deadline: float | None = None,
) -> WindowResult:
    """Car ``car``'s optimum on ``window`` with the other cars' (t, y, v) at the nodes
    given (fixed obstacles; kept clear of where ``clear`` says 1, default all): the
    single-car receding horizon (warm started with the multipliers of a converged
    ``previous`` window, shifted; no retry after ``deadline``, a
    ``time.perf_counter()`` value)."""
    scenario = builds.scenario
    t0 = time.perf_counter()
    values = window_values(
        scenario.mesh(), window, scenario.car(car).params, now, plan, track_margin, clear_margin
    )
    response = builds.response(car, window.n_nodes)
    duals = None
    if previous is not None and (previous.success or not previous.kkt) and car in previous.cars:
        old = builds.response(car, previous.window.n_nodes)
        duals = response.shifted_duals(old, previous.cars[car], window.k0 - previous.window.k0)
    solution, result = response.solve(values, others, guess, duals, clear, deadline)
    return WindowResult(
        window,
        {car: solution},
        bool(result.success),
        result.status,
        time.perf_counter() - t0,
        result.iterations,
        1,
    )


__all__ = [
    "CarNow",
    "CarPlan",
    "HorizonGame",
    "Window",
    "WindowBuilds",
    "WindowResponse",
    "WindowResult",
    "constant_speed",
    "estimated_now",
    "node_tyv",
    "plan_guess",
    "keep_clear",
    "shifted_guess",
    "solve_window_nash",
    "solve_window_single",
    "costates",
    "steps_for",
    "window_at",
    "window_builds",
    "window_values",
]
