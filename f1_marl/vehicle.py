"""Vehicle parameters: a frozen dataclass, TOML presets and validation.

Every field is in SI units (see the field comments and ``docs/model.md``). The preset
``f1-2025`` ships with the package in ``f1_marl/presets/f1-2025.toml``; a scenario or a
user overrides single fields by keyword::

    p = load_vehicle("f1-2025", dE_b_target=-1.0e6)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from f1_marl.errors import InvalidParameterError
from f1_marl.wake_curves import LongitudinalCurve, longitudinal_peak

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

PRESET_DIR = Path(__file__).resolve().parent / "presets"
DEFAULT_PRESET = "f1-2025"


def _new(default: float) -> Any:
    """A field added after the 2025 model: keyword-only, with the default that keeps
    the 2025 behaviour."""
    return field(default=default, kw_only=True)


@dataclass(frozen=True)
class VehicleParams:
    """Parameters of one car (docs/spec.md). Units in the field comments."""

    name: str  # preset name, for reports
    # mass and resistances
    m: float  # kg
    g: float  # m/s^2
    c_d1: float  # kg/m, drag power c_d1 v^3
    c_d2: float  # kg, cornering drag power c_d2 |a_lat| v
    c_roll: float  # -, rolling resistance
    # engine and fuel
    eta_e: float  # -, Willans efficiency
    P_e0: float  # W, engine friction and pumping loss
    P_f_max: float  # W, fuel power limit
    E_f_max: float  # J per lap, fuel energy budget
    a_g: float  # 1/W, gearbox loss coefficient (< 0)
    # MGU-K and battery
    P_kdc_min: float  # W (< 0)
    P_kdc_max: float  # W (> 0)
    P_k_abs_max: float  # W, bound on |P_k|
    a_k: float  # 1/W (> 0)
    a_b: float  # 1/W (> 0)
    P_aux: float  # W
    E_b_max: float  # J
    E_b0: float  # J, battery energy at the start of the lap
    dE_b_target: float  # J, E_b(S) >= E_b0 + dE_b_target
    E_K2ES_max: float  # J per lap
    # brakes and lateral acceleration
    P_brk_max: float  # W
    a_lat_min: float  # m/s^2 (< 0)
    a_lat_max: float  # m/s^2 (> 0)
    # performance envelope F_max(v) = c2 v^2 + c1 v + c0
    alpha2: float  # kg/m
    alpha1: float  # kg/s
    alpha0: float  # N
    beta_acc2: float  # kg/m
    beta_acc1: float  # kg/s
    beta_acc0: float  # N
    beta_dec2: float  # kg/m
    beta_dec1: float  # kg/s
    beta_dec0: float  # N
    # geometry and interaction
    w_car: float  # m
    y_gap_min: float  # m
    t_gap_min: float  # s
    # 2026 rules (docs/presets-2026.md), keyword-only with defaults that switch each
    # feature off: the 2014-2025 model exactly (NEW_FIELD_DEFAULTS).
    # MGU-K deployment derating: P_kdc <= max(0, min(P_kdc_max, derate_P1 - derate_k1 v,
    # derate_P2 - derate_k2 v)), kinks smoothed by derate_eps; off while both k are 0
    derate_P1: float = _new(0.0)  # W
    derate_k1: float = _new(0.0)  # W s/m
    derate_P2: float = _new(0.0)  # W
    derate_k2: float = _new(0.0)  # W s/m
    derate_eps: float = _new(5.0e3)  # W, smoothing width of each kink
    # override ("overtake") mode: the curve override_P - override_k v, more recovery
    override_P: float = _new(0.0)  # W
    override_k: float = _new(0.0)  # W s/m
    override_E_K2ES_extra: float = _new(0.0)  # J per lap
    # active aero: straight mode on the zones of the lap (off while both ratios are 1)
    straight_drag_ratio: float = _new(1.0)  # -, c_d1 straight / corner mode
    straight_downforce_ratio: float = _new(1.0)  # -, the envelopes' v^2 terms, same
    aero_zone_curvature_max: float = _new(2.0e-3)  # 1/m, |curvature| of a straight
    aero_zone_length_min: float = _new(250.0)  # m, shortest straight with a zone
    aero_zone_end_trim: float = _new(150.0)  # m, corner mode this far before its end
    # The interaction model (docs/spec.md, "Two or more cars"), keyword-only with the
    # paper's model as default: the wake set (its curves as the WAKE_CURVE_FIELDS below,
    # read from f1_marl/presets/wake/<set>.toml by a preset's [wake] table), how the
    # wake's downforce loss reduces the grip, the collision ellipse's distance floor.
    wake_set: str = _new("paper")  # name of the wake set ("custom": curves given)
    wake_gap: str = _new("time")  # longitudinal argument: "time" t_gap [s], "distance" [m]
    wake_drag_long_t0: float = _new(-0.0685785)  # s or m, gate start
    wake_drag_long_t1: float = _new(0.216463)  # s or m, gate end
    wake_drag_long_A: float = _new(0.522103)  # -
    wake_drag_long_b: float = _new(1.39792)  # 1/s or 1/m
    wake_drag_long_c: float = _new(0.0448705)  # 1/s^2 or 1/m^2
    wake_down_long_t0: float = _new(-0.0784744)
    wake_down_long_t1: float = _new(0.216190)
    wake_down_long_A: float = _new(0.718417)
    wake_down_long_b: float = _new(0.927388)
    wake_down_long_c: float = _new(0.207414)
    wake_drag_lat_w: float = _new(0.0929947)  # -, weight of the first Gaussian
    wake_drag_lat_s1: float = _new(0.322577)  # car widths
    wake_drag_lat_s2: float = _new(1.23670)  # car widths
    wake_down_lat_w: float = _new(0.435376)
    wake_down_lat_s1: float = _new(0.239189)
    wake_down_lat_s2: float = _new(0.431113)
    #: "envelope": the wake scales both friction ellipses as a whole (the paper);
    #: "downforce": it scales only their v^2 terms, the downforce's share of the grip
    grip_loss: str = _new("envelope")
    collision_length_min: float = _new(0.0)  # m, floor of the ellipse's length (0: off)
    # numerical guards
    v_min: float  # m/s
    phi_max: float  # rad
    abs_eps: float  # m/s^2

    def __post_init__(self) -> None:
        _validate(self, source="VehicleParams")

    def replace(self, **overrides: Any) -> VehicleParams:
        """Copy with some fields changed (validated like a preset). ``wake_set="name"``
        takes that set's curves; a changed curve coefficient makes the set "custom"."""
        return vehicle_from_dict(
            {**self.as_dict(), **expand_wake_overrides(overrides, "override")},
            source="override",
        )

    def as_dict(self) -> dict[str, Any]:
        """All fields as a plain dict (JSON/TOML friendly)."""
        return dataclasses.asdict(self)


