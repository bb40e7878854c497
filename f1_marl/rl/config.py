"""Training configurations: one dataclass, read from and written to TOML.

A config file has a ``[train]`` table (what to train, on what, for how long), an
algorithm table (``[ppo]`` or ``[sac]``: keyword arguments of the stable-baselines3
constructor, ``net_arch`` and ``log_std_init`` going into ``policy_kwargs``) and, for a
learner against fixed drivers, an ``[opponents]`` table ``car = "SPEC"`` (policy specs,
:mod:`f1_marl.drivers.specs`). This module imports neither torch nor SB3.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from f1_marl.errors import F1MarlError
from f1_marl.fileio import why_not_a_file

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ALGOS = ("ppo", "sac")

#: What rl-notes measured on this machine (PPO, MLP 128x128, gamma 0.999, ...), plus a
#: smaller initial action noise (see docs/benchmarks.md, RL section).
PPO_DEFAULTS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "n_steps": 256,
    "batch_size": 4096,
    "n_epochs": 5,
    "gamma": 0.999,
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "net_arch": [128, 128],
    "log_std_init": -1.0,
}
SAC_DEFAULTS: dict[str, Any] = {
    "learning_rate": 3e-4,
    "buffer_size": 300_000,
    "batch_size": 256,
    "gamma": 0.999,
    "tau": 0.005,
    "train_freq": 1,
    "gradient_steps": 1,
    "learning_starts": 2_000,
    "net_arch": [128, 128],
}


class ConfigError(F1MarlError, ValueError):
    """A training config is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run needs; steps are env-steps of the learner's rows
    (SB3's ``num_timesteps``), times in seconds."""

    algo: str = "ppo"
    scenario: str = "default"
    mesh_n: int = 0  # mesh size N; 0 keeps the scenario's (a coarse mesh trains faster)
    n_races: int = 32
    total_steps: int = 2_000_000
    seed: int = 0
    max_wall_s: float = math.inf  # stop (and save) after this much training wall time
    learners: tuple[str, ...] = ()  # cars the learner drives; () = every car (self-play)
    single_car: str = ""  # SAC single car: keep only this car of the scenario
    opponents: dict[str, str] = field(default_factory=dict)  # car -> policy spec
    eval_every: int = 500_000  # steps between deterministic evaluations (0: never)
    eval_races: int = 16
    checkpoint_every: int = 1_000_000  # steps between checkpoints (0: only at the end)
    torch_threads: int = 1
    action_map: str = "pedal"  # learner actions: a name of f1_marl.rl.actions.ACTION_MAPS
    hyper: dict[str, Any] = field(default_factory=dict)  # algorithm keyword arguments

    def algo_kwargs(self) -> dict[str, Any]:
        """The algorithm's defaults updated by ``hyper``."""
        base = PPO_DEFAULTS if self.algo == "ppo" else SAC_DEFAULTS
        return {**base, **self.hyper}

    def replace(self, **changes: Any) -> TrainConfig:
        """A copy with fields changed (checked again)."""
        return check_config(dataclasses.replace(self, **changes), "<replace>")


def check_config(cfg: TrainConfig, source: str) -> TrainConfig:
    """``cfg`` itself if every field is valid, else ConfigError naming ``source`` and
    the field."""
    if cfg.algo not in ALGOS:
        raise ConfigError(f"{source}: train.algo must be one of {ALGOS}, got {cfg.algo!r}")
    for name in ("n_races", "total_steps", "eval_races", "torch_threads"):
        value = getattr(cfg, name)
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ConfigError(f"{source}: train.{name} must be an integer >= 1, got {value!r}")
    for name in ("eval_every", "checkpoint_every", "seed", "mesh_n"):
        value = getattr(cfg, name)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise ConfigError(f"{source}: train.{name} must be an integer >= 0, got {value!r}")
    if not (isinstance(cfg.max_wall_s, int | float) and cfg.max_wall_s > 0):
        raise ConfigError(f"{source}: train.max_wall_s must be > 0, got {cfg.max_wall_s!r}")
    # deferred: SB3 (rl.actions, the action-map registry; this module imports no torch)
    from f1_marl.rl.actions import ACTION_MAPS

    if cfg.action_map not in ACTION_MAPS:
        raise ConfigError(
            f"{source}: train.action_map must be one of {tuple(ACTION_MAPS)}, "
            f"got {cfg.action_map!r}"
        )
    if cfg.algo == "sac" and not cfg.single_car:
        raise ConfigError(f"{source}: train.single_car must name the car SAC drives")
    if cfg.algo == "ppo" and cfg.single_car:
        raise ConfigError(f"{source}: train.single_car is for sac; PPO uses learners")
    overlap = set(cfg.learners) & set(cfg.opponents)
    if overlap:
        raise ConfigError(f"{source}: car(s) {sorted(overlap)} are both learner and opponent")
    base = PPO_DEFAULTS if cfg.algo == "ppo" else SAC_DEFAULTS
    unknown = sorted(set(cfg.hyper) - set(base) - _EXTRA_HYPER[cfg.algo])
    if unknown:
        raise ConfigError(
            f"{source}: [{cfg.algo}] has unknown key(s) {unknown}; known: "
            f"{sorted(set(base) | _EXTRA_HYPER[cfg.algo])}"
        )
    for key, value in cfg.hyper.items():
        _check_hyper(cfg.algo, key, value, source)
    for name in ("learners", "opponents"):
        for car in getattr(cfg, name):
            if not isinstance(car, str) or not car:
                raise ConfigError(f"{source}: train.{name}: a car name must be a non-empty "
                                  f"string, got {car!r}")
    return cfg


#: [ppo]/[sac] value rules: (kind, low, low included, high, high included); kind
#: "int", "float" (finite), "bool", "arch" (non-empty list of integers >= 1), or
#: "auto" (SAC: "auto", "auto_X" or a float in the range)
_HYPER_RULES: dict[str, dict[str, tuple[str, float, bool, float, bool]]] = {
    "ppo": {
        "learning_rate": ("float", 0.0, False, 1.0, True),
        "n_steps": ("int", 1, True, 1e7, True),
        "batch_size": ("int", 2, True, 1e8, True),  # SB3 normalizes advantages over it
        "n_epochs": ("int", 1, True, 1e4, True),
        "gamma": ("float", 0.0, False, 1.0, True),
        "gae_lambda": ("float", 0.0, True, 1.0, True),
        "clip_range": ("float", 0.0, False, math.inf, False),
        "ent_coef": ("float", 0.0, True, math.inf, False),
        "vf_coef": ("float", 0.0, True, math.inf, False),
        "max_grad_norm": ("float", 0.0, False, math.inf, False),
        "target_kl": ("float", 0.0, False, math.inf, False),
        "normalize_advantage": ("bool", 0, True, 0, True),
        "net_arch": ("arch", 1, True, 1e5, True),
        "log_std_init": ("float", -20.0, True, 5.0, True),
    },
    "sac": {
        "learning_rate": ("float", 0.0, False, 1.0, True),
        "buffer_size": ("int", 1, True, 1e9, True),
        "batch_size": ("int", 1, True, 1e8, True),
        "gamma": ("float", 0.0, False, 1.0, True),
        "tau": ("float", 0.0, False, 1.0, True),
        "train_freq": ("int", 1, True, 1e9, True),
        "gradient_steps": ("int", 1, True, 1e6, True),
        "learning_starts": ("int", 0, True, 1e12, True),
        "ent_coef": ("auto", 0.0, False, math.inf, False),
        "target_entropy": ("auto", -math.inf, False, math.inf, False),
        "use_sde": ("bool", 0, True, 0, True),
        "net_arch": ("arch", 1, True, 1e5, True),
    },
}


def _check_hyper(algo: str, key: str, value: Any, source: str) -> None:
    """One [ppo]/[sac] value against :data:`_HYPER_RULES` (ConfigError naming the table,
    field, value and rule), before SB3 sees it."""
    kind, lo, lo_in, hi, hi_in = _HYPER_RULES[algo][key]
    where = f"{source}: [{algo}] {key} = {value!r}"
    if kind == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false")
        return
    if kind == "auto" and isinstance(value, str):
        rest = value[len("auto_"):] if value.startswith("auto_") else None
        try:
            ok = value == "auto" or (key == "ent_coef" and rest is not None and float(rest) > 0)
        except ValueError:
            ok = False
        if not ok:
            raise ConfigError(f"{where}: must be \"auto\"" + (
                ", \"auto_X\" (X > 0)" if key == "ent_coef" else "") + " or a number")
        return
    if kind == "arch":
        if (not isinstance(value, list) or not value
                or not all(isinstance(v, int) and not isinstance(v, bool) for v in value)
                or not all(lo <= v <= hi for v in value)):
            raise ConfigError(f"{where}: must be a non-empty list of layer widths "
                              f"(integers from {lo:g} to {hi:g})")
        return
    want_int = kind == "int"
    is_num = isinstance(value, int | float) and not isinstance(value, bool)
    if not is_num or (want_int and not isinstance(value, int)) or not math.isfinite(value):
        raise ConfigError(f"{where}: must be {'an integer' if want_int else 'a finite number'}")
    low_ok = value >= lo if lo_in else value > lo
    high_ok = value <= hi if hi_in else value < hi
    if not (low_ok and high_ok):
        rng = ("[" if lo_in else "(") + f"{lo:g}, {hi:g}" + ("]" if hi_in else ")")
        raise ConfigError(f"{where}: must lie in {rng}")


_EXTRA_HYPER = {
    "ppo": {"vf_coef", "max_grad_norm", "target_kl", "normalize_advantage"},
    "sac": {"ent_coef", "target_entropy", "use_sde"},
}
_TRAIN_FIELDS = {f.name for f in dataclasses.fields(TrainConfig)} - {"hyper", "opponents"}


def config_from_dict(data: dict[str, Any], source: str = "<dict>") -> TrainConfig:
    """A TrainConfig from the parsed TOML tables (``train``, ``ppo``/``sac``,
    ``opponents``)."""
    # [rllib] is read by the RLlib engine (f1_marl.distributed.rllib_train) only
    unknown_tables = sorted(set(data) - {"train", "opponents", "rllib", *ALGOS})
    if unknown_tables:
        raise ConfigError(f"{source}: unknown table(s) {unknown_tables}")
    train = dict(data.get("train", {}))
    unknown = sorted(set(train) - _TRAIN_FIELDS)
    if unknown:
        raise ConfigError(
            f"{source}: [train] has unknown key(s) {unknown}; known: {sorted(_TRAIN_FIELDS)}"
        )
    if "learners" in train:
        train["learners"] = tuple(train["learners"])
    algo = train.get("algo", "ppo")
    opponents = data.get("opponents", {})
    if not all(isinstance(v, str) for v in opponents.values()):
        raise ConfigError(f"{source}: [opponents] values must be policy spec strings")
    try:
        cfg = TrainConfig(**train, opponents=dict(opponents), hyper=dict(data.get(algo, {})))
    except TypeError as exc:
        raise ConfigError(f"{source}: {exc}") from None
    return check_config(cfg, source)


def read_config_tables(path: str | Path) -> dict[str, Any]:
    """The parsed TOML tables of a config file (ConfigError naming a missing or
    malformed file)."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        why = why_not_a_file(path)
        raise ConfigError(f"{path}: no such config file" + (
            "" if why == "does not exist" else f" ({why})")) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: config file {why_not_a_file(path)} "
                          f"({exc.strerror or exc})") from None


def load_config(path: str | Path) -> TrainConfig:
    """Read a TOML training config (see the module docstring)."""
    return config_from_dict(read_config_tables(path), str(path))


def config_to_toml(cfg: TrainConfig) -> str:
    """The TOML text of ``cfg`` (read back by :func:`load_config` to an equal config)."""
    train = {
        f.name: getattr(cfg, f.name)
        for f in dataclasses.fields(cfg)
        if f.name in _TRAIN_FIELDS and not (f.name == "max_wall_s" and math.isinf(cfg.max_wall_s))
    }
    lines = ["[train]", *(_toml_line(k, v) for k, v in train.items())]
    if cfg.hyper:
        lines += ["", f"[{cfg.algo}]", *(_toml_line(k, v) for k, v in cfg.hyper.items())]
    if cfg.opponents:
        lines += ["", "[opponents]", *(_toml_line(k, v) for k, v in cfg.opponents.items())]
    return "\n".join(lines) + "\n"


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ConfigError(f"cannot write {value!r} ({type(value).__name__}) to TOML")


def _toml_line(key: str, value: Any) -> str:
    return f"{key} = {_toml_value(value)}"
