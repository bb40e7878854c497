"""Hostile RL input of the reliability issue: bad [ppo]/[sac] values, unknown learner
cars, a second run into a finished run's folder, a changed config on --resume, torn
model-folder files, a model on another scenario, CLI flags named (tiny budgets)."""

from __future__ import annotations

import json
import warnings

import pytest

pytest.importorskip("stable_baselines3")

from f1_marl.cli import main  # noqa: E402
from f1_marl.errors import OutputPathError  # noqa: E402
from f1_marl.rl.config import ConfigError, TrainConfig, config_to_toml, load_config  # noqa: E402
from f1_marl.rl.saved import META_FILE, MODEL_FILE, ModelFolderError, read_meta  # noqa: E402
from f1_marl.rl.train import CHECKPOINT, STATE_FILE, train  # noqa: E402

TINY = {"n_steps": 32, "batch_size": 64, "n_epochs": 1, "net_arch": [8, 8]}


def _cfg(**changes) -> TrainConfig:
    base = dict(mesh_n=40, n_races=2, total_steps=64, eval_every=0, eval_races=2,
                checkpoint_every=0, hyper=TINY)
    return TrainConfig(**{**base, **changes})


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rel") / "run"
    train(_cfg(), out, progress=None)
    return out


@pytest.mark.parametrize(
    "table, key, value",
    [
        ("ppo", "learning_rate", '"fast"'), ("ppo", "learning_rate", "-1e-3"),
        ("ppo", "n_steps", "0"), ("ppo", "n_steps", "1.5"), ("ppo", "batch_size", "1"),
        ("ppo", "n_epochs", "true"), ("ppo", "gamma", "1.5"), ("ppo", "gae_lambda", "-0.1"),
        ("ppo", "clip_range", "0"), ("ppo", "ent_coef", "-1"), ("ppo", "net_arch", "[]"),
        ("ppo", "net_arch", "[32, 0]"), ("ppo", "net_arch", '"big"'),
        ("ppo", "log_std_init", "nan"), ("ppo", "normalize_advantage", "1"),
        ("ppo", "max_grad_norm", "inf"),
        ("sac", "buffer_size", "0"), ("sac", "tau", "2"), ("sac", "ent_coef", '"often"'),
        ("sac", "learning_starts", "-5"), ("sac", "train_freq", "0"),
    ],
)
def test_bad_algorithm_values_are_a_config_error_naming_table_and_field(
    tmp_path, table, key, value
):
    head = '[train]\nalgo = "sac"\nsingle_car = "A"\n' if table == "sac" else "[train]\n"
    path = tmp_path / "bad.toml"
    path.write_text(f"{head}[{table}]\n{key} = {value}\n")
    with pytest.raises(ConfigError, match=rf"bad.toml: \[{table}\] {key} = "):
        load_config(path)