_FIELDS = {f.name: f for f in fields(VehicleParams)}
#: Fields a preset or a stored solution may omit, with the value that switches their
#: feature off (the 2014-2025 model with the paper's interaction, bit for bit):
#: ``docs/model.md``.
NEW_FIELD_DEFAULTS: dict[str, float | str] = {
    f.name: f.default for f in fields(VehicleParams) if f.kw_only
}
#: Text fields and the values each may take (``name`` takes any string).
CHOICE_FIELDS: dict[str, tuple[str, ...] | None] = {
    "wake_set": None,
    "wake_gap": ("time", "distance"),
    "grip_loss": ("envelope", "downforce"),
}
#: The wake curves' coefficients: ``wake_<curve>_<coefficient>`` for the longitudinal
#: curves (t0, t1, A, b, c) and the lateral ones (w, s1, s2), docs/spec.md.
WAKE_LONG_COEFFS = ("t0", "t1", "A", "b", "c")
WAKE_LAT_COEFFS = ("w", "s1", "s2")
WAKE_CURVES = {
    "drag_long": WAKE_LONG_COEFFS,
    "down_long": WAKE_LONG_COEFFS,
    "drag_lat": WAKE_LAT_COEFFS,
    "down_lat": WAKE_LAT_COEFFS,
}
WAKE_CURVE_FIELDS = tuple(
    f"wake_{curve}_{k}" for curve, coeffs in WAKE_CURVES.items() for k in coeffs
)
WAKE_SET_DIR = PRESET_DIR / "wake"

