"""Drivers by name: one spec string for every kind of policy, used by training,
evaluation and exploitability.

========================  ==========================================================
spec                      driver
========================  ==========================================================
``nash``                  the car's Nash-equilibrium controls replayed (open loop)
``stackelberg:CAR``       the Stackelberg game with CAR leading, replayed
``refined:CAR``           the refined Stackelberg game (algorithm 1) with CAR leading
``single``                the car's solo optimum (minimum lap alone) replayed
``centerline``            the scripted :class:`~f1_marl.drivers.policies.CenterlinePolicy`
``racingline``            the same scripted driver on the minimum-curvature line
``random`` / ``random:S``  uniform random normalized actions (seed S)
``ppo:PATH`` / ``sac:PATH``  a saved model folder (:mod:`f1_marl.rl.saved`)
``rllib:PATH``            an RLlib policy folder (:mod:`f1_marl.distributed.rllib_policy`)
``mpc-nash[:K=V,..]``     re-solves the Nash game of the next H metres every K metres
                          (closed loop, :mod:`f1_marl.drivers.mpc`; options ``H``,
                          ``every``, ``sweeps``, ``tol``, ``max_solve_s``)
``mpc[:K=V,..]``          the same receding horizon, the other cars as obstacles at
                          constant speed
========================  ==========================================================

The learned kinds read their folder here (:mod:`f1_marl.drivers.model_folders`) and
load the model with the loader that the module named in the table registers when it is
imported (the command line and the training modules import it; without it the error
says what to import): this layer imports nothing above it.

Each kind is one entry of :data:`POLICY_KINDS` (name, factory, argument rule, usage,
docs line); parsing and resolution look it up there, and
:func:`register_policy_kind` adds one (the table above lists the built-in entries).

Replays start the car at the solution's own start state (open loop: the controls are
those of the solution's nodes). Equilibria come from the stored ``baselines/`` files
when the scenario is theirs (same track, mesh, cars and starts; the stored Stackelberg
files are the refined set's games, so there ``stackelberg:A`` and ``refined:A`` are the
same solution), else they are solved once and cached in
``$F1_MARL_CACHE/equilibria`` (default ``~/.cache/f1_marl/equilibria``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from f1_marl.drivers.model_folders import (
    missing_loader_hint,
    model_loader,
    read_meta,
    read_rllib_meta,
    read_scenario,
)
from f1_marl.drivers.mpc import MpcOptionError, RecedingHorizonPolicy, parse_mpc_options, solo_plans
from f1_marl.drivers.policies import (
    CenterlinePolicy,
    Policy,
    RandomPolicy,
    ReplayPolicy,
    start_of,
)
from f1_marl.drivers.solutions import replayed_solution
from f1_marl.errors import F1MarlError
from f1_marl.ocp.solution import Solution
from f1_marl.scenario import Scenario

REPLAY_KINDS = ("nash", "stackelberg", "refined", "single")
Progress = Callable[[str], None]


class PolicySpecError(F1MarlError, ValueError):
    """A policy spec is malformed or names a car, file or folder that does not exist."""


@dataclass
class Driver:
    """A resolved spec for one car: the policy, and for replays the solution and the
    car's start state in it (``reset(options={"start": {car: start}})``)."""

    spec: str
    car: str
    policy: Policy
    solution: Solution | None = None
    start: dict[str, float] | None = None

    @property
    def is_replay(self) -> bool:
        """Whether the driver replays a solver solution (open loop)."""
        return self.solution is not None


@dataclass(frozen=True)
class PolicyKind:
    """One kind of driver by name: ``factory(arg, car, scenario, spec=..., progress=...)
    -> Driver`` builds the driver of ``car`` for the spec ``NAME[:arg]``; ``argument`` is
    ``"none"``, ``"optional"`` or ``"required"`` (then ``needs`` says what, for the
    error); ``usage`` is how the spec is written (``stackelberg:CAR``), ``doc`` its line
    of the table; ``batched``: whether it drives a batched opponent
    (:func:`batched_drivers`)."""

    name: str
    factory: Callable[..., Driver]
    doc: str
    argument: str = "none"
    needs: str = "an argument"
    usage: str = ""
    batched: bool = True


