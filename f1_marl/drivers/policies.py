"""Policies for the F1 environments: one interface for scripted, replayed and learned.

A policy is any object with an ``action_mode`` attribute (``"normalized"`` or
``"physical"``, see :class:`f1_marl.env.F1RacingEnv`) that is called as
``policy(observation, info) -> action`` with its car's latest observation and info
(from ``reset`` or ``step``). This module needs neither PettingZoo nor Gymnasium.
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

from f1_marl._paths import data_dir
from f1_marl.ocp.guess import quasi_steady_speed
from f1_marl.ocp.solution import CarSolution, Solution
from f1_marl.physics import State, centerline_speed, external_power
from f1_marl.physics.limits import control_bounds
from f1_marl.physics.powertrain import fuel_and_brake_for, usable_gearbox_power
from f1_marl.scenario import Scenario
from f1_marl.track.racing_line import RacingLine, reference_line


@runtime_checkable
class Policy(Protocol):
    """What the environments' helpers expect of a policy."""

    action_mode: str

    def __call__(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The action for this observation and info."""
        ...


class ReplayPolicy:
    """Plays a solver solution's controls for one car, step by step (physical mode).

    At mesh node k (``info["node"]``) it returns the controls of interval k of the
    solution (P_f, P_k, P_brk, P_K2ES [W], a_lat [m/s^2]); on later laps the same lap
    again. Open loop: from the solution's own start state (see
    :func:`f1_marl.env.replay.replay_solution`) it reproduces the solution's states.
    """

    action_mode = "physical"

    def __init__(self, solution: Solution | CarSolution, car: str | None = None) -> None:
        if isinstance(solution, Solution):
            car = car or next(iter(solution.cars))
            solution = solution.car(car)
        self.car = solution.name
        self._controls = np.ascontiguousarray(solution.controls.T, dtype=np.float64)

    @property
    def n_steps(self) -> int:
        """Steps per lap of the solution (N - 1)."""
        return int(self._controls.shape[0])

    def __call__(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Controls [SI] of the interval starting at node ``info["node"]``."""
        k = int(info["node"])
        if not 0 <= k < self.n_steps:
            raise ValueError(
                f"replay of {self.car!r}: node {k} is outside the solution's "
                f"{self.n_steps} intervals (is the env on the solution's mesh?)"
            )
        return self._controls[k].copy()


def start_of(solution: Solution, cars: list[str] | None = None) -> dict[str, dict[str, float]]:
    """The solution's start state per car, as ``reset(options={"start": ...})`` takes it
    (t [s], v [m/s], y [m], phi [rad], E_b [J] at node 0)."""
    out = {}
    for name in cars or list(solution.cars):
        c = solution.car(name)
        out[name] = {key: float(c.state(key)[0]) for key in ("t", "v", "y", "phi")}
        out[name]["E_b"] = float(c.state("E_b")[0])
    return out


def line_feedback(v: Any, y_error: Any, phi: Any, lookahead: Any) -> Any:
    """Lateral acceleration [m/s^2] (beyond the centerline's own) that steers a car at
    speed v [m/s] and heading phi [rad] onto a line y_error [m] to its right: the
    critically damped spatial feedback v^2 (y_error / L - 2 phi) / L over the preview
    distance L = ``lookahead`` [m] (floats or arrays). Used by the scripted driver and
    the RL "line" action map."""
    return v * v * (y_error / lookahead - 2.0 * phi) / lookahead


#: the scripted driver's caution: less than CLOSE_GAP_S [s] behind a car that is less
#: than CLOSE_WIDTHS y_gap_min beside it, it aims at CLOSE_SPEED of its planned speed
CLOSE_GAP_S = 0.3
CLOSE_WIDTHS = 1.5
CLOSE_SPEED = 0.85
#: m, the minimum-curvature line's distance to the limits of the car's centre: in a
#: first version (the profile on the centerline's metres), at 1.5 m the car behind (in
#: the wake, with less grip) left the track in each of 4 races and at 2.0 m both cars
#: finished; now, at 2.0 m, A 46.92 s, B 48.53 s (scripts/check_racing_map.py)
RACING_LINE_MARGIN_M = 2.0


