"""Hostile input of the reliability issue: names that would escape the output folder,
a full disk, a second run into a finished or busy folder, CLI messages naming the
flag (built-in tracks, coarse meshes: seconds)."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from f1_marl.cli import main
from f1_marl.errors import InvalidParameterError, OutputPathError, ScenarioError
from f1_marl.fileio import atomic_write_text, folder_lock, inside, safe_name
from f1_marl.scenario import load_scenario

HOSTILE_NAMES = ["B/../../../escaped", "..", "../x", "a/b", "/abs", ".hidden", "", "a..b",
                 "x" * 200, "tab\tname", "-dash", "new\nline", "a b"]


def _last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_safe_name_refuses_names_that_are_not_one_file_name_part(name):
    with pytest.raises(InvalidParameterError, match="car name"):
        safe_name(name, "car name")


@pytest.mark.parametrize("name", ["A", "B2", "car_1", "gap=-0.5", "B.dE_b_target=-200000"])
def test_safe_name_keeps_ordinary_names(name):
    assert safe_name(name, "car name") == name


def test_inside_refuses_paths_resolving_outside_the_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    assert inside(out, "a.npz") == out / "a.npz"
    for bad in ["../a.npz", "x/../../a.npz", str(tmp_path / "a.npz")]:
        with pytest.raises(OutputPathError, match="outside the output folder"):
            inside(out, bad)
    (out / "link").symlink_to(tmp_path)  # a symlink inside that points out
    with pytest.raises(OutputPathError, match="outside"):
        inside(out, "link/a.npz")


def _scenario_file(tmp_path: Path, name_b: str) -> Path:
    path = tmp_path / "hostile.toml"
    path.write_text(textwrap.dedent(f"""
        [scenario]
        name = "hostile"
        track = "compact"
        [[car]]
        name = "A"
        [[car]]
        name = {json.dumps(name_b)}
        t_init = 0.5
    """))
    return path


@pytest.mark.parametrize("name", ["B/../../../escaped", "..", "a/b", ".x"])
def test_a_car_name_that_would_escape_out_is_refused_at_load(tmp_path, capsys, name):
    path = _scenario_file(tmp_path, name)
    with pytest.raises(ScenarioError, match="field 'name'"):
        load_scenario(path)
    out = tmp_path / "a" / "b" / "c" / "o"
    code = main(["solve", "stackelberg", "--scenario", str(path), "--leader", name,
                 "--n", "40", "--out", str(out), "--quiet", "--json"])
    captured = capsys.readouterr()
    assert code == 1 and "cannot name a file" in captured.err and repr(name) in captured.err
    assert _last_json(captured.out)["status"] == "error"
    assert not list(tmp_path.rglob("*.npz")) and not list(tmp_path.rglob("*.png"))


def _no_space(*args, **kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def test_full_disk_during_solve_is_one_clear_error_keeping_the_old_file(
    tmp_path, capsys, monkeypatch
):
    import numpy as np

    old = tmp_path / "single_compact.npz"
    old.write_bytes(b"old result")
    monkeypatch.setattr(np, "savez", _no_space)
    code = main(["solve", "single", "--n", "40", "--out", str(tmp_path), "--quiet", "--json",
                 "--force", "--no-plot"])
    captured = capsys.readouterr()
    assert code == 1
    assert "Traceback" not in captured.err and len(captured.err.strip().splitlines()) == 1
    assert f"{old}: could not be written (no space left on the device)" in captured.err
    result = _last_json(captured.out)
    assert result["status"] == "error" and str(old) in result["error"]
    assert old.read_bytes() == b"old result"  # the atomic write kept the previous file
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


def test_full_disk_during_track_figure_is_one_clear_error(tmp_path, capsys, monkeypatch):
    from matplotlib.figure import Figure

    monkeypatch.setattr(Figure, "savefig", _no_space)
    code = main(["track", "oval", "--out", str(tmp_path), "--json"])
    captured = capsys.readouterr()
    assert code == 1 and "Traceback" not in captured.err
    assert "track_oval.png: could not be written (no space left" in captured.err
    assert _last_json(captured.out)["status"] == "error"


def test_any_oserror_of_a_command_is_named_not_a_traceback(tmp_path, capsys, monkeypatch):
    import f1_marl.cli as cli

    def broken(args):
        raise PermissionError(errno.EACCES, "Permission denied", str(tmp_path / "f"))

    monkeypatch.setattr(cli, "cmd_track", broken)
    assert main(["track", "oval", "--out", str(tmp_path), "--json"]) == 1
    captured = capsys.readouterr()
    assert f"{tmp_path / 'f'}: Permission denied" in captured.err
    assert _last_json(captured.out)["status"] == "error"


def test_full_disk_in_append_jsonl_names_the_file(tmp_path, monkeypatch):
    import f1_marl.fileio as fileio

    monkeypatch.setattr(fileio.os, "write", _no_space)
    with pytest.raises(OutputPathError, match="results.jsonl: could not append a record"):
        fileio.append_jsonl(tmp_path / "results.jsonl", {"a": 1})


def test_atomic_write_full_disk_keeps_the_previous_file(tmp_path, monkeypatch):
    import f1_marl.fileio as fileio

    path = atomic_write_text(tmp_path / "a.txt", "old")
    monkeypatch.setattr(fileio.os, "fsync", _no_space)
    with pytest.raises(OutputPathError, match="no space left"):
        atomic_write_text(path, "new")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_a_second_solve_never_overwrites_a_finished_result(tmp_path, capsys):
    argv = ["solve", "single", "--n", "40", "--out", str(tmp_path), "--quiet", "--no-plot"]
    assert main(argv) == 0
    before = (tmp_path / "single_compact.npz").read_bytes()
    capsys.readouterr()
    assert main([*argv, "--json"]) == 1
    captured = capsys.readouterr()
    assert "a finished result is already there; pass --force" in captured.err
    assert (tmp_path / "single_compact.npz").read_bytes() == before
    assert main([*argv, "--force"]) == 0  # --force replaces it


def test_two_writers_into_one_folder_the_second_is_refused_naming_the_holder(tmp_path):
    with folder_lock(tmp_path, "test holder"):
        with pytest.raises(OutputPathError, match=rf"{tmp_path}: in use .*pid {os.getpid()}"):
            with folder_lock(tmp_path, "second"):
                pass
        # another process (the CLI) is refused too
        child = subprocess.run(
            [sys.executable, "-m", "f1_marl.cli", "solve", "single", "--n", "40", "--out",
             str(tmp_path), "--quiet", "--json"],
            capture_output=True, text=True, timeout=120,
        )
        assert child.returncode == 1, child.stderr
        assert f"pid {os.getpid()} (test holder)" in child.stderr
        assert not list(tmp_path.glob("*.npz"))
    with folder_lock(tmp_path, "after"):  # released with the holder
        pass


@pytest.mark.parametrize("gap", ["1e9", "-1e9", "30"])
def test_a_gap_no_lap_can_hold_is_refused_naming_the_flag(tmp_path, capsys, gap):
    code = main(["solve", "nash", f"--gap={gap}", "--n", "40", "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("f1-marl: error: --gap ") and "lap can hold" in err
    assert not list(tmp_path.iterdir())


def test_energy_target_does_not_depend_on_the_rl_reset_range(tmp_path, capsys):
    from f1_marl.cli import _parser, _scenario

    args = _parser().parse_args(["solve", "nash", "--energy-target", "B=-2"])
    scenario = _scenario(args)  # 2 MJ -> 0 MJ is reachable; the reset range was not
    assert scenario.car("B").params.dE_b_target == -2e6
    assert scenario.car("B").E_b0_range is None or scenario.car("B").E_b0_range[0] >= 2e6
    args = _parser().parse_args(["solve", "nash", "--energy-target", "B=-1.9"])
    assert _scenario(args).car("B").E_b0_range == (1.9e6, 2.2e6)
    code = main(["solve", "single", "--energy-target", "A=-2.5", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("f1-marl: error: --energy-target A=-2.5: ")
    assert "E_b_max" in err or "E_b0" in err


def test_ipopt_not_converging_exits_2_with_a_cli_message(tmp_path, capsys, monkeypatch):
    import f1_marl.games.single
    from f1_marl.errors import SolverError

    def fails(*args, **kwargs):
        raise SolverError("car A: IPOPT did not converge (status Infeasible_Problem_Detected"
                          ", 12 iterations); the last iterate is kept in error.result",
                          status="Infeasible_Problem_Detected")

    monkeypatch.setattr(f1_marl.games.single, "solve_single", fails)
    code = main(["solve", "single", "--n", "40", "--out", str(tmp_path), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert code == 2
    assert "IPOPT did not converge" in captured.err and "error.result" not in captured.err
    assert _last_json(captured.out)["status"] == "Infeasible_Problem_Detected"


# --- sweeps -------------------------------------------------------------------------

ONE_SINGLE = """
[sweep]
name = "{name}"
game = "single"
[base]
mesh_n = 30
[grid]
A.dE_b_target = [{targets}]
"""


def _sweep_file(tmp_path: Path, name: str = "one", targets: str = "0.0",
                file: str = "s.toml") -> Path:
    path = tmp_path / file
    path.write_text(ONE_SINGLE.format(name=name, targets=targets))
    return path


def test_a_million_case_sweep_is_refused_at_once_naming_the_cap(tmp_path):
    import time

    from f1_marl.errors import SweepSpecError
    from f1_marl.sweep import load_sweep
    from f1_marl.sweep.spec import MAX_CASES

    values = ", ".join(str(float(i)) for i in range(1000))
    path = tmp_path / "huge.toml"
    path.write_text(f"[sweep]\ngame = 'single'\n[grid]\nA.t_init = [{values}]\n"
                    f"A.y_init = [{values}]\n")
    t0 = time.perf_counter()
    with pytest.raises(SweepSpecError, match=rf"1000000 cases .* MAX_CASES = {MAX_CASES}"):
        load_sweep(path)
    assert time.perf_counter() - t0 < 5.0


def test_duplicate_case_names_are_found_in_linear_time(tmp_path):
    import time

    from f1_marl.errors import SweepSpecError
    from f1_marl.sweep import parse_sweep

    data = {"sweep": {"game": "single"}, "case": [{"name": f"c{i % 5000}"} for i in range(10000)]}
    t0 = time.perf_counter()
    with pytest.raises(SweepSpecError, match="unique; repeated: .*and 4980 more"):
        parse_sweep(data, "many.toml")
    assert time.perf_counter() - t0 < 5.0


@pytest.mark.parametrize("where", ["sweep", "case"])
@pytest.mark.parametrize("name", ["../../escaped", "a/b", "..", ".hidden"])
def test_hostile_sweep_and_case_names_are_refused(where, name):
    from f1_marl.errors import SweepSpecError
    from f1_marl.sweep import Case, parse_sweep

    data = {"sweep": {"game": "single", **({"name": name} if where == "sweep" else {})},
            **({"case": [{"name": name}]} if where == "case" else {})}
    with pytest.raises(SweepSpecError, match="cannot name a file"):
        parse_sweep(data, "bad.toml")
    with pytest.raises(SweepSpecError, match="case name"):
        Case(name=name, scenario="default", game="single")


def test_a_symlink_loop_is_not_reported_as_missing(tmp_path):
    from f1_marl.errors import SweepSpecError
    from f1_marl.sweep import load_sweep

    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    with pytest.raises(SweepSpecError, match="is a symlink loop"):
        load_sweep(loop)
    broken = tmp_path / "broken.toml"
    broken.symlink_to(tmp_path / "gone.toml")
    with pytest.raises(SweepSpecError, match="is a broken symlink"):
        load_sweep(broken)


def test_another_sweep_into_a_sweeps_folder_is_refused_naming_both(tmp_path, capsys):
    from f1_marl.errors import SweepSpecError
    from f1_marl.sweep import load_sweep, run_sweep

    out = tmp_path / "out"
    first = load_sweep(_sweep_file(tmp_path, "first"))
    run_sweep(first, out, jobs=1, progress=None)
    records = (out / "results.jsonl").read_bytes()
    sweep_json = (out / "sweep.json").read_bytes()
    other = load_sweep(_sweep_file(tmp_path, "second", "-1.0e5", "t.toml"))
    with pytest.raises(SweepSpecError, match=r"sweep 'first' .*not of sweep 'second'"):
        run_sweep(other, out, jobs=1, progress=None)
    # the same name with other cases mixes records too
    same_name = load_sweep(_sweep_file(tmp_path, "first", "-1.0e5", "u.toml"))
    with pytest.raises(SweepSpecError, match="does not have"):
        run_sweep(same_name, out, jobs=1, progress=None)
    code = main(["sweep", str(tmp_path / "t.toml"), "--out", str(out), "--json", "--quiet"])
    captured = capsys.readouterr()
    assert code == 1 and "'first'" in captured.err and "'second'" in captured.err
    assert (out / "results.jsonl").read_bytes() == records
    assert (out / "sweep.json").read_bytes() == sweep_json
    # the same sweep again resumes (nothing to run)
    assert run_sweep(first, out, jobs=1, progress=None)["skipped"] == 1


def test_a_second_sweep_into_a_busy_folder_is_refused(tmp_path):
    from f1_marl.sweep import load_sweep, run_sweep

    out = tmp_path / "out"
    out.mkdir()
    with folder_lock(out, "f1-marl sweep other"):
        with pytest.raises(OutputPathError, match=r"in use by another f1-marl run .*sweep other"):
            run_sweep(load_sweep(_sweep_file(tmp_path)), out, jobs=1, progress=None)
    assert not (out / "results.jsonl").exists()


def test_scenario_and_config_symlink_loops_are_named(tmp_path, capsys):
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    with pytest.raises(ScenarioError, match="is a symlink loop"):
        load_scenario(loop)
    assert main(["train", str(loop), "--out", str(tmp_path / "o")]) == 1
    assert "symlink loop" in capsys.readouterr().err


def test_a_result_path_in_the_records_cannot_leave_the_sweep_folder(tmp_path):
    from f1_marl.fileio import append_jsonl
    from f1_marl.studies.report import sweep_results

    append_jsonl(tmp_path / "results.jsonl", {"case": "x", "converged": True, "verified": True,
                                              "solution": "../../etc/passwd"})
    with pytest.raises(OutputPathError, match="outside the output folder"):
        sweep_results(tmp_path)