# Sign rules: ">0", ">=0", "<0" or None (any finite value).
_SIGN: dict[str, str | None] = {
    "m": ">0",
    "g": ">0",
    "c_d1": ">=0",
    "c_d2": ">=0",
    "c_roll": ">=0",
    "eta_e": ">0",
    "P_e0": ">=0",
    "P_f_max": ">0",
    "E_f_max": ">0",
    "a_g": "<=0",
    "P_kdc_min": "<=0",
    "P_kdc_max": ">=0",
    "P_k_abs_max": ">0",
    "a_k": ">=0",
    "a_b": ">=0",
    "P_aux": ">=0",
    "E_b_max": ">0",
    "E_b0": ">=0",
    "dE_b_target": None,
    "E_K2ES_max": ">=0",
    "P_brk_max": ">0",
    "a_lat_min": "<0",
    "a_lat_max": ">0",
    "alpha2": ">=0",
    "alpha1": None,
    "alpha0": ">0",
    "beta_acc2": ">=0",
    "beta_acc1": None,
    "beta_acc0": ">0",
    "beta_dec2": ">=0",
    "beta_dec1": None,
    "beta_dec0": ">0",
    "w_car": ">0",
    "y_gap_min": ">0",
    "t_gap_min": ">0",
    "v_min": ">0",
    "phi_max": ">0",
    "abs_eps": ">0",
    "derate_P1": ">=0",
    "derate_k1": ">=0",
    "derate_P2": ">=0",
    "derate_k2": ">=0",
    "derate_eps": ">0",
    "override_P": ">=0",
    "override_k": ">=0",
    "override_E_K2ES_extra": ">=0",
    "straight_drag_ratio": ">0",
    "straight_downforce_ratio": ">0",
    "aero_zone_curvature_max": ">=0",
    "aero_zone_length_min": ">=0",
    "aero_zone_end_trim": ">=0",
    **{name: None for name in WAKE_CURVE_FIELDS},
    "collision_length_min": ">=0",
}
_SIGN_TEXT = {">0": "> 0", ">=0": ">= 0", "<0": "< 0", "<=0": "<= 0"}


def _sign_ok(value: float, rule: str | None) -> bool:
    return {
        None: True,
        ">0": value > 0,
        ">=0": value >= 0,
        "<0": value < 0,
        "<=0": value <= 0,
    }[rule]


def _validate(p: VehicleParams, source: str) -> None:
    for name in _FIELDS:
        if name == "name":
            continue
        if name in CHOICE_FIELDS:
            _check_choice(name, getattr(p, name), source)
            continue
        value = getattr(p, name)
        if not math.isfinite(value):
            raise InvalidParameterError(f"{source}: field '{name}' must be finite, got {value!r}")
        if not _sign_ok(value, _SIGN[name]):
            raise InvalidParameterError(
                f"{source}: field '{name}' must be {_SIGN_TEXT[_SIGN[name]]}, got {value!r}"
            )
    if not p.E_b0 <= p.E_b_max:
        raise InvalidParameterError(
            f"{source}: field 'E_b0' ({p.E_b0} J) must not exceed 'E_b_max' ({p.E_b_max} J)"
        )
    if p.phi_max >= math.pi / 2:
        raise InvalidParameterError(f"{source}: field 'phi_max' must be < pi/2, got {p.phi_max}")
    if p.eta_e > 1:
        raise InvalidParameterError(f"{source}: field 'eta_e' must be <= 1, got {p.eta_e}")
    _validate_battery_target(p, source)
    _validate_wake(p, source)


def _check_choice(name: str, value: Any, source: str) -> None:
    choices = CHOICE_FIELDS[name]
    if not isinstance(value, str) or not value:
        raise InvalidParameterError(
            f"{source}: field '{name}' must be a non-empty string, got {value!r}"
        )
    if choices is not None and value not in choices:
        raise InvalidParameterError(
            f"{source}: field '{name}' must be one of {list(choices)}, got {value!r}"
        )


def _validate_wake(p: VehicleParams, source: str) -> None:
    """Refuse wake curves that are not a wake: a gate that does not open (t0 >= t1), a
    longitudinal curve that does not fade far behind, or any factor outside [0, 1)."""
    unit = "s" if p.wake_gap == "time" else "m"
    for curve in ("drag_long", "down_long"):
        t0, t1, A, b, c = (getattr(p, f"wake_{curve}_{k}") for k in WAKE_LONG_COEFFS)
        where = f"{source}: wake curve '{curve}' (fields wake_{curve}_*)"
        if not t0 < t1:
            raise InvalidParameterError(
                f"{where}: the gate must open behind where it starts, t0 < t1; got "
                f"t0 = {t0:g} {unit}, t1 = {t1:g} {unit}"
            )
        if A < 0 or c < 0 or (c == 0 and b <= 0):
            raise InvalidParameterError(
                f"{where}: needs A >= 0 and a curve that fades far behind (c > 0, or "
                f"c = 0 and b > 0); got A = {A:g}, b = {b:g}, c = {c:g}"
            )
        g_peak, peak = longitudinal_peak(LongitudinalCurve(t0, t1, A, b, c))
        if not peak < 1.0:
            raise InvalidParameterError(
                f"{where}: the factor must stay below 1 (a wake removes part of the drag or "
                f"downforce, never all of it); it reaches {peak:.4g} at g = {g_peak:g} {unit}"
            )
    for curve in ("drag_lat", "down_lat"):
        w, s1, s2 = (getattr(p, f"wake_{curve}_{k}") for k in WAKE_LAT_COEFFS)
        if not (0.0 <= w <= 1.0 and s1 > 0 and s2 > 0):
            raise InvalidParameterError(
                f"{source}: wake curve '{curve}' (fields wake_{curve}_*): needs 0 <= w <= 1 "
                f"and widths s1, s2 > 0; got w = {w:g}, s1 = {s1:g}, s2 = {s2:g}"
            )


