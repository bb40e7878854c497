"""Static data of a simulated race: the mesh, the cars' parameters and the options.

A :class:`SimModel` is built once per environment from a scenario. It holds the mesh
arrays every car is stepped on, one parameter namespace per car (the
:class:`~f1_marl.vehicle.VehicleParams` fields plus a few derived limits and the
projection tolerances), and the same namespaces stacked over cars for the batched
simulator: a field is a Python float where every car shares it, else an array of
shape ``(n_cars,)`` that broadcasts against state arrays of shape ``(n_envs, n_cars)``.
The physics functions only read attributes of their parameter argument, so both kinds
of namespace go straight into them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from f1_marl._arrays import readonly as _readonly
from f1_marl.physics.aero import wake_gate
from f1_marl.physics.aero_modes import (
    MODE_FIELDS,
    aero_mask,
    aero_modes_active,
    mode_params,
)
from f1_marl.physics.deployment import (
    derating_active,
    detection_nodes,
    override_active,
    with_override,
)
from f1_marl.physics.limits import control_bounds, mguk_dc_box
from f1_marl.physics.powertrain import gearbox_peak_power
from f1_marl.scenario import Scenario
from f1_marl.vehicle import CHOICE_FIELDS, WAKE_CURVE_FIELDS, VehicleParams

_BOUND_FIELDS = ("u_low", "u_high")  # per-car Control tuples, not stacked field by field
_PARAM_FIELDS = tuple(f.name for f in dataclasses.fields(VehicleParams) if f.name != "name")
#: Text fields: the model switches every car of one race must share (they select code).
_SHARED_CHOICES = tuple(name for name in CHOICE_FIELDS if name != "wake_set")


@dataclass(frozen=True)
class Tolerances:
    """How far a control or state may pass a limit before the simulator acts on it.

    A solver's solution sits on its active bounds, and replaying it open loop drifts a
    little from IPOPT's own tolerance (defects about 1e-8 of the scaled constraints):
    on the built-in tracks about 1e-4 m laterally, 1e-5 s, a few J of energy, and,
    through the wake's steep lateral curves, 2e-5 of the friction-ellipse usage of the
    car behind. The defaults pass such a replay unchanged with a margin of ten; every
    one is physically negligible (1 mm, 0.01 % of the grip).
    """

    controls: float = 1e-7  # relative to each control bound's magnitude
    energy: float = 1e-5  # relative to each energy budget or window
    envelope: float = 1e-4  # absolute, on the friction-ellipse usage (-)
    collision: float = 1e-3  # absolute, on the collision-ellipse margin (-)
    track: float = 1e-3  # m, on the track limits

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(
                    f"tolerance {f.name!r} must be a finite number >= 0, got {value!r}"
                )


def car_namespace(p: VehicleParams, tol: Tolerances | None = None) -> SimpleNamespace:
    """Parameters of one car for the simulator: every VehicleParams field, derived limits
    and projection tolerances (units in the comments)."""
    tol = tol or Tolerances()
    rtol, etol = tol.controls, tol.energy
    if p.a_k > 0 and p.P_k_abs_max > 0.5 / p.a_k:
        raise ValueError(
            f"vehicle {p.name!r}: P_k_abs_max ({p.P_k_abs_max} W) exceeds 1/(2 a_k) "
            f"({0.5 / p.a_k} W): P_kdc(P_k) would not be monotone on |P_k| <= P_k_abs_max"
        )
    ns = SimpleNamespace(**{name: getattr(p, name) for name in _PARAM_FIELDS})
    # Domain floors of the quadratic inverses 2x / (1 + sqrt(1 + 4 a x)) [W].
    ns.kdc_floor = -0.25 / p.a_k if p.a_k > 0 else -math.inf
    ns.pi_floor = -0.25 / p.a_b if p.a_b > 0 else -math.inf
    ns.pg_peak = gearbox_peak_power(p)  # W, highest gearbox power
    ns.u_low, ns.u_high = control_bounds(p)  # Control tuples, read once per step
    ns.kdc_lo_box, ns.kdc_hi_box = mguk_dc_box(p)  # W, box of the MGU-K electrical power
    ns.E_K2ES_scale = max(p.E_K2ES_max, 1.0)  # J, to scale the K2ES budget left
    ns.derating = 1.0 if derating_active(p) else 0.0  # the speed derating acts (2026)
    # Projection tolerances, each in the unit of its limit.
    ns.tol_P_f = rtol * p.P_f_max  # W
    ns.tol_P_k = rtol * p.P_k_abs_max  # W
    ns.tol_P_kdc = rtol * max(-p.P_kdc_min, p.P_kdc_max, 1.0)  # W
    ns.tol_P_brk = rtol * p.P_brk_max  # W
    ns.tol_a_lat = rtol * max(-p.a_lat_min, p.a_lat_max)  # m/s^2
    ns.tol_E_f = etol * p.E_f_max  # J
    ns.tol_E_b = etol * p.E_b_max  # J
    ns.tol_E_K2ES = etol * max(p.E_K2ES_max, 1.0)  # J
    ns.tol_envelope = tol.envelope  # -, ellipse usage
    ns.tol_collision = tol.collision  # -, collision ellipse
    ns.tol_v = rtol * p.v_min  # m/s
    ns.tol_phi = rtol * p.phi_max  # rad
    ns.tol_y = tol.track  # m, track limits
    ns.wake_gate = wake_gate(p)  # s or m, longitudinal gap below which no wake is felt
    return ns


def stack_namespaces(cars: Sequence[SimpleNamespace]) -> SimpleNamespace:
    """One namespace for a batch of cars: a float where all cars agree, else (n_cars,);
    the control bounds (``u_low``, ``u_high``) recomputed from the stacked fields."""
    out = SimpleNamespace()
    for name in vars(cars[0]):
        if name in _BOUND_FIELDS:
            continue
        values = [getattr(c, name) for c in cars]
        same = all(v == values[0] for v in values)
        if name in CHOICE_FIELDS:
            if not same and name in _SHARED_CHOICES:
                raise ValueError(
                    f"the cars of one race must share the vehicle field {name!r} (it "
                    f"selects the interaction model's equations), got {values}"
                )
            setattr(out, name, values[0] if same else "mixed")
            continue
        setattr(out, name, float(values[0]) if same else np.array(values, dtype=float))
    out.u_low, out.u_high = control_bounds(out)
    return out


def pair_namespace(stacked: SimpleNamespace) -> SimpleNamespace:
    """The fields the wake and collision functions read (the wake curves and gate, w_car,
    y_gap_min, t_gap_min, collision_length_min, tol_collision), shaped (n_cars, 1) to
    broadcast over (n_envs, n_cars, n_cars - 1)."""
    out = SimpleNamespace()
    for name in (
        "w_car",
        "y_gap_min",
        "t_gap_min",
        "collision_length_min",
        "tol_collision",
        "wake_gate",
        *WAKE_CURVE_FIELDS,
    ):
        value = getattr(stacked, name)
        setattr(out, name, value[:, None] if isinstance(value, np.ndarray) else value)
    out.wake_gap, out.wake_set = stacked.wake_gap, stacked.wake_set
    return out


@dataclass(frozen=True, eq=False)
class SimModel:
    """Everything static about a race (arrays read-only). Build with :func:`build_model`.

    Node arrays have N entries, interval arrays N-1 (interval k goes from node k to
    node k+1); per-car node arrays have shape (N, n_cars).
    """

    car_names: tuple[str, ...]
    vehicles: tuple[VehicleParams, ...]
    cars: tuple[SimpleNamespace, ...]  # per car, floats: for the scalar path
    stacked: SimpleNamespace  # all cars: floats or (n_cars,) arrays
    pairs: SimpleNamespace  # wake/collision fields shaped (n_cars, 1)
    others: np.ndarray  # (n_cars, n_cars - 1) int: indices of the other cars
    s: np.ndarray  # (N,) m
    ds: np.ndarray  # (N-1,) m
    curvature: np.ndarray  # (N-1,) 1/m, positive turning right
    slope: np.ndarray  # (N-1,) rad
    ds_cars: np.ndarray  # (N-1, n_cars) ds repeated per car (contiguous rows to gather)
    curvature_cars: np.ndarray  # (N-1, n_cars)
    slope_cars: np.ndarray  # (N-1, n_cars)
    flat: bool  # no slope anywhere (the batched step then passes theta = 0.0)
    y_min: np.ndarray  # (N, n_cars) m, left track limit of each car's centre
    y_max: np.ndarray  # (N, n_cars) m, right track limit
    length: float  # m, lap length S
    laps: int  # laps per race
    wake: bool  # wake acts on the cars behind
    collision: bool  # collisions are detected
    walls: bool  # track limits are walls (else leaving the track is reported)
    tolerances: Tolerances
    lists: SimpleNamespace  # s, ds, curvature, slope, y_min, y_max as Python lists
    # active aero (2026): None when no car has it, else the straight-mode mask
    # (N-1, n_cars) and the parameters on each interval: per car for the scalar path
    # (mode_cars[k][i]), the coefficients of MODE_FIELDS as (N-1, n_cars) tables
    # for the batched one (mode_tables)
    aero_mask: np.ndarray | None = None
    mode_cars: tuple[tuple[SimpleNamespace, ...], ...] | None = None
    mode_tables: dict[str, np.ndarray] | None = None
    # override mode (2026): None when no car has an override curve, else per car its
    # parameters in override mode (None for a car without one), per interval when aero
    # modes act (override_mode_cars[k][i]), the detection points (nodes) of the 1 s
    # rule, which cars can get it (n_cars,) and, for the batched path, the fields the
    # override changes as (plain, override) pairs of stacked values
    override_cars: tuple[SimpleNamespace | None, ...] | None = None
    override_mode_cars: tuple[tuple[SimpleNamespace | None, ...], ...] | None = None
    detection_nodes: tuple[int, ...] = ()
    override_eligible: np.ndarray | None = None
    override_fields: dict[str, tuple] | None = None

    @property
    def n_cars(self) -> int:
        """Number of cars."""
        return len(self.car_names)

    @property
    def n_nodes(self) -> int:
        """Number of mesh nodes N (the line is node 0 and node N-1)."""
        return int(self.s.size)

    @property
    def steps_per_lap(self) -> int:
        """Simulator steps per lap, N - 1."""
        return int(self.s.size) - 1


def build_model(
    scenario: Scenario,
    *,
    laps: int = 1,
    walls: bool = False,
    tolerances: Tolerances | None = None,
) -> SimModel:
    """The static race data of ``scenario`` on its mesh: ``laps`` laps, track limits as
    walls or not, the projection's :class:`Tolerances`."""
    if isinstance(laps, bool) or not isinstance(laps, (int, np.integer)) or laps < 1:
        raise ValueError(f"laps must be an integer >= 1, got {laps!r}")
    tolerances = tolerances or Tolerances()
    mesh = scenario.mesh()
    vehicles = tuple(c.params for c in scenario.cars)
    cars = tuple(car_namespace(p, tolerances) for p in vehicles)
    bounds = [mesh.y_bounds(p.w_car) for p in vehicles]
    y_min = np.stack([b[0] for b in bounds], axis=1)
    y_max = np.stack([b[1] for b in bounds], axis=1)
    gamma = np.asarray(mesh.curvature, dtype=float)
    worst = np.minimum(1.0 - y_max[:-1] * gamma[:, None], 1.0 - y_min[:-1] * gamma[:, None])
    if np.any(worst <= 0.05):
        k = int(np.argmin(worst.min(axis=1)))
        raise ValueError(
            f"track {mesh.track.name!r}: at s = {mesh.s[k]:.1f} m the corner radius is smaller "
            "than the distance to a track limit (1 - y*gamma <= 0.05): the Frenet frame breaks"
        )
    n = len(cars)
    others = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.intp)
    stacked = stack_namespaces(cars)
    aero = _aero_modes(mesh, vehicles, cars, stacked)
    aero.update(_override_mode(vehicles, cars, stacked, tolerances, aero))
    return SimModel(
        car_names=scenario.car_names,
        vehicles=vehicles,
        cars=cars,
        stacked=stacked,
        pairs=pair_namespace(stacked),
        others=others.reshape(n, max(n - 1, 0)),
        s=_readonly(mesh.s),
        ds=_readonly(mesh.ds),
        curvature=_readonly(gamma),
        slope=_readonly(mesh.slope),
        ds_cars=_readonly(np.repeat(np.asarray(mesh.ds)[:, None], n, axis=1)),
        curvature_cars=_readonly(np.repeat(gamma[:, None], n, axis=1)),
        slope_cars=_readonly(np.repeat(np.asarray(mesh.slope)[:, None], n, axis=1)),
        flat=not np.any(np.asarray(mesh.slope)),
        y_min=_readonly(y_min),
        y_max=_readonly(y_max),
        length=float(mesh.s[-1]),
        laps=int(laps),
        wake=bool(scenario.wake),
        collision=bool(scenario.collision),
        walls=bool(walls),
        tolerances=tolerances,
        lists=SimpleNamespace(
            s=np.asarray(mesh.s, dtype=float).tolist(),
            ds=np.asarray(mesh.ds).tolist(),
            curvature=gamma.tolist(),
            slope=np.asarray(mesh.slope, dtype=float).tolist(),
            y_min=y_min.tolist(),
            y_max=y_max.tolist(),
        ),
        **aero,
    )


