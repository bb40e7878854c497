"""Training runs: PPO with parameter sharing on :class:`F1VecEnv` (self-play, or the
learner's cars against fixed drivers inside the VecEnv) and SAC for one car alone.

A run writes into its output folder: ``checkpoint/`` (model, VecNormalize, progress
state; every ``checkpoint_every`` steps, at the end and on Ctrl-C), ``eval.csv`` (one
row per deterministic evaluation: steps, wall time, clean-finish rate, the lead car's
race time, per car finish rate and race time), ``progress.csv`` (SB3's training log;
TensorBoard files too when ``tensorboard`` is installed), ``learning_curve.png`` and,
at the end, the model folder itself (:mod:`f1_marl.rl.saved`). With evaluations on,
``best/`` is a model folder of the same form holding the model of the best evaluation
so far (every learner's finish rate first, then the learners' summed race time): PPO's
later updates may make a policy worse, and the best evaluated one is the one worth
keeping. ``resume=True``
continues from ``checkpoint/``: same model, optimizer, normalization statistics, step
count and wall-time budget.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import io
import json
import math
import shutil
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor, VecNormalize

from f1_marl.drivers.specs import batched_drivers
from f1_marl.env.vec_env import F1VecEnv
from f1_marl.errors import OutputPathError
from f1_marl.fileio import atomic_path, atomic_write_text, folder_lock
from f1_marl.rl.actions import (
    LINE_LOOKAHEAD_M,
    LineLaw,
    MappedActions,
    action_map,
    env_action_mode,
    to_env_actions,
)
from f1_marl.rl.config import ConfigError, TrainConfig, config_to_toml, load_config
from f1_marl.rl.curves import plot_learning_curve
from f1_marl.rl.plan_map import save_plans
from f1_marl.rl.saved import (
    CONFIG_FILE,
    META_FILE,
    MODEL_FILE,
    NORM_FILE,
    SCENARIO_FILE,
    VECNORM_FILE,
    ModelFolderError,
    load_model,
    read_json,
    save_folder,
)
from f1_marl.rl.vec_eval import evaluate_vec
from f1_marl.scenario import Scenario, load_scenario

Progress = Callable[[str], None]
CHECKPOINT = "checkpoint"
BEST = "best"  # the model folder of the best evaluation
STATE_FILE = "state.json"
EVAL_SEED = 10_000  # evaluation races are drawn from their own seed, never a training one


def train_scenario(cfg: TrainConfig) -> Scenario:
    """The scenario of the run (only ``single_car`` kept for SAC)."""
    scenario = load_scenario(cfg.scenario, **({"mesh_n": cfg.mesh_n} if cfg.mesh_n else {}))
    if cfg.single_car:
        scenario = scenario.replace(cars=(scenario.car(cfg.single_car),))
    return scenario


def make_vec_env(
    cfg: TrainConfig, scenario: Scenario, n_races: int, seed: int, **kwargs: Any
) -> F1VecEnv:
    """The batched env of the run: every car a learner row, or, with opponents, only
    the learner's cars as rows (the others driven inside the env)."""
    kwargs.setdefault("learner_mode", env_action_mode(cfg.action_map))
    if cfg.opponents:
        drivers = batched_drivers(cfg.opponents, scenario)
        return F1VecEnv(scenario, n_races, seed=seed, opponents=drivers, **kwargs)
    return F1VecEnv(scenario, n_races, seed=seed, **kwargs)


def line_law(cfg: TrainConfig, scenario: Scenario, env: F1VecEnv) -> LineLaw | None:
    """The ``"line"`` or ``"racing"`` action map's law for the learner rows of ``env``
    (None for the other maps)."""
    if not action_map(cfg.action_map).law:
        return None
    return LineLaw.for_scenario(scenario, env.learners, mapping=cfg.action_map)


def _map_settings(mapping: str) -> dict[str, Any]:
    """The action map's constants for meta.json (under its name; none if it has none)."""
    entry = action_map(mapping)
    return {entry.name: entry.settings()} if entry.settings is not None else {}


class TimedVecEnv(VecEnvWrapper):
    """Counts the wall time spent inside the simulator's VecEnv (reset and step)."""

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self.sim_s = 0.0

    def reset(self) -> np.ndarray:
        t0 = time.perf_counter()
        out = self.venv.reset()
        self.sim_s += time.perf_counter() - t0
        return out

    def step_wait(self):
        t0 = time.perf_counter()
        out = self.venv.step_wait()
        self.sim_s += time.perf_counter() - t0
        return out


