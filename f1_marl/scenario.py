"""Scenarios: the environments as data (``envs/*.toml``), loaded and validated once.

A scenario names the track and mesh, the cars (preset and per-car overrides), their
start (time, lateral offset, battery) with optional randomization ranges for the RL
environment's ``reset(seed)``, and the wake / collision switches. ``envs/default.toml``
is what every command and ``parallel_env()`` use when given nothing.

File format (every field optional except ``[[car]]`` entries; units SI)::

    [scenario]
    name = "default"
    track = "compact"          # built-in name, circuit name or path
    mesh_n = 0                 # 0: the track's default rule
    mesh_refinement = 4.0
    wake = true
    collision = true
    start = "common"           # "common" (default for 2+ cars): every car at the same
                               # speed and heading, each at its own time and offset;
                               # "flying" (default for one car): v, y, phi periodic over
                               # the lap; "fixed": each car's given v, y, phi
    model = "preset"           # "preset": the presets' interaction model; "paper": the
                               # paper's wake, whole-envelope grip loss, time ellipse

    [[car]]
    name = "A"
    preset = "f1-2025"
    t_init = 0.0               # s
    y_init = 0.0               # m, positive right
    v_init = 0.0               # m/s, 0: chosen by the consumer (solver: free/periodic)
    E_b0 = 2.0e6               # J   (any VehicleParams field may be given here)
    dE_b_target = 0.0          # J
    t_init_range = [0.3, 0.7]  # s, optional: reset() draws t_init uniformly from it
    y_init_range = [-1.0, 1.0] # m, optional
    E_b0_range = [1.5e6, 2.5e6]# J, optional

    [aero]                     # optional (2026 rules): explicit straight-mode zones
    straight_zones = [[0.0, 850.0], [1900.0, 2400.0]]  # m, [s_start, s_end], ordered,
                               # in [0, S]; before the track file's zones and the rule
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from f1_marl._paths import data_dir
from f1_marl.errors import InvalidParameterError, ScenarioError
from f1_marl.fileio import safe_name, why_not_a_file
from f1_marl.track import load_track
from f1_marl.track.limits import MAX_MESH_NODES
from f1_marl.track.zones import check_straight_zones
from f1_marl.vehicle import DEFAULT_PRESET, VehicleParams, load_vehicle, vehicle_from_dict

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

DEFAULT_SCENARIO = "default"
_START_MODES = ("flying", "fixed", "common")
START_MODES = _START_MODES  # public name
#: Interaction models by name: the vehicle fields each sets on every car (docs/spec.md,
#: "The paper's settings by name"); "preset" keeps the presets' own.
MODELS: dict[str, dict[str, Any]] = {
    "preset": {},
    "paper": {"wake_set": "paper", "grip_loss": "envelope", "collision_length_min": 0.0},
}
_RANGE_FIELDS = ("t_init_range", "y_init_range", "E_b0_range")
_CAR_KEYS = {"name", "preset", "t_init", "y_init", "v_init", "phi_init", *_RANGE_FIELDS}
_SCENARIO_KEYS = {
    "name",
    "description",
    "track",
    "mesh_n",
    "mesh_refinement",
    "wake",
    "collision",
    "start",
    "model",
}


@dataclass(frozen=True)
class CarSpec:
    """One car of a scenario: parameters and start."""

    name: str
    params: VehicleParams
    t_init: float = 0.0  # s, time at s = 0
    y_init: float = 0.0  # m, lateral offset at s = 0 (start "fixed"/"common", env reset)
    v_init: float = 0.0  # m/s at s = 0; 0 lets the consumer choose ("common": first car's)
    phi_init: float = 0.0  # rad at s = 0 ("common": the first car's for every car)
    t_init_range: tuple[float, float] | None = None  # s, env reset draws from it
    y_init_range: tuple[float, float] | None = None  # m
    E_b0_range: tuple[float, float] | None = None  # J


@dataclass(frozen=True)
class Scenario:
    """A race set-up: track, mesh, cars, switches. Build with :func:`load_scenario`."""

    name: str
    cars: tuple[CarSpec, ...]
    track_name: str = "compact"
    mesh_n: int | None = None  # None: the track's default mesh size
    mesh_refinement: float = 4.0
    wake: bool = True
    collision: bool = True
    #: "common", "flying" or "fixed"; "auto" (the default) is "common" for two or more
    #: cars and "flying" for one (docs/spec.md, "The start of a race")
    start: str = "auto"
    description: str = ""
    source: str = "<memory>"
    #: explicit straight-mode zones [s_start, s_end] [m] (``[aero] straight_zones``),
    #: taking precedence over the track file's and the derived rule; None: not set
    straight_zones: tuple[tuple[float, float], ...] | None = None
    #: interaction model the cars' parameters were set to (:data:`MODELS`), for reports
    model: str = "preset"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.start == "auto":
            object.__setattr__(self, "start", "common" if len(self.cars) >= 2 else "flying")
        if self.start not in _START_MODES:
            raise ScenarioError(
                f"{self.source}: start must be one of {_START_MODES}, got {self.start!r}"
            )
        if self.model not in MODELS:
            raise ScenarioError(
                f"{self.source}: model must be one of {sorted(MODELS)}, got {self.model!r}"
            )
        if self.start == "common" and self.cars:
            first = self.cars[0]
            for c in self.cars[1:]:
                for key in ("v_init", "phi_init"):
                    if getattr(c, key) != getattr(first, key):
                        raise ScenarioError(
                            f"{self.source}: start = 'common' gives every car the first "
                            f"car's speed and heading, but car {c.name!r} sets {key} = "
                            f"{getattr(c, key):g} against {first.name!r}'s "
                            f"{getattr(first, key):g}; give it on the first car only, or "
                            "use start = 'fixed' for per-car start states"
                        )

    @property
    def car_names(self) -> tuple[str, ...]:
        """Names of the cars, in order."""
        return tuple(c.name for c in self.cars)

    def car_or_first(self, name: str | None) -> str:
        """``name``, or by default the first car's name: the one rule of the default car
        (of a single-car solve, and the default leader of a Stackelberg game)."""
        return name or self.cars[0].name

    def car(self, name: str) -> CarSpec:
        """The car called ``name`` (ScenarioError listing the names if absent)."""
        for c in self.cars:
            if c.name == name:
                return c
        raise ScenarioError(f"{self.source}: no car named {name!r}; cars: {list(self.car_names)}")

    def track(self):  # -> Track
        """The scenario's track (loaded once)."""
        if "track" not in self._cache:
            self._cache["track"] = load_track(self.track_name)
        return self._cache["track"]

    def mesh(self):  # -> Mesh
        """The scenario's mesh (built once)."""
        if "mesh" not in self._cache:
            mesh = self.track().mesh(self.mesh_n, refinement=self.mesh_refinement)
            if self.straight_zones is not None:
                zones = _zones(self.straight_zones, self.source, float(mesh.s[-1]))
                mesh = dataclasses.replace(mesh, straight_zones=zones)
            self._cache["mesh"] = mesh
        return self._cache["mesh"]

    def replace(self, **changes: Any) -> Scenario:
        """Copy with top-level fields changed (a new track or mesh is reloaded)."""
        return dataclasses.replace(self, _cache={}, **changes)

    def with_car(self, name: str, **changes: Any) -> Scenario:
        """Copy with one car changed: CarSpec fields and VehicleParams fields by keyword."""
        spec = self.car(name)
        car_fields = {f.name for f in dataclasses.fields(CarSpec)} - {"name", "params"}
        spec_changes = {k: v for k, v in changes.items() if k in car_fields}
        param_changes = {k: v for k, v in changes.items() if k not in car_fields}
        try:
            params = spec.params.replace(**param_changes) if param_changes else spec.params
        except InvalidParameterError as exc:
            raise ScenarioError(f"{self.source}: car {name!r}: {exc}") from None
        new = dataclasses.replace(spec, params=params, **spec_changes)
        _check_battery_range(new, f"{self.source}: car {name!r}")
        cars = tuple(new if c.name == name else c for c in self.cars)
        return dataclasses.replace(self, cars=cars, _cache=dict(self._cache))

    def with_gap(self, gap: float) -> Scenario:
        """Copy with the cars' start times spaced by ``gap`` [s] in the scenario's car
        order: car i starts i * gap after the first. The earliest start stays the first
        car's start time, so with a negative gap the last car (now ahead) starts there
        and the others follow: two scenarios that differ only in the gap's sign are the
        same race with the names swapped, down to the times (the model is invariant to
        a common time shift, but IPOPT's path is not, docs/games.md)."""
        gap = _number(gap, f"{self.source}: gap [s]")
        spread = abs(gap) * (len(self.cars) - 1)
        if spread > 0:
            bound = MAX_GAP_LAP_SHARE * self.track().length / LAP_SPEED_BOUND
            if spread > bound:
                raise ScenarioError(
                    f"{self.source}: gap {gap:g} s spreads the {len(self.cars)} cars over "
                    f"{spread:g} s, more than a lap can hold: at most {bound:.3g} s in all "
                    f"({MAX_GAP_LAP_SHARE:g} of the fastest conceivable lap, "
                    f"{self.track().length:.0f} m at {LAP_SPEED_BOUND:g} m/s)"
                )
        first = self.cars[0].t_init
        earliest = min(0.0, (len(self.cars) - 1) * gap)
        out = self
        for i, car in enumerate(self.cars):
            out = out.with_car(car.name, t_init=first + i * gap - earliest)
        return out