def _aero_modes(
    mesh, vehicles: Sequence[VehicleParams], cars: Sequence[SimpleNamespace], stacked
) -> dict:
    """The SimModel fields of active aero (empty when no car has it): each car's
    straight-mode mask and its parameters on every interval, from the physics'
    :func:`mode_params`, resolved once here."""
    if not any(aero_modes_active(p) for p in vehicles):
        return {}
    mask = np.stack([aero_mask(mesh, p) for p in vehicles], axis=1)
    mode_cars = tuple(
        tuple(mode_params(car, float(mask[k, i])) for i, car in enumerate(cars))
        for k in range(mask.shape[0])
    )
    table = mode_params(stacked, mask)
    tables = {
        name: _readonly(np.asarray(getattr(table, name), dtype=float)) for name in MODE_FIELDS
    }
    return {"aero_mask": _readonly(mask), "mode_cars": mode_cars, "mode_tables": tables}


def _override_mode(
    vehicles: Sequence[VehicleParams],
    cars: Sequence[SimpleNamespace],
    stacked: SimpleNamespace,
    tol: Tolerances,
    aero: dict,
) -> dict:
    """The SimModel fields of the override mode (empty when no car has an override
    curve): each car's namespace in override mode (the physics' :func:`with_override`)
    and, with aero modes, on every interval; the fields it changes, stacked over cars
    (plain, override) for the batched step; the detection points are the starts of
    the first car's straight-mode zones (:func:`detection_nodes`)."""
    if not any(override_active(p) for p in vehicles):
        return {}
    over = tuple(
        car_namespace(with_override(p), tol) if override_active(p) else None for p in vehicles
    )
    boosted = stack_namespaces([c if o is None else o for o, c in zip(over, cars, strict=True)])
    changed = {
        name: (getattr(stacked, name), value)
        for name, value in vars(boosted).items()
        if name not in _BOUND_FIELDS and not np.array_equal(getattr(stacked, name), value)
    }
    out: dict = {
        "override_cars": over,
        "override_eligible": _readonly(np.array([o is not None for o in over])),
        "override_fields": changed,
    }
    if "aero_mask" in aero:
        mask = aero["aero_mask"]
        out["override_mode_cars"] = tuple(
            tuple(
                None if car is None else mode_params(car, float(mask[k, i]))
                for i, car in enumerate(over)
            )
            for k in range(mask.shape[0])
        )
        out["detection_nodes"] = detection_nodes(mask[:, 0])
    else:
        out["detection_nodes"] = (0,)  # no zones: one detection point, the line
    return out