#: the policy kinds by name, in the order of the module docstring's table
POLICY_KINDS: dict[str, PolicyKind] = {}
ARGUMENT_RULES = ("none", "optional", "required")


def register_policy_kind(
    name: str,
    factory: Callable[..., Driver],
    doc: str,
    *,
    argument: str = "none",
    needs: str = "an argument",
    usage: str = "",
    batched: bool = True,
    replace: bool = False,
) -> PolicyKind:
    """Add the policy kind ``name`` (see :class:`PolicyKind`): specs ``name`` or
    ``name:ARG`` then resolve through ``factory`` wherever a policy spec is read
    (training opponents, evaluation, exploitability, the command line)."""
    key = str(name).strip().lower()
    if not key or ":" in key:
        raise PolicySpecError(f"policy kind {name!r}: a name without ':' is needed")
    if argument not in ARGUMENT_RULES:
        raise PolicySpecError(
            f"policy kind {name!r}: argument must be one of {ARGUMENT_RULES}, got {argument!r}"
        )
    if key in POLICY_KINDS and not replace:
        raise PolicySpecError(f"policy kind {key!r} is already registered (replace=True)")
    entry = PolicyKind(key, factory, doc, argument, needs, usage or key, batched)
    POLICY_KINDS[key] = entry
    return entry


def policy_usage() -> str:
    """The registered kinds as written in a spec (``nash, stackelberg:CAR, ...``)."""
    return ", ".join(k.usage for k in POLICY_KINDS.values())


def policy_kind(kind: str, text: str | None = None) -> PolicyKind:
    """The registered kind ``kind`` (a PolicySpecError naming the known ones if none)."""
    entry = POLICY_KINDS.get(kind)
    if entry is None:
        shown = kind if text is None else text
        raise PolicySpecError(
            f"policy spec {shown!r}: unknown kind {kind!r}; known: {tuple(POLICY_KINDS)}"
        )
    return entry


def parse_spec(text: str) -> tuple[str, str]:
    """(kind, argument) of a spec such as ``stackelberg:A`` or ``ppo:baselines/x``."""
    kind, _, arg = str(text).strip().partition(":")
    kind = kind.lower()
    entry = policy_kind(kind, text)
    if entry.argument == "required" and not arg:
        raise PolicySpecError(f"policy spec {text!r}: {kind} needs {entry.needs} ({kind}:...)")
    if entry.argument == "none" and arg:
        raise PolicySpecError(f"policy spec {text!r}: {kind} takes no argument")
    return kind, arg


def resolve(spec: str, car: str, scenario: Scenario, *, progress: Progress | None = None) -> Driver:
    """The driver of ``car`` in ``scenario`` for ``spec`` (see the module docstring)."""
    kind, arg = parse_spec(spec)
    scenario.car(car)  # names the cars if absent
    return POLICY_KINDS[kind].factory(arg, car, scenario, spec=spec, progress=progress)


def _replay_factory(kind: str) -> Callable[..., Driver]:
    def make(
        arg: str, car: str, scenario: Scenario, *, spec: str, progress: Progress | None = None
    ) -> Driver:
        solution = replayed_solution(kind, arg, car, scenario, progress=progress)
        assert solution is not None
        return Driver(
            spec, car, ReplayPolicy(solution, car), solution, start_of(solution, [car])[car]
        )

    return make


def _scripted_factory(line: str) -> Callable[..., Driver]:
    def make(arg: str, car: str, scenario: Scenario, *, spec: str, **ctx: Any) -> Driver:
        offset = 2.5 if line == "centerline" else None
        return Driver(spec, car, CenterlinePolicy(scenario, car, line=line, offset=offset))

    return make


def _random(arg: str, car: str, scenario: Scenario, *, spec: str, **ctx: Any) -> Driver:
    try:
        seed = int(arg) if arg else None
    except ValueError:
        raise PolicySpecError(f"policy spec {spec!r}: the seed must be an integer") from None
    return Driver(spec, car, RandomPolicy(seed))


def _model_folder(spec: str, arg: str) -> Path:
    folder = Path(arg)
    if not folder.is_dir():
        raise PolicySpecError(f"policy spec {spec!r}: no model folder {folder}")
    return folder