#: A start gap is refused when the cars' spread exceeds this share of the fastest
#: conceivable lap (the lap length at :data:`LAP_SPEED_BOUND`): no lap can hold it
MAX_GAP_LAP_SHARE = 0.5
LAP_SPEED_BOUND = 100.0  # m/s (360 km/h as the lap's mean speed: above any real lap)

#: Vehicle fields a scenario sets for its cars (start and target), kept by :func:`on_preset`.
SCENARIO_VEHICLE_FIELDS = ("E_b0", "dE_b_target")


def on_preset(scenario: Scenario, preset: str) -> Scenario:
    """The scenario with every car on vehicle preset ``preset`` (a name or TOML path):
    each car's parameters are the preset's, except its scenario values E_b0 and
    dE_b_target [J], which it keeps."""
    cars = []
    for car in scenario.cars:
        keep = {k: getattr(car.params, k) for k in SCENARIO_VEHICLE_FIELDS}
        where = f"{scenario.source}: car {car.name!r} on {preset!r}"
        try:
            params = load_vehicle(preset, **keep)
        except InvalidParameterError as exc:
            raise ScenarioError(f"{where}: {exc}") from None
        new = dataclasses.replace(car, params=params)
        _check_battery_range(new, where)
        cars.append(new)
    out = dataclasses.replace(scenario, cars=tuple(cars), _cache=dict(scenario._cache))
    return with_model(out, scenario.model)


