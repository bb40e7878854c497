"""Closed-loop drivers by receding horizon (docs/closed-loop.md): ``mpc-nash`` re-solves
the Nash game of the cars over the next H metres from the race's current state every K
metres and drives the first K metres of its own strategy; ``mpc`` does the same with
the other cars as obstacles at constant speed (the single-car baseline).

What a driver observes (``info`` of :class:`~f1_marl.env.F1RacingEnv`): its own full
state; of each other car its time gap and lateral gap (``gaps``), speed and heading
(``observed``). The other cars' battery and lap budgets are not observed: they are taken
from their solo plans at the same node.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from f1_marl.drivers.solutions import replayed_solution
from f1_marl.errors import F1MarlError
from f1_marl.games.horizon import (
    CarNow,
    CarPlan,
    Window,
    WindowResult,
    absent,
    constant_speed,
    estimated_now,
    keep_clear,
    node_tyv,
    plan_guess,
    shifted_guess,
    solve_window_nash,
    solve_window_single,
    steps_for,
    window_at,
    window_builds,
)
from f1_marl.ocp.car_solver import CarSolver
from f1_marl.physics import STATE_NAMES
from f1_marl.scenario import Scenario

Progress = Callable[[str], None]

#: The options of ``mpc-nash:KEY=VALUE,...`` and ``mpc:...``: name -> (default, what).
MPC_OPTIONS: dict[str, tuple[float, str]] = {
    "H": (600.0, "horizon [m] (cut at the line)"),
    "every": (50.0, "re-plan step [m]"),
    "sweeps": (4.0, "best-response sweeps before the stacked KKT stage (mpc-nash)"),
    "tol": (1e-3, "equilibrium tolerance of the sweeps [s] (x100 in m and m/s)"),
    "budget_s": (0.0, "a re-plan's time budget [s]: no best response starts after it (0: none)"),
    "max_solve_s": (5.0, "IPOPT's wall-time limit per solve [s]"),
    "late_s": (5.0, "a re-plan that takes longer is late: the fallback [s]"),
    "margin": (0.1, "track limits narrowed by this much in the windows [m] (>= 0)"),
    "deviation": (0.05, "another car this far [s] from the game's prediction is not playing it"),
    "kkt": (1.0, "1: the stacked KKT stage when the sweeps do not converge; 0: the fallback"),
    "clear": (0.3, "collision ellipse widened by sqrt(1 + clear) in the windows (>= 0)"),
}
#: options that may be 0
_MAY_BE_ZERO = ("margin", "clear", "kkt", "budget_s")


#: steps before the line under which a window that reaches the line is driven to its
#: end rather than re-solved (a window of one or two steps with a free end has no
#: reason to keep the car's heading; more steps than this drive open loop for longer:
#: with 8 on an 80-node lap, 290 m, a car left the track at the line)
MIN_WINDOW_STEPS = 3


class MpcOptionError(F1MarlError, ValueError):
    """A receding-horizon driver's options are malformed or out of range."""


def parse_mpc_options(spec: str, arg: str, track_length_m: float) -> dict[str, float]:
    """The options of a spec ``mpc-nash:H=800,every=50`` (defaults for those not given),
    checked: known names, numbers, 0 < every <= H <= the lap, sweeps >= 1."""
    out = {key: default for key, (default, _) in MPC_OPTIONS.items()}
    for item in filter(None, (part.strip() for part in arg.split(","))):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in MPC_OPTIONS:
            raise MpcOptionError(
                f"policy spec {spec!r}: {item!r} is not KEY=VALUE with KEY one of "
                f"{list(MPC_OPTIONS)}"
            )
        try:
            number = float(value)
        except ValueError:
            raise MpcOptionError(f"policy spec {spec!r}: {key}={value!r} is not a number") from None
        if not np.isfinite(number) or number < 0 or (number == 0 and key not in _MAY_BE_ZERO):
            least = ">= 0" if key in _MAY_BE_ZERO else "> 0"
            raise MpcOptionError(
                f"policy spec {spec!r}: {key} must be a number {least}, got {value!r}"
            )
        out[key] = number
    if out["H"] > track_length_m:
        raise MpcOptionError(
            f"policy spec {spec!r}: H={out['H']:g} m is longer than the lap "
            f"({track_length_m:.0f} m)"
        )
    if out["every"] > out["H"]:
        raise MpcOptionError(
            f"policy spec {spec!r}: every={out['every']:g} m must not exceed H={out['H']:g} m"
        )
    if out["sweeps"] != int(out["sweeps"]):
        raise MpcOptionError(f"policy spec {spec!r}: sweeps must be a whole number")
    if out["kkt"] not in (0.0, 1.0):
        raise MpcOptionError(f"policy spec {spec!r}: kkt must be 0 or 1")
    return out