def _model_factory(kind: str, read: Callable[[Path], Any], fits: bool) -> Callable[..., Driver]:
    """A learned driver: the folder checked and read by the plain reader ``read`` (a
    ModelFolderError before any loader), the policy made by the kind's registered
    model loader (:mod:`f1_marl.drivers.model_folders`), and with ``fits`` the model's
    training scenario checked against the driven one (:func:`check_model_fits`)."""

    def make(arg: str, car: str, scenario: Scenario, *, spec: str, **ctx: Any) -> Driver:
        folder = _model_folder(spec, arg)
        read(folder)
        loader = model_loader(kind)
        if loader is None:
            raise PolicySpecError(
                f"policy spec {spec!r}: no model loader for {kind} folders is registered; "
                f"{missing_loader_hint(kind)}"
            )
        policy = loader.load(folder, car)
        if fits:
            check_model_fits(spec, folder, scenario)
        return Driver(spec, car, policy)

    return make


for _name, _usage, _doc in (
    ("nash", "nash", "the car's Nash-equilibrium controls replayed (open loop)"),
    ("stackelberg", "stackelberg:CAR", "the Stackelberg game with CAR leading, replayed"),
    ("refined", "refined:CAR", "the refined Stackelberg game (algorithm 1) with CAR leading"),
    ("single", "single", "the car's solo optimum (minimum lap alone) replayed"),
):
    register_policy_kind(
        _name,
        _replay_factory(_name),
        _doc,
        argument="required" if ":" in _usage else "none",
        needs="a leading car",
        usage=_usage,
    )
register_policy_kind(
    "centerline",
    _scripted_factory("centerline"),
    "the scripted CenterlinePolicy on the centerline",
    batched=False,
)
register_policy_kind(
    "racingline",
    _scripted_factory("min-curvature"),
    "the same scripted driver on the minimum-curvature line",
    batched=False,
)
register_policy_kind(
    "random",
    _random,
    "uniform random normalized actions (seed SEED)",
    argument="optional",
    usage="random[:SEED]",
)
for _name, _doc in (
    ("ppo", "a saved PPO model folder (f1_marl.rl.saved)"),
    ("sac", "a saved SAC model folder (f1_marl.rl.saved)"),
):
    register_policy_kind(
        _name,
        _model_factory(_name, read_meta, fits=True),
        _doc,
        argument="required",
        needs="a model folder",
        usage=f"{_name}:PATH",
    )
register_policy_kind(
    "rllib",
    _model_factory("rllib", read_rllib_meta, fits=False),
    "an RLlib policy folder (f1_marl.distributed.rllib_policy)",
    argument="required",
    needs="a model folder",
    usage="rllib:PATH",
)


def _mpc_factory(game: bool) -> Callable[..., Driver]:
    def make(
        arg: str, car: str, scenario: Scenario, *, spec: str, progress: Progress | None = None
    ) -> Driver:
        try:
            options = parse_mpc_options(spec, arg, float(scenario.mesh().s[-1]))
        except MpcOptionError as exc:
            raise PolicySpecError(str(exc)) from None
        policy = RecedingHorizonPolicy(
            scenario, car, game=game, options=options, plans=solo_plans(scenario, progress)
        )
        return Driver(spec, car, policy)

    return make


register_policy_kind(
    "mpc-nash",
    _mpc_factory(True),
    "re-solves the Nash game of the next H metres every K metres (closed loop)",
    argument="optional",
    usage="mpc-nash[:H=600,every=50]",
    batched=False,
)
register_policy_kind(
    "mpc",
    _mpc_factory(False),
    "the same receding horizon, the other cars as obstacles at constant speed",
    argument="optional",
    usage="mpc[:H=600,every=50]",
    batched=False,
)