#: config fields a resumed run may change: its budget (and the torch threads)
BUDGET_FIELDS = ("total_steps", "max_wall_s", "torch_threads")
#: what a run writes into its folder (``force`` clears exactly these, nothing else)
RUN_FILES = (CHECKPOINT, BEST, "eval.csv", "learning_curve.png", MODEL_FILE, VECNORM_FILE,
             NORM_FILE, SCENARIO_FILE, CONFIG_FILE, META_FILE)


def _run_held(out: Path) -> list[str]:
    """What of a training run ``out`` holds (a checkpoint, a saved model)."""
    held = [f"{CHECKPOINT}/{STATE_FILE}"] if (out / CHECKPOINT / STATE_FILE).is_file() else []
    return held + [name for name in (MODEL_FILE, META_FILE) if (out / name).exists()]


def prepare_run_folder(out: Path, resume: bool, force: bool = False) -> Path:
    """Create the run folder ``out``; returns its checkpoint folder. Refused: ``out`` a
    file; ``resume`` without a checkpoint to resume; a folder holding a run (its
    checkpoint or model) without ``resume`` (a finished run is never overwritten) -
    unless ``force``, which first removes the run's files (:data:`RUN_FILES`, logs)."""
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"{out}: exists and is not a folder")
    if resume and force:
        raise OutputPathError(f"{out}: --resume continues the run there, --force clears it: "
                              "not both")
    ckpt = out / CHECKPOINT
    if resume and not (ckpt / STATE_FILE).is_file():
        raise ModelFolderError(f"{out}: nothing to resume (no {CHECKPOINT}/{STATE_FILE})")
    held = _run_held(out) if out.is_dir() else []
    if held and not resume:
        if not force:
            raise OutputPathError(
                f"{out}: holds a training run ({', '.join(held)}); pass --resume to continue "
                "it, --force to clear it and start again, or --out another folder"
            )
        clear_run(out)
    out.mkdir(parents=True, exist_ok=True)
    return ckpt


def clear_run(out: Path) -> None:
    """Remove the files of a training run from ``out`` (:data:`RUN_FILES` and the logs
    ``log``, ``log_*``); other files in the folder are left alone."""
    for entry in [*(out / name for name in RUN_FILES), *out.glob("log"), *out.glob("log_*")]:
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        elif entry.exists() or entry.is_symlink():
            entry.unlink()


def check_resume_config(cfg: TrainConfig, out: Path) -> None:
    """Refuse (ConfigError naming each field, the run's value and the new one) a resume
    whose config changes the model or the run: anything but :data:`BUDGET_FIELDS`."""
    saved = out / CHECKPOINT / CONFIG_FILE
    if not saved.is_file():
        saved = out / CONFIG_FILE
    if not saved.is_file():
        return  # a checkpoint written before configs were kept with it
    old = load_config(saved)
    differ = []
    for f in dataclasses.fields(TrainConfig):
        if f.name in BUDGET_FIELDS or f.name == "hyper":
            continue
        a, b = getattr(old, f.name), getattr(cfg, f.name)
        if a != b:
            differ.append(f"train.{f.name}: {a!r} -> {b!r}")
    old_kw, new_kw = old.algo_kwargs(), cfg.algo_kwargs()
    for key in sorted(set(old_kw) | set(new_kw)):
        if old_kw.get(key) != new_kw.get(key):
            differ.append(f"[{cfg.algo}] {key}: {old_kw.get(key)!r} -> {new_kw.get(key)!r}")
    if differ:
        raise ConfigError(
            f"{out}: --resume with a config that changes the run ({'; '.join(differ)}); "
            f"only {', '.join(BUDGET_FIELDS)} may change (the run's config: {saved}); "
            "use the run's config, or --out another folder"
        )


def check_cars(cfg: TrainConfig, scenario: Scenario) -> None:
    """Refuse learner or opponent cars the scenario does not have (ConfigError naming
    the field, the value and the scenario's cars)."""
    cars = list(scenario.car_names)
    for name, given in (("learners", list(cfg.learners)), ("opponents", list(cfg.opponents))):
        unknown = [c for c in given if c not in cars]
        if unknown:
            raise ConfigError(
                f"train.{name} = {given!r}: no car {', '.join(map(repr, unknown))} in the "
                f"scenario {scenario.name!r}; its cars: {cars}"
            )
    if cfg.learners and set(cfg.learners) | set(cfg.opponents) != set(cars):
        rest = sorted(set(cars) - set(cfg.learners) - set(cfg.opponents))
        raise ConfigError(
            f"train.learners = {list(cfg.learners)!r}: car(s) {rest} of the scenario "
            f"{scenario.name!r} would have no driver; list them in train.learners or give "
            "them an [opponents] spec"
        )