def solo_plans(scenario: Scenario, progress: Progress | None = None) -> dict[str, CarPlan]:
    """Every car's solo optimum on the scenario (the ``single`` replay's solution,
    stored or cached), with its costates; a solution without multipliers is solved
    again from itself."""
    plans = {}
    for car in scenario.car_names:
        solution = replayed_solution("single", "", car, scenario, progress=progress)
        assert solution is not None
        plan = solution.car(car)
        if plan.lam_g is None:
            solver = CarSolver(solution.scenario, car)
            plan, result = solver.solve(start=solver.start_from(plan, with_multipliers=False))
            if not result.success:
                raise F1MarlError(
                    f"car {car!r}: its solo optimum did not converge again ({result.status}); "
                    "the receding-horizon driver needs its costates"
                )
        plans[car] = CarPlan.of(plan)
    return plans


@dataclass
class DriverFigures:
    """What a receding-horizon driver did: re-plans, fallbacks (a failed or late solve;
    by kind: the car's last best ``response`` of a game that did not converge within
    its sweeps or time budget, ``previous`` plan kept, solo ``plan`` controls), the
    solves' wall times [s], the stacked KKT stages it needed, the games that failed
    (then the car's own window against the game's last prediction of the others is
    solved instead) and the window sizes [nodes] it used."""

    solve_s: list[float] = field(default_factory=list)  # one per re-plan
    window_nodes: list[int] = field(default_factory=list)  # one per re-plan
    fallback_nodes: list[int] = field(default_factory=list)  # one per fallback
    fallback_kinds: dict[str, int] = field(
        default_factory=lambda: {"response": 0, "previous": 0, "plan": 0}
    )
    kkt_stages: int = 0
    game_failures: int = 0
    deviations: int = 0

    @property
    def replans(self) -> int:
        """Number of re-plans."""
        return len(self.solve_s)

    @property
    def fallbacks(self) -> int:
        """Number of re-plans that took a fallback."""
        return len(self.fallback_nodes)

    def report(self, horizon_m: float, every_m: float) -> dict[str, Any]:
        """The figures as the evaluation JSON holds them."""
        times = np.asarray(self.solve_s, float)
        stats = (
            {
                "median": float(np.median(times)),
                "p95": float(np.percentile(times, 95)),
                "max": float(times.max()),
            }
            if times.size
            else {"median": None, "p95": None, "max": None}
        )
        return {
            "replans": self.replans,
            "fallbacks": self.fallbacks,
            "fallback_kinds": dict(self.fallback_kinds),
            "solve_s": stats,
            "kkt_stages": self.kkt_stages,
            "game_failures": self.game_failures,
            "deviations": self.deviations,
            "horizon_m": horizon_m,
            "every_m": every_m,
            "window_nodes_max": max(self.window_nodes, default=0),
            "fallback_nodes": list(self.fallback_nodes),
        }