def _validate_battery_target(p: VehicleParams, source: str) -> None:
    """Refuse a battery target that no lap can meet, or that means nothing: found at load,
    not after hundreds of IPOPT iterations ending in "Infeasible"."""
    end = p.E_b0 + p.dE_b_target
    if not 0.0 <= end <= p.E_b_max:
        why = (
            "more than a full battery: no lap can meet it"
            if end > p.E_b_max
            else "below an empty battery: the target would be silently slack"
        )
        raise InvalidParameterError(
            f"{source}: fields 'E_b0' ({p.E_b0:g} J) + 'dE_b_target' ({p.dE_b_target:g} J) "
            f"= {end:g} J, the battery energy required at the end of the lap, must lie in "
            f"[0, E_b_max = {p.E_b_max:g} J]; it is {why}"
        )
    # dE_b/dt = -(P_b + a_b P_b^2) <= -P_kdc - P_aux <= -P_K2ES - P_aux, so over a lap of
    # time T the battery gains at most E_K2ES_max - P_aux T (< E_K2ES_max when P_aux > 0).
    if p.dE_b_target > p.E_K2ES_max or (p.dE_b_target == p.E_K2ES_max and p.P_aux > 0):
        raise InvalidParameterError(
            f"{source}: field 'dE_b_target' ({p.dE_b_target:g} J) is out of reach: the "
            f"battery gains at most what the MGU-K counts into the store, 'E_K2ES_max' "
            f"({p.E_K2ES_max:g} J), less the auxiliaries' 'P_aux' ({p.P_aux:g} W) over the lap"
        )


def vehicle_from_dict(values: Mapping[str, Any], source: str) -> VehicleParams:
    """Validated VehicleParams from a mapping holding every field (``source`` names where
    the values came from, in errors)."""
    unknown = sorted(set(values) - set(_FIELDS))
    if unknown:
        raise InvalidParameterError(
            f"{source}: unknown vehicle parameter(s) {', '.join(map(repr, unknown))}; "
            f"known: {', '.join(_FIELDS)}"
        )
    values = {**NEW_FIELD_DEFAULTS, **values}
    missing = sorted(set(_FIELDS) - set(values))
    if missing:
        raise InvalidParameterError(f"{source}: missing vehicle parameter(s) {', '.join(missing)}")
    clean: dict[str, Any] = {}
    for name, value in values.items():
        if name == "name" or name in CHOICE_FIELDS:
            if not isinstance(value, str):
                raise InvalidParameterError(
                    f"{source}: field '{name}' must be a string, got {value!r}"
                )
            clean[name] = value
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InvalidParameterError(f"{source}: field '{name}' must be a number, got {value!r}")
        clean[name] = float(value)
    obj = VehicleParams.__new__(VehicleParams)
    for name, value in clean.items():
        object.__setattr__(obj, name, value)
    _validate(obj, source)
    return obj


def wake_set_names() -> list[str]:
    """Names of the wake sets shipped with the package (``presets/wake/*.toml``)."""
    return sorted(path.stem for path in WAKE_SET_DIR.glob("*.toml"))


def wake_set_fields(name: str, source: str = "wake set") -> dict[str, Any]:
    """The vehicle fields (wake_set, wake_gap, wake_<curve>_<coefficient>) of the wake set
    ``name`` shipped with the package (InvalidParameterError listing the sets if absent)."""
    path = WAKE_SET_DIR / f"{name}.toml"
    if not isinstance(name, str) or not name or "/" in name or not path.is_file():
        raise InvalidParameterError(
            f"{source}: unknown wake set {name!r}; known sets: {wake_set_names()}"
        )
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:  # pragma: no cover - shipped files are valid
        raise InvalidParameterError(f"{path}: not valid TOML: {exc}") from None
    if set(data) != {"wake"} or not isinstance(data["wake"], dict):
        raise InvalidParameterError(f"{path}: needs exactly one [wake] table")
    return wake_table_fields({**data["wake"], "name": name}, source=str(path))