def train(
    cfg: TrainConfig,
    out: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    progress: Progress | None = print,
    progress_every_s: float = 15.0,
    scenario: Scenario | None = None,
) -> dict[str, Any]:
    """Train as ``cfg`` says into the folder ``out`` (see the module docstring); Ctrl-C
    stops cleanly (checkpoint and model folder saved). A folder holding a run is
    refused unless ``resume`` (whose config may change only :data:`BUDGET_FIELDS`) or
    ``force`` (the old run cleared first); one run per folder at a time (its lock).
    ``scenario`` replaces the config's (e.g. one built in memory; it is saved with the
    model). Returns a summary: ``out``, ``steps``, ``wall_s``, ``steps_per_s``,
    ``sim_share`` (of the wall time spent in the simulator's VecEnv), ``interrupted``,
    ``eval`` (the last evaluation)."""
    out = Path(out)
    scenario = scenario or train_scenario(cfg)
    check_cars(cfg, scenario)
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out, f"f1-marl train, {cfg.algo}"):
        if resume and not force:
            check_resume_config(cfg, out)
        ckpt = prepare_run_folder(out, resume, force)
        return _train(cfg, out, ckpt, resume, progress, progress_every_s, scenario)


def _train(
    cfg: TrainConfig,
    out: Path,
    ckpt: Path,
    resume: bool,
    progress: Progress | None,
    progress_every_s: float,
    scenario: Scenario,
) -> dict[str, Any]:
    """The run of :func:`train`, with the folder's lock held."""
    torch.set_num_threads(cfg.torch_threads)
    say = progress or (lambda text: None)
    kwargs = cfg.algo_kwargs()
    state = {"steps": 0, "wall_s": 0.0, "sim_s": 0.0, "segments": 0}
    if resume:
        state = read_json(ckpt / STATE_FILE)
    # a resumed segment draws other starts than the first one
    env_seed = cfg.seed + 1000 * state["segments"]
    timed = TimedVecEnv(make_vec_env(cfg, scenario, cfg.n_races, env_seed))
    line = line_law(cfg, scenario, timed.venv)
    if cfg.action_map == "plan":  # the model folder keeps the plans it is trained on
        save_plans(out, scenario, timed.venv.learners)
    monitored = MappedActions(VecMonitor(timed), cfg.action_map, line)
    if resume:
        venv = VecNormalize.load(str(ckpt / VECNORM_FILE), monitored)
        venv.training = True
        model = load_model(ckpt, cfg.algo, env=venv)
        say(f"resumed {out} at {state['steps']:,} steps ({state['wall_s']:.0f} s trained)")
    else:
        venv = VecNormalize(monitored, gamma=kwargs["gamma"], norm_reward=cfg.algo == "ppo")
        model = _new_model(cfg, venv, kwargs)
    formats = ["csv"] + (["tensorboard"] if importlib.util.find_spec("tensorboard") else [])
    log_dir = out / (f"log_{state['segments']}" if state["segments"] else "log")
    model.set_logger(configure(str(log_dir), formats))
    learners = list(cfg.learners) or list(scenario.car_names)
    run_meta = {
        "scenario": scenario.name,
        "learners": learners,
        "opponents": cfg.opponents,
        "action_map": cfg.action_map,
        **({"line_lookahead_m": LINE_LOOKAHEAD_M} if line is not None else {}),
        **_map_settings(cfg.action_map),
    }
    callback = _RunCallback(cfg, scenario, out, venv, timed, state, say, progress_every_s)
    callback.line, callback.meta, callback.learners = line, run_meta, learners
    callback.init_callback(model)  # a resume with no steps left still checkpoints and saves
    interrupted = False
    previous = _stop_on_sigterm()
    try:
        remaining = max(cfg.total_steps - state["steps"], 0)
        if remaining and state["wall_s"] < cfg.max_wall_s:
            model.learn(remaining, callback=callback, reset_num_timesteps=not resume)
    except KeyboardInterrupt:
        interrupted = True
        say("interrupted: saving checkpoint and model")
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    callback.finish()
    last = callback.last_eval
    if cfg.eval_every and (last is None or last["steps"] != callback.steps):
        last = callback.evaluate()
    callback.checkpoint()
    wall = state["wall_s"]  # the checkpoint's: a resumed run continues from this
    meta = {
        "steps": callback.steps,
        "wall_s": wall,
        **run_meta,
        "eval": last,
        "interrupted": interrupted,
    }
    save_folder(out, model, venv, scenario, cfg, meta)
    _curve(out, say)
    summary = {
        "out": str(out),
        "steps": callback.steps,
        "wall_s": wall,
        "steps_per_s": callback.steps / wall if wall > 0 else math.nan,
        "sim_share": state["sim_s"] / wall if wall > 0 else math.nan,
        "interrupted": interrupted,
        "eval": last,
    }
    say(f"saved model folder {out} ({callback.steps:,} steps, {wall:.0f} s)")
    return summary