def check_model_fits(spec: str, folder: Path, scenario: Scenario) -> None:
    """A model folder's training scenario against the one it is to drive in: another
    number of cars (another observation size) is a PolicySpecError; another track a
    warning naming both (the model drives, but was never trained there)."""
    trained = read_scenario(folder)
    if len(trained.cars) != len(scenario.cars):
        raise PolicySpecError(
            f"policy spec {spec!r}: the model was trained for {len(trained.cars)} car(s) "
            f"({', '.join(trained.car_names)}; its observations are sized for them), the "
            f"scenario {scenario.name!r} has {len(scenario.cars)} "
            f"({', '.join(scenario.car_names)})"
        )
    if Path(trained.track_name).stem != Path(scenario.track_name).stem:
        warnings.warn(
            f"policy spec {spec!r}: the model was trained on track {trained.track_name!r}, "
            f"it now drives on {scenario.track_name!r} (expect retirements)",
            UserWarning,
            stacklevel=3,
        )


def resolve_all(
    specs: Mapping[str, str], scenario: Scenario, *, progress: Progress | None = None
) -> dict[str, Driver]:
    """One driver per car of the scenario from ``{car: spec}`` (every car needed)."""
    names = list(scenario.car_names)
    if sorted(specs) != sorted(names):
        raise PolicySpecError(
            f"need one policy per car {names} of scenario {scenario.name!r}, got {sorted(specs)}"
        )
    return {car: resolve(specs[car], car, scenario, progress=progress) for car in names}


class BatchedReplay:
    """A replayed solution as a batched opponent (:class:`F1VecEnv` ``opponents``): the
    controls of interval ``node`` of every race, from the solution's start."""

    action_mode = "physical"

    def __init__(self, driver: Driver) -> None:
        assert driver.solution is not None
        self._controls = driver.solution.car(driver.car).controls.T.copy()  # (N-1, 5)
        self.start = driver.start

    def act(self, observations: np.ndarray, nodes: np.ndarray) -> np.ndarray:
        """Controls (n_races, 5) [SI] at the races' nodes."""
        return self._controls.take(nodes, axis=0)


class BatchedPolicy:
    """A learned or random driver as a batched opponent (normalized actions, or the
    policy's physical ones; starts drawn from the scenario's ranges)."""

    action_mode = "normalized"
    start = None

    def __init__(self, driver: Driver, seed: int | None = None) -> None:
        self._policy = driver.policy
        self._rng = np.random.default_rng(seed)
        self.action_mode = getattr(driver.policy, "action_mode", "normalized")

    def act(self, observations: np.ndarray, nodes: np.ndarray) -> np.ndarray:
        """Normalized actions (n_races, 4), or SI controls (n_races, 5)."""
        if isinstance(self._policy, RandomPolicy):
            return self._rng.uniform(-1.0, 1.0, size=(len(nodes), 4))
        return self._policy.predict_batch(observations)


def batched_drivers(
    specs: Mapping[str, str], scenario: Scenario, *, progress: Progress | None = None
) -> dict[str, BatchedReplay | BatchedPolicy]:
    """Opponents for :class:`~f1_marl.env.vec_env.F1VecEnv` from ``{car: spec}``:
    replays (equilibria, solo optimum), learned models and random drivers. The scripted
    ``centerline`` and ``racingline`` drive one race at a time (use
    :class:`~f1_marl.env.SingleCarEnv`)."""
    out: dict[str, BatchedReplay | BatchedPolicy] = {}
    for car, spec in specs.items():
        kind, arg = parse_spec(spec)
        if not POLICY_KINDS[kind].batched:
            raise PolicySpecError(
                f"opponent {car}={spec!r}: {kind} drives one race at a time (not batched: "
                "the scripted drivers and the closed-loop mpc drivers); use a replay "
                "(nash, single, ...), a model or random, or SingleCarEnv"
            )
        driver = resolve(spec, car, scenario, progress=progress)
        seed = int(arg) if kind == "random" and arg else None
        out[car] = BatchedReplay(driver) if driver.is_replay else BatchedPolicy(driver, seed)
    return out


def describe(drivers: Mapping[str, Driver]) -> dict[str, Any]:
    """Plain-data summary of resolved drivers (spec and, for replays, the solution's
    kind and lap time)."""
    out: dict[str, Any] = {}
    for car, d in drivers.items():
        entry: dict[str, Any] = {"spec": d.spec}
        if d.solution is not None:
            entry.update(kind=d.solution.kind, solver_lap_time_s=d.solution.car(car).lap_time)
        out[car] = entry
    return out