def reference_speed(
    mesh: Any, ref: RacingLine, plan: Any, power_fraction: float = 1.0
) -> np.ndarray:
    """Quasi-steady speed profile [m/s] at the N nodes along the line ``ref``, for the
    vehicle parameters ``plan`` (the grip and power margins already applied): the
    profile of the line's own curvature kappa / (1 - y gamma) over its own length
    ds (1 - y gamma)."""
    gamma = np.asarray(mesh.curvature, dtype=float)
    if not np.any(ref.y):
        return quasi_steady_speed(mesh.s, gamma, mesh.slope, plan, power_fraction=power_fraction)
    stretch = 1.0 - 0.5 * (ref.y[:-1] + ref.y[1:]) * gamma  # the line's ds per centerline ds
    s_line = np.concatenate([[0.0], np.cumsum(np.diff(mesh.s) * stretch)])
    # kappa is the heading change per centerline metre: per metre of the line, / stretch
    kappa = 0.5 * (ref.kappa[:-1] + ref.kappa[1:]) / stretch
    return quasi_steady_speed(s_line, kappa, mesh.slope, plan, power_fraction=power_fraction)


class CenterlinePolicy:
    """A scripted driver (physical mode) with the MGU-K idle: follows a reference line
    at a quasi-steady speed profile along it (f1_marl.ocp.guess) planned with
    ``power_fraction`` of the power, ``brake_margin`` of the braking grip and
    ``grip_margin`` of the lateral grip (margins for the explicit Euler step and the
    wake's downforce loss).

    Reference line (``line``): ``"centerline"`` (y = 0; spec ``centerline``) or
    ``"min-curvature"`` (:func:`f1_marl.track.racing_line.min_curvature_line`,
    ``margin`` [m] inside the limits; spec ``racingline``). Within ``follow_s`` behind
    another car (``info["gaps"]``) the line is ``offset`` [m] beside that car's line
    (on the side with more room), out of its wake, 1.5 m inside the limits, with the
    reference line's heading and curvature (``offset`` None: it stays on its line;
    the ``racingline`` spec, since on a line that crosses the track the side with
    more room flips and the swerve put the car off track). Lateral:
    a_lat = v v_c kappa_ref (v times the line's yaw rate; v v_c gamma on the
    centerline) plus a critically damped feedback
    v^2 ((y_line - y) / L - 2 (phi - phi_ref)) / L with L = max(``lookahead``, 3 ds)
    [m] (stable for the mesh's step ds). Longitudinal: the
    propulsive power that reaches the profile's speed at the next node (fuel above the
    engine's drag, brake below), scaled by sqrt(1 - C_z) in a wake (``info["wake"]``:
    the grip left) and by 0.85 when less than ``min_gap_s`` behind a car not clear
    sideways. The env's projection keeps it within the grip.
    """

    action_mode = "physical"

    def __init__(
        self,
        scenario: Scenario,
        car: str,
        *,
        power_fraction: float = 0.9,
        brake_margin: float = 0.7,
        grip_margin: float = 0.9,
        lookahead: float = 25.0,
        follow_s: float = 1.5,
        offset: float | None = 2.5,
        min_gap_s: float = CLOSE_GAP_S,
        line: str = "centerline",
        margin: float = RACING_LINE_MARGIN_M,
    ) -> None:
        for name, value in (
            ("power_fraction", power_fraction),
            ("brake_margin", brake_margin),
            ("grip_margin", grip_margin),
        ):
            if not 0 < value <= 1:
                raise ValueError(f"{name} must be in (0, 1], got {value!r}")
        if lookahead <= 0 or follow_s < 0 or (offset or 0.0) < 0 or min_gap_s < 0:
            raise ValueError("lookahead must be > 0 m; follow_s, offset, min_gap_s >= 0")
        mesh = scenario.mesh()
        self.car = car
        self.params = p = scenario.car(car).params
        self.lookahead = float(lookahead)
        self.follow_s = float(follow_s)
        self.offset = None if offset is None else float(offset)
        self.min_gap_s = float(min_gap_s)
        self._ds = np.asarray(mesh.ds, dtype=float)
        self._gamma = np.asarray(mesh.curvature, dtype=float)
        self._theta = np.asarray(mesh.slope, dtype=float)
        self._y_min, self._y_max = mesh.y_bounds(p.w_car)
        self._pg_peak = usable_gearbox_power(p)  # W, inf for a lossless gearbox
        low, high = control_bounds(p)
        self._a_lat_range = (low.a_lat, high.a_lat)
        plan = p.replace(
            beta_dec2=brake_margin * p.beta_dec2,
            beta_dec1=brake_margin * p.beta_dec1,
            beta_dec0=brake_margin * p.beta_dec0,
            alpha2=grip_margin * p.alpha2,
            alpha1=grip_margin * p.alpha1,
            alpha0=grip_margin * p.alpha0,
        )
        self.line = line
        self.reference = self._ref = reference_line(mesh, p.w_car, line, margin)
        self.v_target = self._v_target = reference_speed(mesh, self._ref, plan, power_fraction)

    def __call__(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """Controls [SI] for the state ``info["state"]`` at node ``info["node"]``."""
        p = self.params
        k = int(info["node"])
        x = State(**info["state"])
        gamma, ds = self._gamma[k], self._ds[k]
        ref = self._ref
        # the step's mean: over a long step (a coarse mesh) the node's own values lag
        y_line = float(0.5 * (ref.y[k] + ref.y[k + 1]))
        phi_ref = float(0.5 * (ref.phi[k] + ref.phi[k + 1]))
        turn = float(0.5 * (ref.kappa[k] + ref.kappa[k + 1] - ref.gamma[k] - ref.gamma[k + 1]))
        close = False
        ahead = [
            (t_gap, y_gap)
            for t_gap, y_gap in info.get("gaps", {}).values()
            if 0.0 < t_gap < self.follow_s
        ]
        if ahead:
            t_gap, y_gap = min(ahead)
            if self.offset is not None:
                y_other = x.y - y_gap
                right = self._y_max[k] - y_other >= y_other - self._y_min[k]
                y_line = y_other + (self.offset if right else -self.offset)
                y_line = min(max(y_line, self._y_min[k] + 1.5), self._y_max[k] - 1.5)
            close = t_gap < self.min_gap_s and abs(y_gap) < CLOSE_WIDTHS * p.y_gap_min
        v_c = float(centerline_speed(x.v, x.y, x.phi, gamma))
        L = max(self.lookahead, 3.0 * ds)
        a_lat = (
            x.v * v_c * gamma
            + x.v * v_c * turn
            + line_feedback(x.v, y_line - x.y, x.phi - phi_ref, L)
        )
        c_z = float(info.get("wake", {}).get("C_z", 0.0))
        v_goal = self._v_target[k + 1] * math.sqrt(1.0 - c_z) * (CLOSE_SPEED if close else 1.0)
        P_ext = float(external_power(x.v, a_lat, 0.0, self._theta[k], p))
        P_p = P_ext + p.m * x.v * v_c * (v_goal - x.v) / ds
        P_f, P_brk = fuel_and_brake_for(P_p, 0.0, p, P_g_max=self._pg_peak)
        a_lat = min(max(a_lat, self._a_lat_range[0]), self._a_lat_range[1])
        return np.array([P_f, 0.0, P_brk, 0.0, float(a_lat)])


class RandomPolicy:
    """Uniform random normalized actions from its own seeded generator."""

    action_mode = "normalized"

    def __init__(self, seed: int | None = None) -> None:
        self._rng = np.random.default_rng(seed)

    def __call__(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """A random action in [-1, 1]^4 (float32)."""
        return self._rng.uniform(-1.0, 1.0, size=4).astype(np.float32)


class ModelPolicy:
    """A learned model with a stable-baselines3-style ``predict(obs, deterministic)``
    acting in ``action_mode`` (normalized by default)."""

    def __init__(
        self, model: Any, *, deterministic: bool = True, action_mode: str = "normalized"
    ) -> None:
        if not hasattr(model, "predict"):
            raise TypeError("model must have a predict(observation, deterministic=...) method")
        self.model = model
        self.deterministic = deterministic
        self.action_mode = action_mode

    def __call__(self, observation: np.ndarray, info: dict[str, Any]) -> np.ndarray:
        """The model's action for ``observation``."""
        action, _ = self.model.predict(observation, deterministic=self.deterministic)
        return np.asarray(action)


__all__ = [
    "Policy",
    "ReplayPolicy",
    "CenterlinePolicy",
    "RandomPolicy",
    "ModelPolicy",
    "line_feedback",
    "start_of",
    "baseline_names",
    "load_baseline",
]


def baseline_names() -> list[str]:
    """Names of the stored reference strategies in ``baselines/``."""
    return sorted(p.stem for p in data_dir("baselines").glob("*.npz"))


def load_baseline(name: str = "nash") -> Solution:
    """A stored reference strategy of the default scenario (``baselines/<name>.npz``,
    regenerated by ``scripts/make_baselines.py``): replay a car of it with
    :class:`ReplayPolicy`."""
    path = data_dir("baselines") / f"{name}.npz"
    if not path.is_file():
        raise FileNotFoundError(f"no baseline {name!r} ({path}); known: {baseline_names()}")
    return Solution.load(path)