def car_params(model: SimModel, k: int, i: int, override: bool = False) -> SimpleNamespace:
    """The parameters car ``i`` is stepped with on interval ``k`` (scalar path): its
    own, in its aero mode there, in override mode when ``override`` (and it has one)."""
    if override and model.override_cars is not None and model.override_cars[i] is not None:
        if model.override_mode_cars is not None:
            return model.override_mode_cars[k][i]
        return model.override_cars[i]
    return model.cars[i] if model.mode_cars is None else model.mode_cars[k][i]


def step_params(model: SimModel, k, override: np.ndarray | None = None) -> SimpleNamespace:
    """The stacked parameters of the batched step from nodes ``k`` ((n_envs,) ints):
    ``model.stacked`` itself without active aero or override, else a copy with each
    mode coefficient of the cars' intervals k and, where ``override`` ((n_envs,
    n_cars) bool) marks a car, its override values, shaped (n_envs, n_cars)."""
    boost = override is not None and model.override_fields is not None and override.any()
    if model.mode_tables is None and not boost:
        return model.stacked
    out = SimpleNamespace(**vars(model.stacked))
    for name, table in (model.mode_tables or {}).items():
        setattr(out, name, table.take(k, axis=0))
    if boost:
        for name, (plain, boosted) in model.override_fields.items():
            setattr(out, name, np.where(override, boosted, plain))
    return out
