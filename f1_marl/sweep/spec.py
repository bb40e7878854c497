"""Sweep files: a base scenario, a game, and a grid or list of overrides, as cases.

File format (TOML; energies in J, times in s, like the scenario files)::

    [sweep]
    name = "energy-overtake"     # default: the file's stem
    description = "..."
    scenario = "default"         # base scenario: envs name, or a path (relative to this file)
    game = "nash"                # single | nash | stackelberg | refined | ibr
    leader = "A"                 # stackelberg: the leader (default: the first car)
    car = "A"                    # single: the car solved (default: the first car)
    verify = true                # games: compute every car's exploitability
    exploit_tol = 1e-3           # s: a game result is verified below this, for every car
    eps_schedule = [1e-6]        # KKT games: Scholtes relaxation per stage
    repairs = 2                  # KKT games: repaired re-solves at most (GameOptions)
    repair_responses = 6         # KKT games: best responses per repair at most
    neighbour_starts = false     # KKT games: retry a failed case from a verified
                                 # neighbour's solution; "first": continuation (below)

    [base]                       # overrides applied to every case
    track = "Monza"
    gap = 0.1                    # s: car i starts i * gap after the first car
                                 # (Scenario.with_gap: negative, the last car ahead)
    A.dE_b_target = 0.0          # per-car: any CarSpec or VehicleParams field, or preset

    [grid]                       # every combination of these lists
    B.dE_b_target = [0.0, -2.0e5, -4.0e5]

    [[case]]                     # explicit cases, each combined with the grid
    name = "B-ahead"             # optional: default built from the case's own values
    gap = -0.5

Override keys: the scenario fields ``track``, ``mesh_n``, ``mesh_refinement``, ``wake``,
``collision``, ``start``, ``model``; ``gap``; ``CAR.FIELD`` for a car's start (``t_init``,
``y_init``, ``v_init``, ``phi_init``, the reset ranges ``*_range = [low, high]``), its
``preset`` or any vehicle parameter (text fields such as ``wake_set`` as strings); and
``game``, ``leader``, ``car``. A case applies, in order: the scenario fields, each car's
preset, the ``model``, ``gap``, then the per-car fields (so ``B.t_init`` wins over
``gap``).

Neighbour starts (``neighbour_starts = true``, Nash and Stackelberg): two cases are
neighbours when they differ in one grid field only, by one step of its list. After
the sweep's cases have run, a case of this run that failed (not converged or not
verified) is run again from a verified neighbour's solution: the neighbour's laps,
given the case's own vehicle parameters, answered by ``start_sweeps`` sweeps of best
responses in the case's scenario, are the KKT start instead of the sweeps from the solo
laps. Along a sweep parameter the equilibria move continuously where their structure
(who passes whom where) stays; a start in the right structure is what a hard case
lacks (Monza, case study 3). Each (case, neighbour) pair is tried once, one neighbour
per case and round; a case it solves can start its own failed neighbours in the next
round, until no failed case has a verified neighbour left to try. The record says
which neighbour started it (``start_case``).

``neighbour_starts = "first"`` (continuation in the grid): only the *seed* cases run
from the solo laps at first, the corners of each grid (for one grid field: its first
and last value; cases without a grid are all seeds); every other case runs as soon as
its *parent* is verified, from the parent's solution: the neighbour one grid step
nearer its nearest seed (:meth:`SweepSpec.continuation_parents`), so the solved region
grows from the seeds, each case starting from a solved neighbour instead of from the
solo laps, and a process takes the next ready case as soon as it is free (one that
would wait takes a *spare* case: a waiting case with another verified neighbour, from
that neighbour; its record names it). Then the
rounds above run for the cases whose parent failed (from their other verified
neighbours); a case that no verified neighbour reaches runs from the solo laps once
the rounds stop (and can then start its own neighbours); a case that failed from
every verified neighbour it has is reported failed (it is not run from the solo laps
as well).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from f1_marl.errors import F1MarlError, InvalidParameterError, SweepSpecError
from f1_marl.fileio import SAFE_NAME, safe_name, why_not_a_file
from f1_marl.games.registry import game_names
from f1_marl.scenario import Scenario, load_scenario, scenario_to_dict
from f1_marl.vehicle import CHOICE_FIELDS, load_vehicle

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

GAMES = game_names()
SCENARIO_KEYS = ("track", "mesh_n", "mesh_refinement", "wake", "collision", "start", "model")
GAME_KEYS = ("game", "leader", "car")
_SWEEP_KEYS = {
    "name",
    "description",
    "scenario",
    "verify",
    "exploit_tol",
    "eps_schedule",
    "repairs",
    "repair_responses",
    "neighbour_starts",
    *GAME_KEYS,
}
#: [sweep] fields passed to the KKT games' GameOptions (integers; minimum)
REPAIR_KEYS = {"repairs": 0, "repair_responses": 1}
_TABLES = {"sweep", "base", "grid", "case"}
#: Case fields that are not part of its fingerprint (the name, how the overrides were
#: spelt, the base scenario's file: the resolved scenario is; and the runner's start)
_NOT_FINGERPRINTED = ("name", "overrides", "scenario", "start_from", "start_case")
#: The most cases one sweep file may hold: each is validated (its scenario built) when
#: the file is read and is a solve of seconds to minutes; larger studies are several files
MAX_CASES = 10_000


@dataclass(frozen=True)
class Case:
    """One case of a sweep: plain data (JSON friendly), so that any engine can run it.

    ``overrides`` are (key, value) pairs in the order they were given (see the module
    docstring for the keys); ``scenario`` is the base scenario's name or absolute path.
    """

    name: str
    scenario: str
    game: str
    overrides: tuple[tuple[str, Any], ...] = ()
    leader: str | None = None
    car: str | None = None
    verify: bool = True
    exploit_tol: float = 1e-3  # s
    eps_schedule: tuple[float, ...] | None = None
    repairs: int | None = None  # KKT games: GameOptions.repairs (None: its default)
    repair_responses: int | None = None  # ... and GameOptions.repair_responses
    neighbour_starts: bool = False  # KKT games: failed cases retried from neighbours
    # Set by the runner, not by the file: the solution (path relative to the sweep's
    # folder) and name of the verified neighbour this run starts from.
    start_from: str | None = None
    start_case: str | None = None

    def __post_init__(self) -> None:
        try:  # the name is a file name: OUT/cases/<name>.npz
            safe_name(self.name, "case name")
        except InvalidParameterError as exc:
            raise SweepSpecError(str(exc)) from None

    def build_scenario(self) -> Scenario:
        """The case's scenario: the base scenario with the overrides applied."""
        return apply_overrides(load_scenario(self.scenario), dict(self.overrides), self.name)

    def to_dict(self) -> dict[str, Any]:
        """Plain-data form (inverse: :meth:`from_dict`)."""
        data = dataclasses.asdict(self)
        data["overrides"] = [list(kv) for kv in self.overrides]
        data["eps_schedule"] = None if self.eps_schedule is None else list(self.eps_schedule)
        return data

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Case:
        """A case from :meth:`to_dict`'s output."""
        data = dict(data)
        data["overrides"] = tuple((k, v) for k, v in data.get("overrides", ()))
        if data.get("eps_schedule") is not None:
            data["eps_schedule"] = tuple(data["eps_schedule"])
        return cls(**data)

    def fingerprint(self) -> str:
        """sha256 (16 hex digits) of what the case solves: its resolved scenario (every
        vehicle field, not the file it came from), the game and the options. Two cases
        with the same fingerprint give the same result; the name is not part of it."""
        scenario = scenario_to_dict(self.build_scenario())
        scenario.pop("source", None)
        what = {k: v for k, v in self.to_dict().items() if k not in _NOT_FINGERPRINTED}
        for key in REPAIR_KEYS:  # unset: as before these fields existed (resumable)
            if what[key] is None:
                del what[key]
        if not what["neighbour_starts"]:
            del what["neighbour_starts"]
        text = json.dumps({"scenario": scenario, **what}, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep file: its name, source and cases (in order)."""

    name: str
    source: str
    cases: tuple[Case, ...]
    description: str = ""
    #: case name -> its neighbours' names (one grid field one step apart), in grid order
    neighbours: dict[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)
    #: ``neighbour_starts = "first"``: seeds from the solo laps, the rest from neighbours
    neighbours_first: bool = False

    def seeds(self) -> tuple[str, ...]:
        """The cases a continuation sweep (``neighbours_first``) runs from the solo laps
        first: in each group of cases linked by neighbours, those with the fewest
        neighbours (a grid's corners; the two ends of a single grid field), in case
        order; a case without neighbours is its own group."""
        group: dict[str, int] = {}
        for case in self.cases:
            if case.name in group:
                continue
            todo, group[case.name] = [case.name], len(group)
            while todo:
                for near in self.neighbours.get(todo.pop(), ()):
                    if near not in group:
                        group[near] = group[case.name]
                        todo.append(near)
        fewest: dict[int, int] = {}
        for name, g in group.items():
            fewest[g] = min(fewest.get(g, 1 << 30), len(self.neighbours.get(name, ())))
        return tuple(c.name for c in self.cases
                     if len(self.neighbours.get(c.name, ())) == fewest[group[c.name]])

    def continuation_parents(self) -> dict[str, str]:
        """Each case of a continuation sweep but the seeds: the neighbour it starts from,
        one grid step nearer its nearest seed (a breadth-first search from all the
        seeds at once; at equal distance the first seed in case order wins, then the
        first neighbour in grid order). A case no seed reaches has none."""
        seeds = self.seeds()
        parent: dict[str, str] = {}
        seen, frontier = set(seeds), list(seeds)
        while frontier:
            reached = []
            for name in frontier:
                for near in self.neighbours.get(name, ()):
                    if near not in seen:
                        seen.add(near)
                        parent[near] = name
                        reached.append(near)
            frontier = reached
        return parent

    def case(self, name: str) -> Case:
        """The case called ``name``."""
        for c in self.cases:
            if c.name == name:
                return c
        raise KeyError(f"{self.source}: no case {name!r}")


def _fail(source: str, where: str, text: str) -> SweepSpecError:
    return SweepSpecError(f"{source}: {where}: {text}")


def _flatten(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """TOML dotted keys (``B.dE_b_target = 1``) arrive as nested tables: flatten them."""
    flat: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(_flatten(value, name + "."))
        else:
            flat[name] = value
    return flat


def _is_number(value: Any) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    )


def _check_value(key: str, value: Any, cars: tuple[str, ...], source: str, where: str) -> None:
    """Type checks of one override (the scenario and vehicle checks come on top)."""
    bad = None
    if key == "game":
        if value not in GAMES:
            bad = f"must be one of {list(GAMES)}"
    elif key in ("leader", "car"):
        if value not in cars:
            bad = f"must be a car of the scenario {list(cars)}"
    elif key in ("track", "start", "model"):
        if not isinstance(value, str) or not value:
            bad = "must be a non-empty string"
    elif key in ("wake", "collision"):
        if not isinstance(value, bool):
            bad = "must be true or false"
    elif key == "mesh_n":
        if isinstance(value, bool) or not isinstance(value, int) or (value != 0 and value < 10):
            bad = "must be 0 (the track's default) or an integer >= 10"
    elif key in ("mesh_refinement", "gap"):
        if not _is_number(value):
            bad = "must be a finite number"
    else:
        car, _, fld = key.partition(".")
        if not fld or "." in fld:
            known = [*SCENARIO_KEYS, "gap", *GAME_KEYS, "CAR.FIELD"]
            bad = f"unknown override; known: {known}"
        elif car not in cars:
            bad = f"no car {car!r} in the scenario; cars: {list(cars)}"
        elif fld == "preset":
            if not isinstance(value, str):
                bad = "must be a preset name or path"
        elif fld.endswith("_range"):
            if not (isinstance(value, list) and len(value) == 2 and all(map(_is_number, value))):
                bad = "must be a list [low, high] of finite numbers"
        elif fld in CHOICE_FIELDS:
            if not isinstance(value, str) or not value:
                bad = "must be a non-empty string"
        elif not _is_number(value):
            bad = "must be a finite number"
    if bad:
        raise _fail(source, where, f"field {key!r} = {value!r} {bad}")


def apply_overrides(scenario: Scenario, overrides: dict[str, Any], case: str = "") -> Scenario:
    """``scenario`` with the sweep overrides applied (game keys ignored; see the module
    docstring for the order). Errors name the case and the field."""
    where = f"case {case!r}: " if case else ""
    try:
        changes = {k: v for k, v in overrides.items() if k in SCENARIO_KEYS and k != "model"}
        scenario = load_scenario(scenario, **changes) if changes else scenario
        per_car = [(k.partition(".")[0], k.partition(".")[2], v) for k, v in overrides.items()
                   if "." in k]
        for car, fld, value in per_car:
            if fld == "preset":
                spec = scenario.car(car)
                new = dataclasses.replace(spec, params=load_vehicle(value))
                scenario = scenario.replace(
                    cars=tuple(new if c.name == car else c for c in scenario.cars)
                )
        if "model" in overrides:  # after the presets, which it adjusts
            scenario = load_scenario(scenario, model=overrides["model"])
        if "gap" in overrides:
            scenario = scenario.with_gap(float(overrides["gap"]))
        for car, fld, value in per_car:
            if fld.endswith("_range"):
                scenario = scenario.with_car(car, **{fld: tuple(float(x) for x in value)})
            elif fld in CHOICE_FIELDS:
                scenario = scenario.with_car(car, **{fld: value})
            elif fld != "preset":
                scenario = scenario.with_car(car, **{fld: float(value)})
    except F1MarlError as exc:
        raise SweepSpecError(f"{where}{exc}") from None
    return scenario


def _format(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _auto_name(pairs: list[tuple[str, Any]]) -> str:
    """A case's name from its values, a safe file name (:data:`f1_marl.fileio.SAFE_NAME`):
    other characters become ``_``, and a name too long keeps its start and a hash."""
    if not pairs:
        return "base"
    text = "_".join(f"{k}={_format(v)}" for k, v in pairs)
    name = re.sub(r"[^A-Za-z0-9._=+-]", "_", text).replace("..", "_")
    if not SAFE_NAME.fullmatch(name):
        digest = hashlib.sha256(name.encode()).hexdigest()[:12]
        name = f"c{re.sub(r'^[^A-Za-z0-9]+', '', name)[:100]}_{digest}"
    return name


def parse_sweep(
    data: dict[str, Any],
    source: str,
    base_dir: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> SweepSpec:
    """A :class:`SweepSpec` from parsed TOML data; errors name ``source``, table, field.
    At most :data:`MAX_CASES` cases (counted before any is built); ``progress`` gets a
    line every few seconds while the cases' scenarios are validated."""
    extra = sorted(set(data) - _TABLES)
    if extra:
        raise SweepSpecError(f"{source}: unknown table(s) {extra}; known: {sorted(_TABLES)}")
    head = data.get("sweep", {})
    if not isinstance(head, dict):
        raise SweepSpecError(f"{source}: [sweep] must be a table")
    unknown = sorted(set(head) - _SWEEP_KEYS)
    if unknown:
        raise _fail(source, "[sweep]", f"unknown field(s) {unknown}; known: {sorted(_SWEEP_KEYS)}")
    base_name = head.get("scenario", "default")
    if not isinstance(base_name, str) or not base_name:
        raise _fail(source, "[sweep]", "field 'scenario' must be a scenario name or path")
    if base_name.endswith(".toml") and base_dir is not None and not Path(base_name).is_absolute():
        base_name = str((base_dir / base_name).resolve())
    try:
        base_scenario = load_scenario(base_name)
    except F1MarlError as exc:
        raise _fail(source, "[sweep]: field 'scenario'", str(exc)) from None
    cars = base_scenario.car_names

    options: dict[str, Any] = {"game": head.get("game", "nash")}
    for key in ("leader", "car"):
        if key in head:
            options[key] = head[key]
    for key, value in options.items():
        _check_value(key, value, cars, source, "[sweep]")
    if "verify" in head and not isinstance(head["verify"], bool):
        raise _fail(source, "[sweep]", "field 'verify' must be true or false")
    if "name" in head:
        try:
            safe_name(head["name"], "field 'name'")
        except InvalidParameterError as exc:
            raise _fail(source, "[sweep]", str(exc)) from None
    neighbour_starts = head.get("neighbour_starts", False)
    if not isinstance(neighbour_starts, bool) and neighbour_starts != "first":
        raise _fail(source, "[sweep]", "field 'neighbour_starts' must be true, false or "
                    f"\"first\", got {neighbour_starts!r}")
    tol = head.get("exploit_tol", 1e-3)
    if not _is_number(tol) or tol <= 0:
        raise _fail(source, "[sweep]", f"field 'exploit_tol' must be a number > 0, got {tol!r}")
    eps = head.get("eps_schedule")
    if eps is not None and (
        not isinstance(eps, list) or not eps or not all(_is_number(e) and e > 0 for e in eps)
    ):
        raise _fail(source, "[sweep]", f"field 'eps_schedule' must be a list of numbers > 0, got {eps!r}")

    for key, least in REPAIR_KEYS.items():
        value = head.get(key)
        bad = isinstance(value, bool) or not isinstance(value, int) or value < least
        if value is not None and bad:
            raise _fail(
                source, "[sweep]", f"field {key!r} must be an integer >= {least}, got {value!r}"
            )

    def table(name: str) -> dict[str, Any]:
        raw = data.get(name, {})
        if not isinstance(raw, dict):
            raise SweepSpecError(f"{source}: [{name}] must be a table")
        return _flatten(raw)

    base = table("base")
    for key, value in base.items():
        _check_value(key, value, cars, source, "[base]")
    grid = table("grid")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise _fail(source, "[grid]", f"field {key!r} must be a non-empty list of values")
        for value in values:
            _check_value(key, value, cars, source, "[grid]")
    raw_cases = data.get("case", [{}])
    if not isinstance(raw_cases, list) or not raw_cases:
        raise SweepSpecError(f"{source}: [[case]] must be a list of tables")
    entries: list[tuple[str | None, list[tuple[str, Any]]]] = []
    for i, raw in enumerate(raw_cases):
        if not isinstance(raw, dict):
            raise SweepSpecError(f"{source}: [[case]] {i + 1} must be a table")
        flat = _flatten(raw)
        name = flat.pop("name", None)
        if name is not None:
            try:
                safe_name(name, "field 'name'")
            except InvalidParameterError as exc:
                raise _fail(source, f"[[case]] {i + 1}", str(exc)) from None
        for key, value in flat.items():
            _check_value(key, value, cars, source, f"[[case]] {i + 1}")
        entries.append((name, list(flat.items())))

    keys = list(grid)
    count = len(entries) * math.prod(len(grid[k]) for k in keys)
    if count > MAX_CASES:
        sizes = " x ".join(f"{len(grid[k])} ({k})" for k in keys) or "1"
        raise SweepSpecError(
            f"{source}: {count} cases ({len(entries)} [[case]] x grid {sizes}), more than "
            f"MAX_CASES = {MAX_CASES} per sweep file; split it into several files"
        )
    cases: list[Case] = []
    at: dict[tuple[int, tuple[int, ...]], str] = {}  # (entry, grid indices) -> case name
    for entry, (name, own) in enumerate(entries):
        for index in itertools.product(*(range(len(grid[k])) for k in keys)):
            point = tuple(grid[k][i] for k, i in zip(keys, index, strict=True))
            varying = own + list(zip(keys, point))
            merged = {**options, **base, **dict(varying)}
            grid_part = list(zip(keys, point))
            if name is None:
                case_name = _auto_name(varying)
            else:
                case_name = f"{name}_{_auto_name(grid_part)}" if keys else name
            game = merged.pop("game")
            leader = merged.pop("leader", None)
            car = merged.pop("car", None)
            cases.append(
                Case(
                    name=case_name,
                    scenario=base_name,
                    game=game,
                    overrides=tuple(merged.items()),
                    leader=leader if game == "stackelberg" else None,
                    car=car if game == "single" else None,
                    verify=head.get("verify", True),
                    exploit_tol=float(tol),
                    eps_schedule=None if eps is None else tuple(float(e) for e in eps),
                    repairs=head.get("repairs"),
                    repair_responses=head.get("repair_responses"),
                    neighbour_starts=bool(neighbour_starts) and game in ("nash", "stackelberg"),
                )
            )
            at[(entry, index)] = case_name
    counts = Counter(c.name for c in cases)  # linear in the number of cases
    dupes = sorted(n for n, k in counts.items() if k > 1)
    if dupes:
        raise SweepSpecError(f"{source}: case names must be unique; repeated: {dupes[:20]}"
                             + (f" and {len(dupes) - 20} more" if len(dupes) > 20 else ""))
    tracks: set[str] = set()
    last_say = time.perf_counter()
    for i, c in enumerate(cases):  # every case's scenario must build (vehicle and scenario checks)
        if progress is not None and time.perf_counter() - last_say > 2.0:
            last_say = time.perf_counter()
            progress(f"{source}: validating case {i + 1}/{len(cases)}")
        try:
            scenario = c.build_scenario()
            if scenario.track_name not in tracks:
                scenario.track()  # a missing track is an error now, not N failed cases
                tracks.add(scenario.track_name)
        except SweepSpecError as exc:
            raise SweepSpecError(f"{source}: {exc}") from None
        except F1MarlError as exc:
            raise _fail(source, f"case {c.name!r}: field 'track'", str(exc)) from None
        if c.game in ("nash", "stackelberg", "refined", "ibr") and len(cars) < 2:
            raise _fail(source, f"case {c.name!r}", f"game {c.game!r} needs at least two cars")
    return SweepSpec(
        name=head.get("name", Path(source).stem),
        source=source,
        cases=tuple(cases),
        description=head.get("description", ""),
        neighbours=_grid_neighbours(at),
        neighbours_first=neighbour_starts == "first",
    )


def _grid_neighbours(at: dict[tuple[int, tuple[int, ...]], str]) -> dict[str, tuple[str, ...]]:
    """Each case's neighbours: the cases of the same [[case]] entry whose grid indices
    differ in one field by one step (lower step first, fields in grid order)."""
    out: dict[str, tuple[str, ...]] = {}
    for (entry, index), name in at.items():
        near = []
        for axis in range(len(index)):
            for step in (-1, 1):
                moved = index[:axis] + (index[axis] + step,) + index[axis + 1 :]
                if (entry, moved) in at:
                    near.append(at[(entry, moved)])
        out[name] = tuple(near)
    return out


def load_sweep(
    path: str | Path,
    progress: Callable[[str], None] | None = None,
    base: dict[str, Any] | None = None,
) -> SweepSpec:
    """Read and validate a sweep file (errors name the file, table and field);
    ``progress``: see :func:`parse_sweep`; ``base``: overrides set in the file's
    ``[base]`` table before it is read (``f1-marl sweep --set``: the same study with
    the paper's model, say), or with a key ``grid.KEY`` the list of that grid field."""
    path = Path(path)
    if path.is_dir():
        raise SweepSpecError(f"sweep file {path} is a directory, not a TOML file")
    if not path.is_file():
        raise SweepSpecError(f"sweep file {path} {why_not_a_file(path)}")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SweepSpecError(f"{path}: not valid TOML: {exc}") from None
    except OSError as exc:
        raise SweepSpecError(f"sweep file {path}: cannot be read ({exc.strerror or exc})") from None
    for key, value in (base or {}).items():
        # "grid.KEY" replaces a grid list (a subset of a study's cases), else [base]
        name, field_ = ("grid", key[5:]) if key.startswith("grid.") else ("base", key)
        table = data.setdefault(name, {})
        if not isinstance(table, dict):
            raise SweepSpecError(f"{path}: [{name}] must be a table")
        table[field_] = value
    return parse_sweep(data, str(path), path.parent.resolve(), progress)
