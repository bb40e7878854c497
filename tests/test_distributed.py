"""Scale-out on Ray (the ``distributed`` extra): sweeps as Ray tasks on a simulated
multi-node cluster (``ray.cluster_utils.Cluster``: a head without CPUs and two worker
nodes of one CPU each), and RLlib training whose saved policy the project's harness
evaluates. The cluster tests are skipped where Ray is not installed (there, the commands
must say how to install it); Ray's files go to private folders (``RAY_TMPDIR``, a
temporary ``HOME``)."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from f1_marl.sweep import finished_records, load_sweep

pytestmark = pytest.mark.distributed

ROOT = Path(__file__).resolve().parents[1]


def test_import_f1_marl_does_not_import_ray():
    code = (
        "import sys, f1_marl, f1_marl.cli, f1_marl.sweep, f1_marl.distributed, "
        "f1_marl.distributed.cluster, f1_marl.distributed.sweep, f1_marl.drivers.specs\n"
        "bad = sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.'))\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


@pytest.mark.skipif(importlib.util.find_spec("ray") is not None, reason="Ray is installed")
def test_without_ray_the_commands_say_how_to_install_it(tmp_path, capsys):
    from f1_marl.cli import main

    sweep = ROOT / "envs/studies/smoke.toml"
    for argv in (
        ["sweep", str(sweep), "--engine", "ray", "--out", str(tmp_path / "out")],
        ["train", str(ROOT / "baselines/configs/rllib-smoke.toml"), "--engine", "rllib",
         "--out", str(tmp_path / "run")],
    ):
        assert main(argv) == 1
        assert "distributed" in capsys.readouterr().err


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """Head (0 CPUs) and two worker nodes of 1 CPU, with private Ray folders."""
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    home = tmp_path_factory.mktemp("home")
    # short path: Ray's unix sockets live under RAY_TMPDIR (107-byte limit)
    tmp = Path(f"/tmp/f1r{os.getpid()}")
    tmp.mkdir(exist_ok=True)
    saved = {k: os.environ.get(k) for k in ("HOME", "RAY_TMPDIR")}
    os.environ.update(HOME=str(home), RAY_TMPDIR=str(tmp))
    c = Cluster(initialize_head=True, head_node_args={"num_cpus": 0, "include_dashboard": False})
    for _ in range(2):
        c.add_node(num_cpus=1)
    c.wait_for_nodes()
    ray.init(address=c.address, logging_level="WARNING")
    try:
        yield c
    finally:
        ray.shutdown()
        c.shutdown()
        shutil.rmtree(tmp, ignore_errors=True)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _sweep_file(tmp_path: Path, mesh_n: int = 20) -> Path:
    """Six single-car cases (two cars x three battery targets) on the compact track."""
    path = tmp_path / "six.toml"
    path.write_text(textwrap.dedent(f"""
        [sweep]
        name = "six"
        scenario = "default"
        game = "single"
        [base]
        mesh_n = {mesh_n}
        [grid]
        car = ["A", "B"]
        "A.dE_b_target" = [0.0, -2.0e5, -4.0e5]
        """))
    return path


def _check_each_once(out: Path, spec) -> list[dict]:
    lines = [json.loads(t) for t in (out / "results.jsonl").read_text().splitlines()]
    assert sorted(r["case"] for r in lines) == sorted(c.name for c in spec.cases)
    for r in lines:
        assert r["converged"], r
        assert (out / r["solution"]).is_file()
    assert not list((out / "cases").glob(".*"))  # no temporary file left
    return lines


def test_ray_sweep_completes_on_two_nodes(cluster, tmp_path):
    from f1_marl.distributed.sweep import run_sweep_ray

    spec = load_sweep(_sweep_file(tmp_path))
    summary = run_sweep_ray(spec, tmp_path / "out", progress=None)
    counts = (summary["cases"], summary["done"], summary["failed"], summary["skipped"])
    assert counts == (6, 6, 0, 0)
    assert summary["engine"] == "ray" and summary["cluster_cpus"] == 2
    records = _check_each_once(tmp_path / "out", spec)
    assert len({r["ray_node"] for r in records}) == 2  # both worker nodes ran cases
    # the same files and figures as the local runner
    from f1_marl.sweep import run_sweep

    local = run_sweep(spec, tmp_path / "local", jobs=1, progress=None)
    assert local["done"] == 6
    by_name = finished_records(tmp_path / "local")
    for r in records:
        assert r["fingerprint"] == by_name[r["case"]]["fingerprint"]
        assert r["lap_time_s"] == pytest.approx(by_name[r["case"]]["lap_time_s"], abs=1e-9)


def test_interrupted_ray_sweep_reruns_only_missing_cases(cluster, tmp_path):
    from f1_marl.distributed.sweep import run_sweep_ray

    spec = load_sweep(_sweep_file(tmp_path))
    out = tmp_path / "out"
    seen: list[str] = []

    def stop_after_two(text: str) -> None:
        if text.startswith("case "):
            seen.append(text)
            if len(seen) == 2:
                raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep_ray(spec, out, progress=stop_after_two)
    first = set(finished_records(out))
    assert len(first) == 2
    summary = run_sweep_ray(spec, out, progress=None)
    assert (summary["done"], summary["skipped"], summary["failed"]) == (4, 2, 0)
    _check_each_once(out, spec)


def test_ray_sweep_survives_a_removed_worker_node(cluster, tmp_path):
    from f1_marl.distributed.sweep import run_sweep_ray

    c = cluster
    c.add_node(num_cpus=1)  # three workers; one busy one is removed during the sweep
    c.wait_for_nodes()
    spec = load_sweep(_sweep_file(tmp_path, mesh_n=160))
    out = tmp_path / "out"
    removed: list[str] = []

    def remove_a_busy_node(text: str) -> None:
        if text.startswith("case ") and not removed:
            finisher = next(iter(finished_records(out).values()))["ray_node"]
            victim = next(n for n in c.worker_nodes if n.node_id != finisher)
            removed.append(victim.node_id)
            c.remove_node(victim)

    summary = run_sweep_ray(spec, out, progress=remove_a_busy_node)
    assert removed and removed[0] not in {n.node_id for n in c.worker_nodes}
    assert (summary["done"], summary["failed"]) == (6, 0)
    records = _check_each_once(out, spec)
    # a case is recorded from the removed node only if it was done before the removal
    # (its result already on the driver); a case it was still running ran elsewhere
    late = [r for r in records if r["ray_node"] == removed[0]]
    assert len(late) <= 1, late


def test_cli_sweep_engine_ray(cluster, tmp_path):
    from f1_marl.cli import main

    spec = _sweep_file(tmp_path)
    out = tmp_path / "out"
    rc = main(["sweep", str(spec), "--engine", "ray", "--out", str(out), "--quiet", "--json"])
    assert rc == 0
    assert len(finished_records(out)) == 6


def _rllib_config(tmp_path: Path, policies: str) -> Path:
    path = tmp_path / f"rllib-{policies}.toml"
    path.write_text(textwrap.dedent(f"""
        [train]
        algo = "ppo"
        scenario = "default"
        mesh_n = 20
        n_races = 4
        total_steps = 1
        eval_races = 2
        checkpoint_every = 0
        [ppo]
        n_steps = 20
        batch_size = 80
        n_epochs = 1
        net_arch = [16, 16]
        [rllib]
        policies = "{policies}"
        env_runners = 1
        """))
    return path


def _last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_rllib_shared_policy_trains_and_evaluates(cluster, tmp_path, capsys):
    from f1_marl.cli import main

    out = tmp_path / "shared"
    cfg = _rllib_config(tmp_path, "shared")
    assert main(["train", str(cfg), "--engine", "rllib", "--out", str(out), "--quiet",
                 "--json"]) == 0
    summary = _last_json(capsys)
    assert summary["iterations"] == 1 and summary["steps"] >= 20 * 8
    assert summary["policies"] == {"A": "shared", "B": "shared"}
    policy = summary["policy"]
    rc = main(["evaluate", "--policy", f"A=rllib:{policy}", "--policy", f"B=rllib:{policy}",
               "--scenario", policy, "--episodes", "1", "--no-reference", "--quiet", "--json"])
    assert rc == 0
    result = _last_json(capsys)
    assert result["episodes"] == 1 and set(result["cars"]) == {"A", "B"}


def test_rllib_per_car_policies_resume_and_reload(cluster, tmp_path, capsys):
    import numpy as np

    from f1_marl.distributed.rllib_policy import RLlibPolicy
    from f1_marl.distributed.rllib_train import load_rllib_config, train_rllib

    cfg, settings = load_rllib_config(_rllib_config(tmp_path, "per_car"))
    out = tmp_path / "per_car"
    first = train_rllib(cfg, settings, out, progress=None)
    assert first["policies"] == {"A": "A", "B": "B"}
    a, b = RLlibPolicy(out, "A"), RLlibPolicy(out, "B")
    obs = np.zeros((3, a._mean.size))
    assert a.predict_batch(obs).shape == (3, 4)
    assert not np.allclose(a.predict_batch(obs + a._mean), b.predict_batch(obs + a._mean))
    again = train_rllib(cfg.replace(total_steps=first["steps"] + 1), settings, out,
                        resume=True, progress=None)
    assert again["iterations"] == 2 and again["steps"] > first["steps"]


def test_rllib_learner_against_a_fixed_replay(cluster, tmp_path):
    from f1_marl.distributed.rllib_train import load_rllib_config, train_rllib

    cfg, settings = load_rllib_config(_rllib_config(tmp_path, "shared"))
    cfg = cfg.replace(opponents={"A": "single"}, learners=("B",))
    summary = train_rllib(cfg, settings, tmp_path / "vs", progress=None)
    assert summary["policies"] == {"B": "shared"}  # A is driven inside the env
    assert set(summary["eval"]["cars"]) == {"B"}


def test_rllib_config_errors_name_file_and_field(tmp_path):
    from f1_marl.distributed.rllib_train import load_rllib_config
    from f1_marl.rl.config import ConfigError

    path = _rllib_config(tmp_path, "everyone")
    with pytest.raises(ConfigError, match=r"rllib-everyone.toml: rllib.policies"):
        load_rllib_config(path)
    path.write_text(path.read_text().replace('policies = "everyone"', "workers = 2"))
    with pytest.raises(ConfigError, match=r"\[rllib\] has unknown key"):
        load_rllib_config(path)


def test_rllib_spec_names_a_missing_or_foreign_folder(tmp_path):
    from f1_marl.drivers.specs import PolicySpecError, resolve
    from f1_marl.rl.saved import ModelFolderError
    from f1_marl.scenario import load_scenario

    scenario = load_scenario("default")
    with pytest.raises(PolicySpecError, match="no model folder"):
        resolve(f"rllib:{tmp_path / 'nope'}", "A", scenario)
    with pytest.raises(ModelFolderError, match="not an RLlib model folder"):
        resolve(f"rllib:{tmp_path}", "A", scenario)