def _stop_on_sigterm() -> Any:
    """Make SIGTERM stop training like Ctrl-C (a background job ignores SIGINT); returns
    the previous handler (None off the main thread, where nothing is installed)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def stop(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    return signal.signal(signal.SIGTERM, stop)


def _new_model(cfg: TrainConfig, venv: Any, kwargs: dict[str, Any]) -> Any:
    kwargs = dict(kwargs)
    policy_kwargs = {"net_arch": list(kwargs.pop("net_arch"))}
    if "log_std_init" in kwargs:
        policy_kwargs["log_std_init"] = kwargs.pop("log_std_init")
    cls = PPO if cfg.algo == "ppo" else SAC
    return cls(
        "MlpPolicy", venv, seed=cfg.seed, device="cpu", policy_kwargs=policy_kwargs, **kwargs
    )


class _RunCallback(BaseCallback):
    """Progress line, periodic deterministic evaluation, checkpoints, wall budget."""

    def __init__(
        self,
        cfg: TrainConfig,
        scenario: Scenario,
        out: Path,
        venv: VecNormalize,
        timed: TimedVecEnv,
        state: dict[str, Any],
        say: Progress,
        progress_every_s: float,
    ) -> None:
        super().__init__()
        self.cfg, self.scenario, self.out, self.venv = cfg, scenario, out, venv
        self.timed, self.state, self.say = timed, state, say
        self.progress_every_s = progress_every_s
        self._start = time.perf_counter()
        self._wall0, self._sim0 = state["wall_s"], state["sim_s"]
        self._last_say = self._start
        self._next_eval = _next(state["steps"], cfg.eval_every)
        self._next_ckpt = _next(state["steps"], cfg.checkpoint_every)
        self._eval_env: F1VecEnv | None = None
        self.line: LineLaw | None = None
        self.steps = state["steps"]
        self.last_eval: dict | None = None
        self.best_score = _read_best_score(out / BEST)
        self.meta: dict[str, Any] = {}
        self.learners: list[str] = []

    @property
    def wall_s(self) -> float:
        return self._wall0 + time.perf_counter() - self._start

    def _on_step(self) -> bool:
        self.steps = int(self.num_timesteps)
        now = time.perf_counter()
        if self.cfg.eval_every and self.steps >= self._next_eval:
            self._next_eval = _next(self.steps, self.cfg.eval_every)
            self.evaluate()
        if self.cfg.checkpoint_every and self.steps >= self._next_ckpt:
            self._next_ckpt = _next(self.steps, self.cfg.checkpoint_every)
            self.checkpoint()
        if now - self._last_say >= self.progress_every_s:
            self._last_say = now
            self._report()
        return self.wall_s < self.cfg.max_wall_s

    def _report(self) -> None:
        cfg = self.cfg
        done = self.steps / cfg.total_steps
        rate = (self.steps - self._steps0) / max(time.perf_counter() - self._start, 1e-9)
        ep = self.model.ep_info_buffer
        rew = np.mean([e["r"] for e in ep]) if ep else math.nan
        left = min((cfg.total_steps - self.steps) / max(rate, 1e-9), cfg.max_wall_s - self.wall_s)
        ev = self.last_eval
        ev_text = (
            f", eval clean {ev['clean_rate']:.0%} lead {ev['lead_time_s']:.2f} s" if ev else ""
        )
        bar = "#" * int(20 * done) + "." * (20 - int(20 * done))
        self.say(
            f"[{bar}] {self.steps:,}/{cfg.total_steps:,} steps, {rate:,.0f} steps/s, "
            f"episode return {rew:.1f}{ev_text}, {self.wall_s:.0f} s, about {left:.0f} s left"
        )

    def _on_training_start(self) -> None:
        self._steps0 = int(self.num_timesteps)

    def finish(self) -> None:
        """Book the segment's wall and simulator time into the run state."""
        self.state["sim_s"] = self._sim0 + self.timed.sim_s
        self.state["wall_s"] = self.wall_s
        self.state["steps"] = self.steps

    def evaluate(self) -> dict:
        """Deterministic evaluation on fresh races (own seed); one row of eval.csv."""
        if self._eval_env is None:
            self._eval_env = make_vec_env(
                self.cfg,
                self.scenario,
                self.cfg.eval_races,
                EVAL_SEED,
                max_steps=10 * self.scenario.mesh().n,
            )
        venv, model = self.venv, self.model

        def predict(obs: np.ndarray) -> np.ndarray:
            action, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
            return to_env_actions(action, self.cfg.action_map, obs, self.line)

        result = evaluate_vec(predict, self._eval_env, seed=EVAL_SEED)
        result.update(steps=self.steps, wall_s=self.wall_s)
        self.last_eval = result
        _append_eval(self.out / "eval.csv", result)
        self._keep_if_best(result)
        self.say(
            f"eval at {self.steps:,} steps: clean finishes {result['clean_rate']:.0%}, "
            f"lead car {result['lead_time_s']:.3f} s, "
            + ", ".join(
                f"{c} {r['finish_rate']:.0%} {r['mean_race_time_s']:.2f} s"
                for c, r in result["cars"].items()
            )
        )
        return result

    def _keep_if_best(self, result: dict) -> None:
        """Save the model into ``best/`` when ``result`` beats the best evaluation."""
        score = eval_score(result, self.learners)
        if self.best_score is not None and score <= self.best_score:
            return
        self.best_score = score
        best = self.out / BEST
        best.mkdir(exist_ok=True)
        if self.cfg.action_map == "plan":
            for plan in self.out.glob("plan_*.npz"):
                shutil.copy2(plan, best / plan.name)
        meta = dict(self.meta, steps=self.steps, wall_s=self.wall_s, eval=result)
        meta["best_score"] = list(score)
        save_folder(best, self.model, self.venv, self.scenario, self.cfg, meta)

    def checkpoint(self) -> None:
        """Save model, normalization and run state into ``checkpoint/``."""
        self.finish()
        ckpt = self.out / CHECKPOINT
        ckpt.mkdir(parents=True, exist_ok=True)
        with atomic_path(ckpt / MODEL_FILE) as tmp:
            self.model.save(tmp)
        with atomic_path(ckpt / VECNORM_FILE) as tmp:
            self.venv.save(str(tmp))
        atomic_write_text(ckpt / CONFIG_FILE, config_to_toml(self.cfg))  # resume checks it
        state = dict(self.state, segments=self.state["segments"] + 1)
        atomic_write_text(ckpt / STATE_FILE, json.dumps(state))  # last: the commit


