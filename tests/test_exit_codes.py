"""Exit codes of the long commands that the other test modules do not cover: Ctrl-C
during `f1-marl train` saves the run and exits 130; a replay that does not reproduce
its solution exits 2."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time

import pytest

from f1_marl.cli import main
from f1_marl.games.single import solve_single
from f1_marl.scenario import load_scenario


def test_replay_that_does_not_reproduce_its_solution_exits_2(tmp_path, capsys):
    solution = solve_single(load_scenario(track="oval", mesh_n=40), "A")
    good = solution.save(tmp_path / "good.npz")
    assert main(["replay", str(good), "--json"]) == 0
    # the same trajectory for a car 3 m wider: its racing line is now beyond the limits
    wide = solution.scenario.with_car("A", w_car=solution.cars["A"].params.w_car + 3.0)
    bad = dataclasses.replace(solution, scenario=wide).save(tmp_path / "wide.npz")
    capsys.readouterr()
    assert main(["replay", str(bad), "--json"]) == 2
    assert '"consistent": false' in capsys.readouterr().out


def _cli(args: list[str], tmp_path, sigint) -> subprocess.Popen:
    """``f1-marl ARGS`` in a child process (text pipes, unbuffered, its own cache in
    ``tmp_path``) whose SIGINT disposition is ``sigint``."""
    return subprocess.Popen(
        [sys.executable, "-m", "f1_marl.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1", "F1_MARL_CACHE": str(tmp_path / "cache")},
        preexec_fn=lambda: signal.signal(signal.SIGINT, sigint),
    )


def test_ctrl_c_during_training_saves_the_run_and_exits_130(tmp_path):
    pytest.importorskip("stable_baselines3")
    from f1_marl.rl.config import TrainConfig, config_to_toml
    from f1_marl.rl.saved import read_meta

    tiny = {"n_steps": 32, "batch_size": 128, "n_epochs": 1, "net_arch": [16, 16]}
    config = tmp_path / "long.toml"
    cfg = TrainConfig(mesh_n=60, n_races=4, total_steps=10**8, eval_every=0,
                      checkpoint_every=10**7, hyper=tiny)
    config.write_text(config_to_toml(cfg))
    out = tmp_path / "run"
    # a run started in the background (`cmd &`) inherits SIGINT ignored: undo that
    child = _cli(["train", str(config), "--out", str(out), "--json"], tmp_path, signal.SIG_DFL)
    deadline = time.monotonic() + 120
    while not (out / "log").exists() and time.monotonic() < deadline:  # training started
        time.sleep(0.2)
    time.sleep(2.0)
    child.send_signal(signal.SIGINT)
    stdout, stderr = child.communicate(timeout=120)
    assert child.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr and "--resume" in stderr
    assert '"interrupted": true' in stdout.splitlines()[-1]
    assert read_meta(out)["interrupted"] is True  # the model folder was saved


def _spawned_workers(parent: int) -> list[int]:
    """PIDs of the multiprocessing workers spawned by process ``parent`` (Linux /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmdline = f.read()
        except OSError:
            continue
        if ppid == parent and b"spawn_main" in cmdline:
            out.append(int(entry))
    return out


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs Linux /proc")
def test_ctrl_c_reaching_only_the_workers_of_a_parallel_sweep_exits_130(tmp_path):
    """A sweep started in the background ignores SIGINT; a Ctrl-C that reaches its
    worker processes stops them, and the sweep then stops as interrupted (exit 130, the
    rerun hint), not with a traceback."""
    from f1_marl._paths import data_dir

    spec = data_dir("envs") / "studies" / "smoke.toml"
    child = _cli(["sweep", str(spec), "--out", str(tmp_path / "s"), "--jobs", "2"], tmp_path,
                 signal.SIG_IGN)
    deadline = time.monotonic() + 120
    workers: list[int] = []
    while len(workers) < 2 and time.monotonic() < deadline and child.poll() is None:
        time.sleep(0.2)
        workers = _spawned_workers(child.pid)
    assert len(workers) == 2, child.communicate(timeout=60)
    # A worker ignores SIGINT as its parent does until it runs a case (the case's
    # interrupt watch takes it), so the Ctrl-C is repeated until the sweep ends.
    deadline = time.monotonic() + 120
    while child.poll() is None and time.monotonic() < deadline:
        for pid in _spawned_workers(child.pid):
            try:
                os.kill(pid, signal.SIGINT)
            except ProcessLookupError:
                pass
        time.sleep(0.3)
    stdout, stderr = child.communicate(timeout=120)
    assert child.returncode == 130, (stdout, stderr)
    assert "Traceback" not in stderr and "interrupted" in stderr