def with_model(scenario: Scenario, model: str) -> Scenario:
    """The scenario with every car on interaction model ``model`` (:data:`MODELS`):
    "paper" sets the paper's wake set, whole-envelope grip loss and the collision
    ellipse without distance floor; "preset" leaves the cars' parameters as they are
    (it does not undo an earlier "paper": reload the scenario for that)."""
    if model not in MODELS:
        raise ScenarioError(
            f"{scenario.source}: model must be one of {sorted(MODELS)}, got {model!r}"
        )
    fields = MODELS[model]
    if not fields:
        return scenario
    cars = []
    for car in scenario.cars:
        try:
            params = car.params.replace(**fields)
        except InvalidParameterError as exc:
            raise ScenarioError(f"{scenario.source}: car {car.name!r}: {exc}") from None
        cars.append(dataclasses.replace(car, params=params))
    return dataclasses.replace(scenario, cars=tuple(cars), model=model, _cache={})


def scenario_names() -> list[str]:
    """Names of the scenario files shipped in ``envs/``."""
    return sorted(path.stem for path in data_dir("envs").glob("*.toml"))


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _range(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise ScenarioError(f"{where} must be a list [low, high], got {value!r}")
    lo, hi = (_number(v, where) for v in value)
    if lo > hi:
        raise ScenarioError(f"{where} must have low <= high, got {value!r}")
    return lo, hi


def _parse_car(raw: Any, index: int, source: str) -> CarSpec:
    where = f"{source}: car {index + 1}"
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: must be a table")
    name = raw.get("name", "ABCDEFGHIJ"[index] if index < 10 else f"car{index}")
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"{where}: field 'name' must be a non-empty string")
    _car_name(name, where)
    preset = raw.get("preset", DEFAULT_PRESET)
    overrides = {k: v for k, v in raw.items() if k not in _CAR_KEYS}
    try:
        params = load_vehicle(preset, **overrides)
    except InvalidParameterError as exc:
        raise ScenarioError(f"{where} ({name}): {exc}") from None
    kwargs: dict[str, Any] = {}
    for key in ("t_init", "y_init", "v_init", "phi_init"):
        if key in raw:
            kwargs[key] = _number(raw[key], f"{where} ({name}): field '{key}'")
    for key in _RANGE_FIELDS:
        if key in raw:
            kwargs[key] = _range(raw[key], f"{where} ({name}): field '{key}'")
    if kwargs.get("v_init", 0.0) < 0:
        raise ScenarioError(f"{where} ({name}): field 'v_init' must be >= 0")
    spec = CarSpec(name=name, params=params, **kwargs)
    _check_battery_range(spec, f"{where} ({name})")
    return spec