def test_cli_train_with_a_bad_ppo_value_exits_1_without_a_traceback(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text('[ppo]\nlearning_rate = "fast"\n')
    assert main(["train", str(path), "--out", str(tmp_path / "o"), "--json", "--quiet"]) == 1
    captured = capsys.readouterr()
    assert "[ppo] learning_rate = 'fast'" in captured.err and "Traceback" not in captured.err
    assert json.loads(captured.out.strip().splitlines()[-1])["status"] == "error"


@pytest.mark.parametrize("learners, opponents, bad", [
    (("Z",), {}, "'Z'"), (("B",), {"Q": "nash"}, "'Q'"), (("A",), {}, "['B']"),
])
def test_unknown_or_missing_learner_cars_are_refused(tmp_path, learners, opponents, bad):
    cfg = _cfg(learners=learners, opponents=opponents)
    with pytest.raises(ConfigError, match=r"train\.(learners|opponents)") as info:
        train(cfg, tmp_path / "run", progress=None)
    assert bad in str(info.value) and "'A', 'B'" in str(info.value) or "driver" in str(info.value)
    assert not (tmp_path / "run" / MODEL_FILE).exists()


def test_a_finished_run_is_never_overwritten(run, capsys):
    before = (run / MODEL_FILE).read_bytes()
    with pytest.raises(OutputPathError, match=r"holds a training run.*--resume.*--force"):
        train(_cfg(), run, progress=None)
    config = run.parent / "c.toml"
    config.write_text(config_to_toml(_cfg()))
    assert main(["train", str(config), "--out", str(run), "--quiet", "--json"]) == 1
    err = capsys.readouterr().err
    assert str(run) in err and "--resume" in err and "Traceback" not in err
    assert (run / MODEL_FILE).read_bytes() == before


def test_force_clears_the_old_run_first(tmp_path):
    out = tmp_path / "run"
    train(_cfg(), out, progress=None)
    (out / "notes.txt").write_text("mine")  # not a run file: kept
    summary = train(_cfg(total_steps=32, hyper={**TINY, "net_arch": [4]}), out, force=True,
                    progress=None)
    assert summary["steps"] >= 32 and read_meta(out)["steps"] == summary["steps"]
    assert (out / "notes.txt").read_text() == "mine"
    assert "net_arch = [4]" in (out / "config.toml").read_text()
    with pytest.raises(OutputPathError, match="not both"):
        train(_cfg(), out, resume=True, force=True, progress=None)


def test_resume_refuses_a_config_that_changes_the_run(run):
    with pytest.raises(ConfigError, match=r"net_arch: \[8, 8\] -> \[64, 64\]"):
        train(_cfg(hyper={**TINY, "net_arch": [64, 64]}), run, resume=True, progress=None)
    with pytest.raises(ConfigError, match=r"train.n_races: 2 -> 3"):
        train(_cfg(n_races=3), run, resume=True, progress=None)
    assert "net_arch = [8, 8]" in (run / "config.toml").read_text()
    # the budget may change; a resume with no steps left saves the run as it is
    steps = read_meta(run)["steps"]
    assert train(_cfg(total_steps=steps), run, resume=True, progress=None)["steps"] == steps
    summary = train(_cfg(total_steps=steps + 64), run, resume=True, progress=None)
    assert summary["steps"] >= steps + 64


def test_two_trainings_into_one_folder_the_second_is_refused(tmp_path):
    from f1_marl.fileio import folder_lock

    out = tmp_path / "run"
    out.mkdir()
    with folder_lock(out, "another training"):
        with pytest.raises(OutputPathError, match=r"in use by another f1-marl run \(pid"):
            train(_cfg(), out, progress=None)


def test_torn_model_folder_files_are_named(run, tmp_path):
    import shutil
    import zipfile

    from f1_marl.rl.saved import LearnedPolicy

    bad = tmp_path / "torn"
    shutil.copytree(run, bad)
    (bad / META_FILE).write_text('{"algo": "ppo", "ste')
    with pytest.raises(ModelFolderError, match=rf"{bad / META_FILE}: not valid JSON"):
        LearnedPolicy(bad)
    shutil.copy(run / META_FILE, bad / META_FILE)
    with zipfile.ZipFile(run / MODEL_FILE) as src, zipfile.ZipFile(bad / MODEL_FILE, "w") as dst:
        for item in src.namelist():
            if item != "policy.pth":
                dst.writestr(item, src.read(item))
    with pytest.raises(ModelFolderError, match=r"model.zip: not a complete .*policy.pth"):
        LearnedPolicy(bad)
    (bad / CHECKPOINT / STATE_FILE).write_text("{")
    shutil.copy(run / MODEL_FILE, bad / MODEL_FILE)
    with pytest.raises(ModelFolderError, match=rf"{bad / CHECKPOINT / STATE_FILE}: not valid"):
        train(_cfg(total_steps=128), bad, resume=True, progress=None)


def test_a_model_on_another_scenario(run, tmp_path, capsys):
    from f1_marl.drivers.specs import PolicySpecError, resolve
    from f1_marl.scenario import load_scenario

    base = load_scenario("default", mesh_n=40)
    three = base.replace(cars=(*base.cars, base.car("B").__class__(
        name="C", params=base.car("B").params, t_init=1.0)))
    with pytest.raises(PolicySpecError, match=r"trained for 2 car\(s\).*has 3"):
        resolve(f"ppo:{run}", "A", three)
    with pytest.warns(UserWarning, match=r"trained on track 'compact', it now drives on 'oval'"):
        resolve(f"ppo:{run}", "A", load_scenario("default", track="oval", mesh_n=40))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        resolve(f"ppo:{run}", "A", base)  # its own track: no warning


@pytest.mark.parametrize("argv, flag", [
    (["--steps", "-5"], "--steps"), (["--seeds", "0"], "--seeds"),
    (["--races", "0"], "--races"),
])
def test_exploit_flags_are_checked_by_name(argv, flag, capsys):
    with pytest.raises(SystemExit) as info:
        main(["exploit", "--car", "B", "--policy", "A=nash", "--policy", "B=nash",
              "--method", "rl", *argv])
    assert info.value.code == 2 and f"argument {flag}:" in capsys.readouterr().err


@pytest.mark.parametrize("flag", ["--steps", "--seeds", "--races", "--out"])
def test_rl_only_exploit_flags_are_refused_with_method_nlp(flag, capsys):
    with pytest.raises(SystemExit) as info:
        main(["exploit", "--car", "B", "--policy", "A=nash", "--policy", "B=nash", flag, "3"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and f"argument {flag}: only for --method rl" in err


@pytest.mark.parametrize("argv, flag", [
    (["--steps", "0"], "--steps"), (["--steps", "-5"], "--steps"),
    (["--max-wall-s", "0"], "--max-wall-s"), (["--seed", "-1"], "--seed"),
])
def test_train_flags_are_checked_by_name(tmp_path, argv, flag, capsys):
    with pytest.raises(SystemExit) as info:
        main(["train", "x.toml", "--out", str(tmp_path), *argv])
    assert info.value.code == 2 and f"argument {flag}:" in capsys.readouterr().err


def test_exploit_library_refuses_no_seeds_and_bad_steps():
    from f1_marl.rl.exploit import approximate_exploitability
    from f1_marl.scenario import load_scenario

    scenario = load_scenario("default", mesh_n=40)
    specs = {"A": "nash", "B": "nash"}
    with pytest.raises(ValueError, match="seeds: at least one"):
        approximate_exploitability({}, "B", scenario, specs=specs, seeds=())
    with pytest.raises(ValueError, match="steps: .*>= 1, got -5"):
        approximate_exploitability({}, "B", scenario, specs=specs, steps=-5)


def test_force_is_for_sb3_only(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text(config_to_toml(_cfg()))
    assert main(["train", str(config), "--out", str(tmp_path / "o"), "--engine", "rllib",
                 "--force"]) == 1
    assert "--force: only for --engine sb3" in capsys.readouterr().err


def test_rllib_resume_refuses_changed_rllib_settings(tmp_path):
    """The RLlib engine's --resume compares the [rllib] table with the run's config.toml
    (issue 21, as the SB3 engine does for its fields); no Ray needed to check it."""
    import shutil
    from pathlib import Path

    from f1_marl.distributed.rllib_train import (
        RLlibSettings,
        _check_resume_settings,
        load_rllib_config,
    )

    smoke = Path(__file__).resolve().parents[1] / "baselines" / "configs" / "rllib-smoke.toml"
    shutil.copy(smoke, tmp_path / "config.toml")
    _, saved = load_rllib_config(smoke)
    _check_resume_settings(saved, tmp_path)  # the run's own settings: resumed
    changed = RLlibSettings(policies="per_car" if saved.policies == "shared" else "shared",
                            env_runners=saved.env_runners + 1)
    with pytest.raises(ConfigError, match=r"rllib\.policies: .* -> .*rllib\.env_runners"):
        _check_resume_settings(changed, tmp_path)
    _check_resume_settings(changed, tmp_path / "empty")  # nothing saved yet: nothing to compare
