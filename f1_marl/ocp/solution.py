"""Solutions of single-car and game problems: trajectories on the mesh, derived
quantities, solver statistics, and a portable save format.

File format (``.npz``, readable by numpy alone): arrays named ``<car>/<field>`` (states
``v, E_f, E_b, t, E_K2ES, y, phi`` on the N nodes; controls ``P_f, P_k, P_brk, P_K2ES,
a_lat`` and ``F_acc, C_x_int, C_z_int`` on the N-1 intervals; optional solver vectors
``w, lam_x, lam_g``), the mesh nodes ``mesh/s``, and ``__meta__``: one JSON string with
the format version, the kind of solution, the scenario (complete, every vehicle field),
solver statistics and any further metadata (exploitability, leader, ...).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from f1_marl.physics import (
    CONTROL_NAMES,
    NP,
    STATE_NAMES,
    centerline_speed,
    engine_power,
    gearbox_power,
    internal_battery_power,
    mguk_dc_power,
    propulsive_power,
    pu_power,
)
from f1_marl.physics.aero import aero_power
from f1_marl.scenario import Scenario, scenario_from_dict, scenario_to_dict
from f1_marl.vehicle import VehicleParams

FORMAT_VERSION = 1


@dataclass
class CarSolution:
    """One car's trajectory: states (7 x N) on the nodes, controls (5 x N-1) on the
    intervals, the force split and the wake it felt; SI units."""

    name: str
    params: VehicleParams
    states: np.ndarray  # (7, N): v, E_f, E_b, t, E_K2ES, y, phi
    controls: np.ndarray  # (5, N-1): P_f, P_k, P_brk, P_K2ES, a_lat
    F_acc: np.ndarray  # (N-1,) N
    c_x_int: np.ndarray  # (N-1,) wake drag reduction at each interval start
    c_z_int: np.ndarray  # (N-1,) wake downforce reduction
    w: np.ndarray | None = None  # scaled NLP variables of its single-car problem
    lam_x: np.ndarray | None = None  # bound multipliers of that problem
    lam_g: np.ndarray | None = None  # constraint multipliers of that problem (h then g)

    def state(self, name: str) -> np.ndarray:
        """One state on the nodes, by name (v, E_f, E_b, t, E_K2ES, y, phi)."""
        return self.states[STATE_NAMES.index(name)]

    def control(self, name: str) -> np.ndarray:
        """One control on the intervals, by name (P_f, P_k, P_brk, P_K2ES, a_lat)."""
        return self.controls[CONTROL_NAMES.index(name)]

    @property
    def lap_time(self) -> float:
        """Lap time t(S) - t(0) [s]."""
        t = self.state("t")
        return float(t[-1] - t[0])

    @property
    def t_init(self) -> float:
        """Start time t(0) [s]."""
        return float(self.state("t")[0])

    def derived(self, mesh_curvature: np.ndarray) -> dict[str, np.ndarray]:
        """Powers [W] and speeds [m/s] on the intervals, from the one model."""
        p = self.params
        x = self.states[:, :-1]
        P_f, P_k, P_brk, P_K2ES, a_lat = self.controls
        P_u = pu_power(P_f, P_k, p)
        return {
            "P_e": engine_power(P_f, p),
            "P_u": P_u,
            "P_g": gearbox_power(P_u, p),
            "P_p": propulsive_power(P_f, P_k, P_brk, p),
            "P_kdc": mguk_dc_power(P_k, p),
            "P_i": internal_battery_power(P_k, p),
            "P_aero": aero_power(x[0], a_lat, self.c_x_int, p, NP),
            "v_c": centerline_speed(x[0], x[5], x[6], mesh_curvature, NP),
        }

    def energy_summary(self) -> dict[str, float]:
        """Energy use over the lap [J]: fuel, battery change, K2ES counter."""
        return {
            "E_f": float(self.state("E_f")[-1]),
            "dE_b": float(self.state("E_b")[-1] - self.state("E_b")[0]),
            "E_K2ES": float(self.state("E_K2ES")[-1]),
        }


@dataclass
class Solution:
    """A solved problem: ``kind`` (single, best_response, nash, stackelberg, ibr, ...),
    the scenario it solved, the mesh nodes, one :class:`CarSolution` per car, solver
    statistics and free-form metadata (JSON-serializable)."""

    kind: str
    scenario: Scenario
    s: np.ndarray  # mesh nodes [m]
    cars: dict[str, CarSolution]
    converged: bool
    status: str
    stats: dict[str, Any] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)

    def lap_times(self) -> dict[str, float]:
        """Lap time [s] of every car."""
        return {name: car.lap_time for name, car in self.cars.items()}

    def car(self, name: str) -> CarSolution:
        """The car called ``name``."""
        if name not in self.cars:
            raise KeyError(f"solution has no car {name!r}; cars: {list(self.cars)}")
        return self.cars[name]

    def gap(self, car: str, other: str) -> tuple[np.ndarray, np.ndarray]:
        """(t_gap, y_gap) of ``car`` to ``other`` at the nodes [s, m] (positive: behind,
        right)."""
        a, b = self.car(car), self.car(other)
        return a.state("t") - b.state("t"), a.state("y") - b.state("y")

    def save(self, path: str | Path) -> Path:
        """Write the solution to ``path`` (``.npz`` appended if missing); returns the path."""
        path = Path(path)
        if path.suffix != ".npz":
            path = (
                path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
            )
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {"mesh/s": self.s}
        for name, car in self.cars.items():
            for i, key in enumerate(STATE_NAMES):
                arrays[f"{name}/{key}"] = car.states[i]
            for i, key in enumerate(CONTROL_NAMES):
                arrays[f"{name}/{key}"] = car.controls[i]
            for key in ("F_acc", "c_x_int", "c_z_int", "w", "lam_x", "lam_g"):
                value = getattr(car, key)
                if value is not None:
                    arrays[f"{name}/{key}"] = value
        meta = {
            "format": "f1_marl.solution",
            "version": FORMAT_VERSION,
            "kind": self.kind,
            "converged": self.converged,
            "status": self.status,
            "cars": list(self.cars),
            "scenario": scenario_to_dict(self.scenario),
            "stats": _jsonable(self.stats),
            "meta": _jsonable(self.meta),
            "lap_time_s": self.lap_times(),
        }
        arrays["__meta__"] = np.array(json.dumps(meta))
        np.savez(path, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> Solution:
        """Read a solution written by :meth:`save` (exact round trip)."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path}: not a readable solution file ({exc})") from None
        if "__meta__" not in arrays:
            raise ValueError(f"{path}: not an f1_marl solution (no __meta__ entry)")
        meta = json.loads(str(arrays.pop("__meta__")))
        if meta.get("format") != "f1_marl.solution" or meta.get("version") != FORMAT_VERSION:
            raise ValueError(
                f"{path}: unsupported solution format {meta.get('format')!r} "
                f"version {meta.get('version')!r}"
            )
        scenario = scenario_from_dict(meta["scenario"])
        cars = {}
        for name in meta["cars"]:
            spec = scenario.car(name)
            opt = {k: arrays.get(f"{name}/{k}") for k in ("w", "lam_x", "lam_g")}
            cars[name] = CarSolution(
                name=name,
                params=spec.params,
                states=np.stack([arrays[f"{name}/{k}"] for k in STATE_NAMES]),
                controls=np.stack([arrays[f"{name}/{k}"] for k in CONTROL_NAMES]),
                F_acc=arrays[f"{name}/F_acc"],
                c_x_int=arrays[f"{name}/c_x_int"],
                c_z_int=arrays[f"{name}/c_z_int"],
                **opt,
            )
        return cls(
            kind=meta["kind"],
            scenario=scenario,
            s=arrays["mesh/s"],
            cars=cars,
            converged=meta["converged"],
            status=meta["status"],
            stats=meta["stats"],
            meta=meta["meta"],
        )


def _jsonable(value: Any) -> Any:
    """Turn numpy scalars/arrays inside dicts and lists into JSON-friendly values."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value