def _car_name(name: Any, where: str) -> str:
    """A car's name, refused unless it is a safe file-name part (it names result files:
    ``stackelberg_compact_B.npz``), :func:`f1_marl.fileio.safe_name`."""
    try:
        return safe_name(name, "field 'name'")
    except InvalidParameterError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _check_battery_range(spec: CarSpec, where: str) -> None:
    """Every start battery ``reset`` may draw, and its end-of-lap target, lie in
    [0, E_b_max] (the vehicle checks the same for E_b0 itself)."""
    if spec.E_b0_range is None:
        return
    p = spec.params
    lo, hi = spec.E_b0_range
    if lo < 0 or hi > p.E_b_max or lo + p.dE_b_target < 0 or hi + p.dE_b_target > p.E_b_max:
        raise ScenarioError(
            f"{where}: field 'E_b0_range' [{lo:g}, {hi:g}] J and its end-of-lap targets "
            f"(+ dE_b_target {p.dE_b_target:g} J) must lie in [0, E_b_max = {p.E_b_max:g} J]"
        )


def _zones(value: Any, source: str, length: float | None = None) -> tuple[tuple[float, float], ...]:
    """``[aero] straight_zones`` checked (against the lap length [m] when given)."""
    try:
        return check_straight_zones(value, length)
    except ValueError as exc:
        raise ScenarioError(f"{source}: [aero]: field 'straight_zones' {exc}") from None