def wake_table_fields(table: Mapping[str, Any], source: str) -> dict[str, Any]:
    """Vehicle fields from a ``[wake]`` table: ``set = "name"`` (a shipped set) and/or
    ``gap`` and the curves ``drag_long``, ``down_long`` (t0, t1, A, b, c) and
    ``drag_lat``, ``down_lat`` (w, s1, s2) as inline tables. Without ``set`` the table
    must give ``gap`` and all four curves; curves given beside a set replace its curves
    and make the set "custom" (``name`` labels a shipped set's own file)."""
    if not isinstance(table, Mapping):
        raise InvalidParameterError(f"{source}: [wake] must be a table, got {table!r}")
    known = {"set", "gap", "name", *WAKE_CURVES}
    unknown = sorted(set(table) - known)
    if unknown:
        raise InvalidParameterError(
            f"{source}: [wake]: unknown key(s) {unknown}; known: set, gap, "
            f"{', '.join(WAKE_CURVES)}"
        )
    out: dict[str, Any] = {}
    if "set" in table:
        out = wake_set_fields(table["set"], source=f"{source}: [wake] set")
    curves = [c for c in WAKE_CURVES if c in table]
    if "set" not in table:
        missing = [k for k in ("gap", *WAKE_CURVES) if k not in table]
        if missing:
            raise InvalidParameterError(
                f"{source}: [wake] without 'set' must give gap and all four curves; "
                f"missing {missing}"
            )
    if "gap" in table:
        out["wake_gap"] = table["gap"]
    for curve in curves:
        coeffs = table[curve]
        want = WAKE_CURVES[curve]
        if not isinstance(coeffs, Mapping) or set(coeffs) != set(want):
            raise InvalidParameterError(
                f"{source}: [wake] {curve} must be a table of exactly {list(want)}, "
                f"got {coeffs!r}"
            )
        for k in want:
            out[f"wake_{curve}_{k}"] = coeffs[k]
    if "name" in table:
        out["wake_set"] = table["name"]
    elif curves or "gap" in table:
        out["wake_set"] = "custom"
    return out


def expand_wake_overrides(overrides: Mapping[str, Any], source: str) -> dict[str, Any]:
    """Keyword overrides with ``wake_set="name"`` expanded into that set's curves
    (explicit coefficients still win) and the set labelled "custom" where a curve
    coefficient or the gap is changed."""
    out = dict(overrides)
    name = out.get("wake_set")
    if name is not None and name != "custom":
        out = {**wake_set_fields(name, source=f"{source}: field 'wake_set'"), **out}
    if any(k in WAKE_CURVE_FIELDS or k == "wake_gap" for k in overrides):
        out["wake_set"] = "custom"
    return out


def preset_names() -> list[str]:
    """Names of the presets shipped with the package."""
    return sorted(path.stem for path in PRESET_DIR.glob("*.toml"))


def read_vehicle_file(path: str | Path) -> VehicleParams:
    """Read a vehicle TOML file (a ``[vehicle]`` table holding every field)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InvalidParameterError(f"{path}: not valid TOML: {exc}") from None
    if "vehicle" not in data or not isinstance(data["vehicle"], dict):
        raise InvalidParameterError(f"{path}: needs a [vehicle] table")
    extra = sorted(set(data) - {"vehicle", "wake"})
    if extra:
        raise InvalidParameterError(
            f"{path}: unknown table(s) {extra}; only [vehicle] and [wake] are read"
        )
    values = dict(data["vehicle"])
    if "wake" in data:
        clash = sorted(k for k in values if k in WAKE_CURVE_FIELDS or k in ("wake_set", "wake_gap"))
        if clash:
            raise InvalidParameterError(
                f"{path}: the wake is given twice, in [wake] and as [vehicle] field(s) {clash}"
            )
        values.update(wake_table_fields(data["wake"], source=str(path)))
    return vehicle_from_dict(values, source=str(path))


def load_vehicle(preset: str | Path = DEFAULT_PRESET, **overrides: Any) -> VehicleParams:
    """Vehicle parameters from a preset name (or a TOML path) with keyword overrides."""
    path = Path(preset)
    if not path.suffix:
        path = PRESET_DIR / f"{preset}.toml"
        if not path.is_file():
            raise InvalidParameterError(
                f"unknown vehicle preset {str(preset)!r}; known presets: {preset_names()}"
            )
    elif not path.is_file():
        raise InvalidParameterError(f"vehicle file {path} does not exist")
    base = read_vehicle_file(path)
    if not overrides:
        return base
    source = f"{path.name} overrides"
    return vehicle_from_dict(
        {**base.as_dict(), **expand_wake_overrides(overrides, source)}, source=source
    )