class RecedingHorizonPolicy:
    """The ``mpc-nash`` (``game=True``) or ``mpc`` driver of car ``car`` (physical
    actions): re-plans at the first node of a race and every ``every`` metres, applies
    its window's controls between re-plans; when a solve fails or runs late it keeps
    the previous window's controls while they last, else the solo plan's, and re-plans
    at the next node (each counted in :attr:`figures`)."""

    action_mode = "physical"

    def __init__(
        self,
        scenario: Scenario,
        car: str,
        *,
        game: bool,
        options: Mapping[str, float],
        plans: Mapping[str, CarPlan],
    ) -> None:
        self.scenario = scenario
        self.car = car
        self.game = game
        self.options = dict(options)
        self.mesh = scenario.mesh()
        self.steps = steps_for(self.options["H"], self.mesh)
        every = int(round(self.options["every"] / float(np.mean(self.mesh.ds))))
        self.every = max(1, min(self.steps, every))
        self.builds = window_builds(scenario, self.options["max_solve_s"])
        self.plans = dict(plans)
        self.figures = DriverFigures()
        self._window: WindowResult | None = None
        self._last_game: WindowResult | None = None
        self._due = 0
        self._lap = -1
        self._E_b_lap_start = 0.0

    def report(self) -> dict[str, Any]:
        """The driver's figures for the evaluation JSON (:class:`DriverFigures`)."""
        return self.figures.report(self.options["H"], self.options["every"])

    def __call__(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Controls [SI] for the interval from node ``info["node"]``."""
        k, lap = int(info["node"]), int(info["lap"])
        if k == 0 and lap == 0:  # a new race
            self._window, self._last_game, self._due, self._lap = None, None, 0, -1
        if lap != self._lap:
            self._lap, self._E_b_lap_start = lap, float(info["state"]["E_b"])
        win = self._window
        covered = win is not None and win.window.k0 <= k < win.window.k_end
        last_stretch = self.mesh.n - 1 - k < MIN_WINDOW_STEPS
        if k >= self._due and not (covered and last_stretch):
            self._replan(k, info)
        return self._controls(k)

    def _controls(self, k: int) -> np.ndarray:
        win = self._window
        if win is not None and win.window.k0 <= k < win.window.k_end:
            return win.cars[self.car].controls[:, k - win.window.k0].copy()
        return self.plans[self.car].solution.controls[:, k].copy()

    def _now(self, info: Mapping[str, Any]) -> dict[str, CarNow]:
        x = info["state"]
        k = int(info["node"])
        nows = {
            self.car: CarNow(
                x["t"],
                x["v"],
                x["y"],
                x["phi"],
                x["E_b"],
                x["E_f"],
                x["E_K2ES"],
                self._E_b_lap_start,
            )
        }
        for other in self.scenario.car_names:
            if other == self.car:
                continue
            gap = info["gaps"].get(other)
            seen = info.get("observed", {}).get(other)
            if gap is None or seen is None:
                nows[other] = None  # not racing: far behind, out of every ellipse
                continue
            nows[other] = estimated_now(
                self.plans[other], k, x["t"] - gap[0], seen["v"], x["y"] - gap[1], seen["phi"]
            )
        return nows

    def _predicted(
        self,
        nows: Mapping[str, CarNow | None],
        window: Window,
        predict: Callable[[str], tuple[np.ndarray, ...]],
    ) -> dict[str, tuple]:
        """The other cars' (t, y, v) on the window: ``predict(name)`` for those racing,
        far behind (:func:`~f1_marl.games.horizon.absent`) for the others."""
        mine = nows[self.car]
        return {
            n: absent(mine, window) if now is None else predict(n)
            for n, now in nows.items()
            if n != self.car
        }

    def _deviating(self, k: int, nows: Mapping[str, CarNow | None]) -> bool:
        """Whether another racing car is more than ``deviation`` [s] from where the last
        game predicted it at node ``k`` (then it does not play that game's strategy)."""
        game = self._last_game
        if game is None or not game.window.k0 <= k <= game.window.k_end:
            return False
        j = k - game.window.k0
        for n, now in nows.items():
            if n == self.car or now is None or n not in game.cars:
                continue
            t_pred = game.cars[n].states[STATE_NAMES.index("t"), j]
            if abs(now.t - t_pred) > self.options["deviation"]:
                return True
        return False

    def _cautious(self, name: str, now: CarNow, window: Window) -> tuple[np.ndarray, ...]:
        """A prediction of car ``name`` for a car that must keep clear of it: at every
        node the later of its time at constant speed and its time along its own plan's
        speed profile from where it is (so neither a car that brakes nor a slow car
        comes sooner than predicted), at its observed offset."""
        t_const, y, v = constant_speed(now, self.mesh, window)
        t_plan = self.plans[name].state("t")[window.k0 : window.k_end + 1]
        t_plan = now.t + t_plan - t_plan[0]
        return np.maximum(t_const, t_plan), y, v

    def _replan(self, k: int, info: Mapping[str, Any]) -> None:
        window = window_at(k, self.steps, self.mesh.n)
        nows = self._now(info)
        # the last window that converged, and the last game that did: the car's own
        # guess comes from the first, the others' (and the game's multipliers) from the
        # second (a fallback's window holds this car only)
        previous = self._last_game if self.game else self._window
        guesses = {}
        for n, now in nows.items():
            if now is None:
                continue
            source = self._window if n == self.car else previous
            if source is not None and n in source.cars:
                guesses[n] = shifted_guess(
                    source.cars[n], source.window.k0, self.plans[n], window, now
                )
            else:
                guesses[n] = plan_guess(self.plans[n], window, now)
        t0 = time.perf_counter()
        deadline = t0 + self.options["budget_s"] if self.options["budget_s"] > 0 else None
        racing = [n for n, now in nows.items() if now is not None]
        deviating = self.game and self._deviating(k, nows)
        self.figures.deviations += int(deviating)
        def own_window(predict: Callable[[str], tuple[np.ndarray, ...]]) -> WindowResult:
            """This car's window alone, the others predicted by ``predict``."""
            return solve_window_single(
                self.builds,
                self.car,
                window,
                nows[self.car],
                self.plans[self.car],
                self._predicted(nows, window, predict),
                guesses[self.car],
                previous=self._window,
                clear=keep_clear(self.car, nows),
                track_margin=self.options["margin"],
                clear_margin=self.options["clear"],
                deadline=deadline,
            )

        fallback = None
        if deviating:  # the others do not play the game's prediction: own window only
            result = own_window(lambda n: self._cautious(n, nows[n], window))
        elif self.game and len(racing) == len(nows) and len(racing) > 1:
            result = solve_window_nash(
                self.builds,
                window,
                nows,
                self.plans,
                guesses,
                previous=previous,
                sweeps=int(self.options["sweeps"]),
                tol=self.options["tol"],
                kkt=bool(self.options["kkt"]),
                track_margin=self.options["margin"],
                clear_margin=self.options["clear"],
                deadline=deadline,
            )
            self.figures.kkt_stages += int(result.kkt)
            unconverged = not (result.success or result.kkt or result.response_failed)
            if result.success:
                self._last_game = result
            elif unconverged and set(result.cars) == set(racing):
                # out of sweeps or time: the car drives its last best response (to the
                # others' last iterates), which also predict them and warm start the
                # next game
                self._last_game, fallback = result, "response"
            else:  # the game failed: the car's own window, the others as the game's
                # last prediction of them
                self.figures.game_failures += 1
                result = own_window(lambda n: node_tyv(guesses[n]))
        else:
            result = own_window(lambda n: constant_speed(nows[n], self.mesh, window))
        elapsed = time.perf_counter() - t0
        self.figures.solve_s.append(elapsed)
        self.figures.window_nodes.append(window.n_nodes)
        late = elapsed > self.options["late_s"]
        if (result.success or fallback == "response") and not late:
            self._window = result
            self._due = k + self.every
            if fallback:
                self.figures.fallback_nodes.append(k)
                self.figures.fallback_kinds[fallback] += 1
            return
        self.figures.fallback_nodes.append(k)
        keeps = self._window is not None and k < self._window.window.k_end
        self.figures.fallback_kinds["previous" if keeps else "plan"] += 1
        if not keeps:
            self._window = None
        self._due = k + 1