def parse_scenario(data: dict[str, Any], source: str) -> Scenario:
    """Build a :class:`Scenario` from parsed TOML data; errors name ``source`` and the field."""
    extra = sorted(set(data) - {"scenario", "car", "aero"})
    if extra:
        raise ScenarioError(
            f"{source}: unknown table(s) {extra}; expected [scenario], [[car]], [aero]"
        )
    aero = data.get("aero", {})
    if not isinstance(aero, dict) or sorted(set(aero) - {"straight_zones"}):
        raise ScenarioError(f"{source}: [aero] must be a table with the one field 'straight_zones'")
    head = data.get("scenario", {})
    if not isinstance(head, dict):
        raise ScenarioError(f"{source}: [scenario] must be a table")
    unknown = sorted(set(head) - _SCENARIO_KEYS)
    if unknown:
        raise ScenarioError(
            f"{source}: [scenario]: unknown field(s) {unknown}; known: {sorted(_SCENARIO_KEYS)}"
        )
    raw_cars = data.get("car", [])
    if not isinstance(raw_cars, list) or len(raw_cars) < 1:
        raise ScenarioError(f"{source}: needs at least one [[car]] table")
    cars = tuple(_parse_car(raw, i, source) for i, raw in enumerate(raw_cars))
    names = [c.name for c in cars]
    if len(set(names)) != len(names):
        raise ScenarioError(f"{source}: car names must be unique, got {names}")
    kwargs: dict[str, Any] = {}
    for key in ("wake", "collision"):
        if key in head:
            if not isinstance(head[key], bool):
                raise ScenarioError(f"{source}: [scenario]: field '{key}' must be true or false")
            kwargs[key] = head[key]
    for key in ("name", "description", "track"):
        if key in head and not isinstance(head[key], str):
            raise ScenarioError(f"{source}: [scenario]: field '{key}' must be a string")
    if "track" in head:
        kwargs["track_name"] = head["track"]
    if "mesh_n" in head:
        n = head["mesh_n"]
        if (
            isinstance(n, bool)
            or not isinstance(n, int)
            or (n != 0 and not 10 <= n <= MAX_MESH_NODES)
        ):
            raise ScenarioError(
                f"{source}: [scenario]: field 'mesh_n' must be 0 (default) or an integer from 10"
                f" to MAX_MESH_NODES = {MAX_MESH_NODES} (docs/tracks.md, Limits), got {n!r}"
            )
        kwargs["mesh_n"] = n or None
    if "mesh_refinement" in head:
        r = _number(head["mesh_refinement"], f"{source}: [scenario]: field 'mesh_refinement'")
        if r < 0:
            raise ScenarioError(f"{source}: [scenario]: field 'mesh_refinement' must be >= 0")
        kwargs["mesh_refinement"] = r
    if "start" in head:
        if head["start"] not in _START_MODES:
            raise ScenarioError(
                f"{source}: [scenario]: field 'start' must be one of {_START_MODES},"
                f" got {head['start']!r}"
            )
        kwargs["start"] = head["start"]
    model = head.get("model", "preset")
    if model not in MODELS:
        raise ScenarioError(
            f"{source}: [scenario]: field 'model' must be one of {sorted(MODELS)}, got {model!r}"
        )
    if "straight_zones" in aero:
        kwargs["straight_zones"] = _zones(aero["straight_zones"], source)
    scenario = Scenario(
        name=head.get("name", Path(source).stem),
        description=head.get("description", ""),
        cars=cars,
        source=source,
        **kwargs,
    )
    return with_model(scenario, model)


@functools.lru_cache(maxsize=64)
def _read_scenario_file(path: Path) -> Scenario:
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    return parse_scenario(data, str(path))


