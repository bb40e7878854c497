"""``f1-marl train CONFIG --engine rllib``: PPO on RLlib's new API stack over the batched
races (:mod:`f1_marl.distributed.rllib_env`), locally or on a cluster (``--address``).

The config is the SB3 trainer's TOML (:mod:`f1_marl.rl.config`: ``[train]``, ``[ppo]``,
``[opponents]``) plus an ``[rllib]`` table:

* ``policies``: ``"shared"`` (one module drives every learner car: parameter sharing,
  as SB3 self-play) or ``"per_car"`` (one module per learner car);
* ``env_runners``: remote env runners (each steps its own ``n_races`` races per call;
  0 samples in the driver).

The ``[ppo]`` keys map onto RLlib's: ``learning_rate`` -> ``lr``, ``n_steps`` -> the
rollout fragment (env steps of one runner's batch of races), ``batch_size`` ->
``minibatch_size``, ``n_epochs`` -> ``num_epochs``, ``gae_lambda`` -> ``lambda_``,
``clip_range`` -> ``clip_param``, ``ent_coef`` -> ``entropy_coeff``, ``vf_coef`` ->
``vf_loss_coeff``, ``max_grad_norm`` -> ``grad_clip``; ``net_arch`` is the hidden layers of
separate policy and value networks (tanh, a state-independent log std, as SB3's
``MlpPolicy``); the KL penalty is off (SB3's PPO has none). ``log_std_init`` and
``target_kl`` have no counterpart and are ignored. Steps are agent steps (one car of
one race for one mesh interval), SB3's ``num_timesteps``. Runners sample complete
episodes (``batch_mode="complete_episodes"``): counted in agent steps, RLlib 2.61 fails
on an agent that takes no step in a sample (a car whose race ended in an earlier
fragment of the episode), so a train batch is at least one episode of ``n_races`` races.

Output folder (:mod:`f1_marl.distributed.rllib_policy`): the policy folder itself, with
``checkpoint/`` (algorithm state and ``state.json``) rewritten after every iteration
that passes ``checkpoint_every`` steps and at the end (also on Ctrl-C), so ``--resume``
continues from the last one.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from f1_marl.distributed.cluster import connected, import_ray
from f1_marl.distributed.rllib_policy import ALGO, MODULES_DIR, SCALE_FILE, RLlibPolicy
from f1_marl.errors import OutputPathError
from f1_marl.fileio import atomic_path, atomic_write_text, folder_lock
from f1_marl.rl.config import (
    ConfigError,
    TrainConfig,
    config_from_dict,
    config_to_toml,
    read_config_tables,
)
from f1_marl.rl.saved import CONFIG_FILE, versions, write_common_files
from f1_marl.rl.vec_eval import evaluate_vec
from f1_marl.scenario import Scenario

Progress = Callable[[str], None]
CHECKPOINT = "checkpoint"  # as f1_marl.rl.train's
STATE_FILE = "state.json"
EVAL_SEED = 10_000
POLICY_MODES = ("shared", "per_car")
SHARED = "shared"
_HYPER = {"learning_rate": "lr", "batch_size": "minibatch_size", "n_epochs": "num_epochs",
          "gamma": "gamma", "gae_lambda": "lambda_", "clip_range": "clip_param",
          "ent_coef": "entropy_coeff", "vf_coef": "vf_loss_coeff", "max_grad_norm": "grad_clip"}


@dataclass(frozen=True)
class RLlibSettings:
    """The ``[rllib]`` table of a config."""

    policies: str = SHARED
    env_runners: int = 1


def load_rllib_config(path: str | Path) -> tuple[TrainConfig, RLlibSettings]:
    """The training config and the ``[rllib]`` settings of a TOML file; errors name the
    file and the field."""
    data = read_config_tables(path)
    table = data.pop("rllib", {})
    unknown = sorted(set(table) - {"policies", "env_runners"})
    if unknown:
        raise ConfigError(f"{path}: [rllib] has unknown key(s) {unknown}; known: "
                          "['env_runners', 'policies']")
    settings = RLlibSettings(**table)
    if settings.policies not in POLICY_MODES:
        raise ConfigError(f"{path}: rllib.policies must be one of {POLICY_MODES}, "
                          f"got {settings.policies!r}")
    runners = settings.env_runners
    if not isinstance(runners, int) or isinstance(runners, bool) or runners < 0:
        raise ConfigError(f"{path}: rllib.env_runners must be an integer >= 0, got {runners!r}")
    cfg = config_from_dict(data, str(path))
    if cfg.algo != "ppo":
        raise ConfigError(f"{path}: train.algo must be 'ppo' for the rllib engine")
    return cfg, settings


def module_ids(learners: tuple[str, ...], mode: str) -> dict[str, str]:
    """Which RL module drives each learner car."""
    return {car: SHARED if mode == SHARED else car for car in learners}


def map_shared(agent_id: str, episode: Any = None, **kwargs: Any) -> str:
    """RLlib policy mapping: every agent to the shared module."""
    return SHARED


def map_per_car(agent_id: str, episode: Any = None, **kwargs: Any) -> str:
    """RLlib policy mapping: agent ``CAR_RACE`` to the module of CAR."""
    from f1_marl.distributed.rllib_env import car_of  # deferred: Ray

    return car_of(agent_id)


def _algo_config(cfg: TrainConfig, settings: RLlibSettings, env_cfg: dict[str, Any],
                 modules: list[str], rows: int):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    from f1_marl.distributed.rllib_env import register  # deferred: Ray

    hyper = cfg.algo_kwargs()
    training = {_HYPER[k]: v for k, v in hyper.items() if k in _HYPER}
    fragment = int(hyper["n_steps"])
    # agent steps, as SB3's batch: every runner's rows for one fragment
    training["train_batch_size_per_learner"] = fragment * rows * max(1, settings.env_runners)
    model = {"fcnet_hiddens": list(hyper["net_arch"]), "fcnet_activation": "tanh",
             "vf_share_layers": False, "free_log_std": True}
    spec = MultiRLModuleSpec(
        rl_module_specs={m: RLModuleSpec(model_config=model) for m in modules})
    mapping = map_shared if settings.policies == SHARED else map_per_car
    return (
        PPOConfig()
        .environment(register(), env_config=env_cfg, disable_env_checking=True)
        .framework("torch")
        .env_runners(num_env_runners=settings.env_runners, num_envs_per_env_runner=1,
                     rollout_fragment_length=fragment, num_cpus_per_env_runner=1,
                     batch_mode="complete_episodes")
        .learners(num_learners=0)
        .training(use_kl_loss=False, kl_coeff=0.0, **training)
        .multi_agent(policies=set(modules), policy_mapping_fn=mapping,
                     policies_to_train=list(modules), count_steps_by="agent_steps")
        .rl_module(rl_module_spec=spec)
        .debugging(seed=cfg.seed, log_level="ERROR")
    )


def _agent_steps(result: dict[str, Any]) -> int:
    runners = result.get("env_runners", {})
    per_module = runners.get("num_module_steps_sampled_lifetime")
    if isinstance(per_module, dict) and per_module:
        return int(sum(per_module.values()))
    return int(runners.get("num_agent_steps_sampled_lifetime", 0) or 0)


def _write_folder(out: Path, algo: Any, cfg: TrainConfig, settings: RLlibSettings,
                  scenario: Scenario, mean: np.ndarray, std: np.ndarray,
                  meta: dict[str, Any]) -> None:
    """The policy folder (see :mod:`f1_marl.distributed.rllib_policy`)."""
    from f1_marl.distributed.rllib_env import CLIP_OBS  # deferred: Ray

    for module in sorted(set(meta["policies"].values())):
        algo.get_module(module).save_to_path(str((out / MODULES_DIR / module).resolve()))
    with atomic_path(out / SCALE_FILE) as tmp:
        np.savez(tmp, mean=mean, std=std, clip_obs=np.float64(CLIP_OBS))
    rllib = (f'\n[rllib]\npolicies = "{settings.policies}"\n'
             f"env_runners = {settings.env_runners}\n")
    write_common_files(out, scenario, config_to_toml(cfg) + rllib, ALGO,
                       {**versions(), "ray": _version("ray")}, meta, default=str)


def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "unknown"


def evaluate_folder(folder: Path, cfg: TrainConfig, scenario: Scenario) -> dict[str, Any]:
    """Deterministic evaluation of a saved RLlib policy folder on ``cfg.eval_races``
    batched races (:func:`f1_marl.rl.vec_eval.evaluate_vec`)."""
    from f1_marl.rl.train import make_vec_env  # deferred: torch, SB3

    env = make_vec_env(cfg, scenario, cfg.eval_races, EVAL_SEED)
    cars = env.learners
    policies = [RLlibPolicy(folder, car) for car in cars]

    def predict(obs: np.ndarray) -> np.ndarray:
        out = np.empty((obs.shape[0], 4))
        for j, policy in enumerate(policies):
            out[j::len(cars)] = policy.predict_batch(obs[j::len(cars)])
        return out

    return evaluate_vec(predict, env, seed=EVAL_SEED)


def train_rllib(
    cfg: TrainConfig,
    settings: RLlibSettings,
    out: str | Path,
    *,
    resume: bool = False,
    address: str | None = None,
    progress: Progress | None = print,
) -> dict[str, Any]:
    """Train PPO with RLlib as ``cfg`` and ``settings`` say into the folder ``out``
    (see the module docstring), on the Ray cluster at ``address`` (None: a local one).
    Ctrl-C saves the checkpoint and the policy. Returns the summary: ``policy`` (the
    folder, for ``rllib:PATH``), ``steps`` (agent steps), ``iterations``, ``wall_s``,
    ``steps_per_s``, ``interrupted``, ``policies`` (car -> module), ``eval``."""
    import_ray()  # a clear error where the 'distributed' extra is missing
    from f1_marl.rl.train import check_resume_config, prepare_run_folder  # deferred: torch, SB3

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"{out}: exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out, "f1-marl train, rllib"):
        if resume:
            check_resume_config(cfg, out)
            _check_resume_settings(settings, out)
        ckpt = prepare_run_folder(out, resume)
        return _train_rllib(cfg, settings, out, ckpt, resume, address, progress)


def _check_resume_settings(settings: RLlibSettings, out: Path) -> None:
    """Refuse a resume whose ``[rllib]`` settings differ from the run's (its
    ``config.toml``), naming each: they change the policies being trained."""
    saved = out / CONFIG_FILE
    if not saved.is_file():
        return  # a checkpoint with no saved config yet (interrupted before the first save)
    _, old = load_rllib_config(saved)
    differ = [f"rllib.{k}: {getattr(old, k)!r} -> {getattr(settings, k)!r}"
              for k in ("policies", "env_runners") if getattr(old, k) != getattr(settings, k)]
    if differ:
        raise ConfigError(f"{out}: --resume with [rllib] settings that change the run "
                          f"({'; '.join(differ)}); use the run's config ({saved}) or --out "
                          "another folder")


def _train_rllib(
    cfg: TrainConfig,
    settings: RLlibSettings,
    out: Path,
    ckpt: Path,
    resume: bool,
    address: str | None,
    progress: Progress | None,
) -> dict[str, Any]:
    """The training of :func:`train_rllib` in its prepared, locked folder ``out``."""
    import torch  # deferred: the heavy optional dependency, only for training

    from f1_marl.distributed.rllib_env import env_config, observation_stats  # deferred: Ray
    from f1_marl.rl.train import train_scenario  # deferred: torch, SB3

    say = progress or (lambda text: None)
    torch.set_num_threads(cfg.torch_threads)
    scenario = train_scenario(cfg)
    learners = tuple(cfg.learners) or tuple(
        c for c in scenario.car_names if c not in cfg.opponents)
    cars = module_ids(learners, settings.policies)
    state = {"steps": 0, "wall_s": 0.0, "iterations": 0}
    if resume:
        state = json.loads((ckpt / STATE_FILE).read_text())
        with np.load(out / SCALE_FILE) as s:
            mean, std = s["mean"], s["std"]
    else:
        mean, std = observation_stats(cfg, scenario, seed=cfg.seed)
    env_cfg = env_config(cfg, scenario, mean, std, cfg.seed + 1000 * state["iterations"])
    modules = sorted(set(cars.values()))
    interrupted = False
    with connected(address):
        algo = _algo_config(cfg, settings, env_cfg, modules, cfg.n_races * len(learners))
        algo = algo.build_algo()
        try:
            if resume:
                algo.restore_from_path(str(ckpt.resolve()))
                say(f"resumed {out} at {state['steps']:,} steps ({state['wall_s']:.0f} s)")
            base_steps, last_ckpt = state["steps"], state["steps"]
            t0 = time.perf_counter() - state["wall_s"]
            try:
                while state["steps"] < cfg.total_steps and state["wall_s"] < cfg.max_wall_s:
                    result = algo.train()
                    state["iterations"] += 1
                    state["steps"] = base_steps + _agent_steps(result)
                    state["wall_s"] = time.perf_counter() - t0
                    ret = result.get("env_runners", {}).get("episode_return_mean", math.nan)
                    say(f"iteration {state['iterations']}: {state['steps']:,} steps, "
                        f"{state['wall_s']:.0f} s, episode return {ret:.3g}")
                    if cfg.checkpoint_every and state["steps"] - last_ckpt >= cfg.checkpoint_every:
                        _checkpoint(algo, ckpt, state)
                        last_ckpt = state["steps"]
            except KeyboardInterrupt:
                interrupted = True
                say("interrupted: saving checkpoint and policy")
            _checkpoint(algo, ckpt, state)
            meta = {"steps": state["steps"], "wall_s": state["wall_s"],
                    "iterations": state["iterations"], "scenario": scenario.name,
                    "learners": list(learners), "opponents": cfg.opponents,
                    "policies": cars, "policy_mode": settings.policies,
                    "action_map": cfg.action_map, "interrupted": interrupted}
            _write_folder(out, algo, cfg, settings, scenario, mean, std, meta)
        finally:
            algo.stop()
    evaluation = evaluate_folder(out, cfg, scenario) if cfg.eval_races else None
    wall = state["wall_s"]
    say(f"saved RLlib policy folder {out} ({state['steps']:,} steps, {wall:.0f} s)")
    return {"engine": "rllib", "out": str(out), "policy": str(out), "steps": state["steps"],
            "iterations": state["iterations"], "wall_s": wall,
            "steps_per_s": state["steps"] / wall if wall > 0 else math.nan,
            "interrupted": interrupted, "policies": cars, "eval": evaluation}


def _checkpoint(algo: Any, ckpt: Path, state: dict[str, Any]) -> None:
    algo.save_to_path(str(ckpt.resolve()))
    atomic_write_text(ckpt / STATE_FILE, json.dumps(state))  # last: the commit