def eval_score(result: dict, learners: list[str]) -> tuple[float, float]:
    """Order of evaluations (larger is better): the learners' lowest finish rate, then
    minus their summed mean race time [s] (a car with no finish counts as infinitely slow)."""
    cars = [result["cars"][c] for c in learners if c in result["cars"]]
    rate = min((c["finish_rate"] for c in cars), default=0.0)
    times = [c["mean_race_time_s"] for c in cars]
    total = sum(times) if times and all(math.isfinite(t) for t in times) else math.inf
    return (float(rate), -float(total))


def _read_best_score(best: Path) -> tuple[float, float] | None:
    """The score of the model kept in ``best/`` (a resumed run keeps beating it)."""
    path = best / META_FILE
    if not path.is_file():
        return None
    score = read_json(path).get("best_score")
    return (float(score[0]), float(score[1])) if score else None


def _next(steps: int, every: int) -> int:
    return (steps // every + 1) * every if every else 1 << 62


def _append_eval(path: Path, result: dict) -> None:
    row = {
        "steps": result["steps"],
        "wall_s": round(result["wall_s"], 2),
        "clean_rate": result["clean_rate"],
        "lead_time_s": result["lead_time_s"],
    }
    for car, r in result["cars"].items():
        row[f"finish_rate_{car}"] = r["finish_rate"]
        row[f"race_time_{car}_s"] = r["mean_race_time_s"]
    old = path.read_text() if path.is_file() else ""
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=list(row))
    if not old:
        writer.writeheader()
    writer.writerow(row)
    atomic_write_text(path, old + text.getvalue())  # never a torn row


def _curve(out: Path, say: Progress) -> None:
    path = out / "eval.csv"
    if not path.is_file():
        return
    try:
        plot_learning_curve(path, out / "learning_curve.png")
    except ImportError as exc:
        say(f"no learning-curve figure ({exc})")