def load_scenario(
    name_or_path: str | Path | Scenario = DEFAULT_SCENARIO, **changes: Any
) -> Scenario:
    """A scenario by name (``envs/<name>.toml``) or path, with top-level fields changed.

    ``changes`` may hold Scenario fields (``track_name``, ``mesh_n``, ``wake``, ...); the
    alias ``track`` is accepted for ``track_name``. Another track without a ``mesh_n``
    takes the track's own mesh rule (the scenario's mesh size was chosen for its track).
    """
    if isinstance(name_or_path, Scenario):
        scenario = name_or_path
    else:
        path = Path(name_or_path)
        if path.suffix != ".toml":
            path = data_dir("envs") / f"{name_or_path}.toml"
            if not path.is_file():
                raise ScenarioError(
                    f"unknown scenario {str(name_or_path)!r}: no file {path}; "
                    f"known: {scenario_names()}"
                )
        elif not path.is_file():
            raise ScenarioError(f"scenario file {path} {why_not_a_file(path)}")
        scenario = _read_scenario_file(path.resolve())
    if "track" in changes:
        changes["track_name"] = changes.pop("track")
    if (
        "track_name" in changes
        and changes["track_name"] != scenario.track_name
        and "mesh_n" not in changes
    ):
        # a scenario's mesh size is chosen for its track: another track takes its own rule
        changes["mesh_n"] = None
    if "mesh_n" in changes:
        n = changes["mesh_n"]
        if n is not None and (
            isinstance(n, bool)
            or not isinstance(n, int)
            or (n != 0 and not 10 <= n <= MAX_MESH_NODES)
        ):
            raise ScenarioError(
                "mesh_n must be None/0 (default) or an integer from 10 to MAX_MESH_NODES = "
                f"{MAX_MESH_NODES}, got {n!r}"
            )
        changes["mesh_n"] = n or None
    allowed = {f.name for f in dataclasses.fields(Scenario)} - {"_cache", "cars", "source"}
    unknown = sorted(set(changes) - allowed)
    if unknown:
        raise ScenarioError(
            f"{scenario.source}: cannot override {unknown}; allowed: {sorted(allowed)}"
        )
    model = changes.pop("model", None)
    if "start" in changes and changes["start"] not in (*_START_MODES, "auto"):
        raise ScenarioError(
            f"{scenario.source}: start must be one of {_START_MODES}, got {changes['start']!r}"
        )
    scenario = scenario.replace(**changes) if changes else scenario
    return with_model(scenario, model) if model is not None else scenario


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """Plain-data form of a scenario (JSON friendly), complete: every vehicle field."""
    cars = []
    for c in scenario.cars:
        entry = {
            "name": c.name,
            "params": c.params.as_dict(),
            "t_init": c.t_init,
            "y_init": c.y_init,
            "v_init": c.v_init,
            "phi_init": c.phi_init,
        }
        for key in _RANGE_FIELDS:
            value = getattr(c, key)
            entry[key] = list(value) if value is not None else None
        cars.append(entry)
    return {
        "name": scenario.name,
        "description": scenario.description,
        "track_name": scenario.track_name,
        "mesh_n": scenario.mesh_n,
        "mesh_refinement": scenario.mesh_refinement,
        "wake": scenario.wake,
        "collision": scenario.collision,
        "start": scenario.start,
        "model": scenario.model,
        "source": scenario.source,
        "straight_zones": (
            None if scenario.straight_zones is None else [list(z) for z in scenario.straight_zones]
        ),
        "cars": cars,
    }


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Inverse of :func:`scenario_to_dict`."""
    source = data.get("source", "<dict>")
    cars = []
    for entry in data["cars"]:
        ranges = {k: tuple(entry[k]) if entry.get(k) is not None else None for k in _RANGE_FIELDS}
        cars.append(
            CarSpec(
                name=_car_name(entry["name"], f"{source}: car"),
                params=vehicle_from_dict(entry["params"], source=f"{source}: {entry['name']}"),
                t_init=entry["t_init"],
                y_init=entry["y_init"],
                v_init=entry["v_init"],
                phi_init=entry["phi_init"],
                **ranges,
            )
        )
    return Scenario(
        name=data["name"],
        description=data.get("description", ""),
        cars=tuple(cars),
        track_name=data["track_name"],
        mesh_n=data["mesh_n"],
        mesh_refinement=data["mesh_refinement"],
        wake=data["wake"],
        collision=data["collision"],
        start=data["start"],
        model=data.get("model", "preset"),
        source=source,
        straight_zones=(
            None if data.get("straight_zones") is None else _zones(data["straight_zones"], source)
        ),
    )
