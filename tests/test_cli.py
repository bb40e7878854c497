"""The command line: the interface that outside checks rely on (JSON last line)."""

from __future__ import annotations

import json

import pytest

from f1_marl.cli import main


def _last_json(capsys) -> dict:
    out = capsys.readouterr().out.strip().splitlines()
    return json.loads(out[-1])


def test_solve_single_json(tmp_path, capsys):
    code = main(["solve", "single", "--n", "60", "--out", str(tmp_path), "--json", "--quiet"])
    result = _last_json(capsys)
    assert code == 0
    for key in (
        "status",
        "converged",
        "lap_time_s",
        "solve_s",
        "build_s",
        "iterations",
        "n_var",
        "n_con",
        "solution",
    ):
        assert key in result
    assert result["converged"] is True and result["status"] == "Solve_Succeeded"
    assert set(result["lap_time_s"]) == {"A"}
    assert (tmp_path / "single_compact.npz").is_file()
    assert (tmp_path / "single_compact.png").is_file()
    # the saved solution replays in the environment
    code = main(["replay", result["solution"], "--json"])
    replay = _last_json(capsys)
    assert code == 0
    assert abs(replay["lap_time_error_s"]) < 1e-3
    assert replay["max_abs_v_error"] < 0.01 and replay["projections"] == 0


def test_solve_nash_json_with_gap_and_energy_target(tmp_path, capsys):
    code = main(
        [
            "solve",
            "nash",
            "--n",
            "60",  # at 40 (70 m steps) B's response found another optimum 175 ms faster
            "--gap",
            "0.6",
            "--energy-target",
            "B=-0.5",
            "--jobs",
            "2",
            "--out",
            str(tmp_path),
            "--json",
            "--quiet",
            "--no-plot",
        ]
    )
    result = _last_json(capsys)
    assert code == 0 and result["converged"]
    assert set(result["lap_time_s"]) == {"A", "B"} and set(result["exploitability_s"]) == {"A", "B"}
    from f1_marl.ocp.solution import Solution

    sol = Solution.load(result["solution"])
    assert sol.cars["B"].t_init == pytest.approx(0.6)
    assert sol.cars["B"].energy_summary()["dE_b"] >= -0.5e6 - 1.0


def test_track_command(tmp_path, capsys):
    assert main(["track", "oval", "--out", str(tmp_path)]) == 0
    assert "oval" in capsys.readouterr().out
    assert (tmp_path / "track_oval.png").is_file()


def test_bad_input_is_a_clear_error(tmp_path, capsys):
    code = main(["solve", "single", "--track", "Atlantis", "--json", "--out", str(tmp_path)])
    captured = capsys.readouterr()
    assert code == 1
    assert "Atlantis" in captured.err and "not found" in captured.err
    assert json.loads(captured.out.strip().splitlines()[-1])["converged"] is False
    with pytest.raises(SystemExit):
        main(["solve", "nash", "--energy-target", "B:-1"])
    assert main(["solve", "single", "--linear-solver", "ma99", "--out", str(tmp_path)]) == 1
    assert "rejected its options" in capsys.readouterr().err


def test_top_level_solve():
    import f1_marl

    sol = f1_marl.solve("single", f1_marl.load_scenario(mesh_n=40))
    assert sol.converged and sol.kind == "single"
    with pytest.raises(ValueError, match="unknown game"):
        f1_marl.solve("poker")


def _strict_json(text: str) -> dict:
    """Parse a JSON line, refusing NaN/Infinity (which json.loads would accept)."""

    def refuse(name):
        raise AssertionError(f"non-standard JSON constant {name} in {text!r}")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("game", ["single", "nash"])
def test_unwritable_out_is_refused_before_solving(tmp_path, capsys, monkeypatch, game):
    import f1_marl.fileio
    import f1_marl.games.nash
    import f1_marl.games.single

    def no_solve(*args, **kwargs):
        raise AssertionError("solved although --out cannot be written")

    monkeypatch.setattr(f1_marl.games.single, "solve_single", no_solve)
    monkeypatch.setattr(f1_marl.games.nash, "solve_nash", no_solve)
    a_file = tmp_path / "taken"
    a_file.write_text("x")
    cases = {
        a_file: "exists and is a file",
        a_file / "sub": "which is a file",
    }
    for out, why in cases.items():
        code = main(["solve", game, "--n", "40", "--out", str(out), "--json", "--quiet"])
        captured = capsys.readouterr()
        assert code == 1
        assert f"output folder {out}: " in captured.err and why in captured.err
        assert _strict_json(captured.out.strip().splitlines()[-1])["converged"] is False
    # no permission: os.access is asked (as root every folder is writable, so mock it)
    monkeypatch.setattr(f1_marl.fileio.os, "access", lambda *a, **k: False)
    code = main(["solve", game, "--n", "40", "--out", str(tmp_path / "ro"), "--quiet"])
    assert code == 1 and "not writable (permission denied)" in capsys.readouterr().err


def test_track_out_is_checked(tmp_path, capsys):
    a_file = tmp_path / "taken.png"
    a_file.write_text("x")
    assert main(["track", "oval", "--out", str(a_file)]) == 1
    assert f"output folder {a_file}: exists and is a file" in capsys.readouterr().err


def test_replay_of_broken_files_is_one_clear_error(tmp_path, capsys):
    import numpy as np

    from f1_marl.drivers.policies import load_baseline

    good = load_baseline("nash").save(tmp_path / "good.npz")
    with np.load(good) as data:
        arrays = {k: data[k] for k in data.files}
    (tmp_path / "truncated.npz").write_bytes(good.read_bytes()[:5000])
    np.save(tmp_path / "array.npy", np.zeros(4))
    np.savez(tmp_path / "missing.npz", **{k: v for k, v in arrays.items() if k != "A/v"})
    nan = dict(arrays, **{"A/v": np.full_like(arrays["A/v"], np.nan)})
    np.savez(tmp_path / "nan.npz", **nan)
    (tmp_path / "notes.txt").write_text("hello\n")
    cases = {
        "truncated.npz": "damaged or truncated",
        "array.npy": "single numpy array",
        "missing.npz": "missing array(s) A/v",
        "nan.npz": "array A/v holds 300 non-finite value(s)",
        "notes.txt": "is a text file",
    }
    for name, why in cases.items():
        path = tmp_path / name
        code = main(["replay", str(path), "--json"])
        captured = capsys.readouterr()
        assert code == 1, name
        assert captured.err.startswith(f"f1-marl: error: {path}: ") and why in captured.err
        assert len(captured.err.strip().splitlines()) == 1 and "Traceback" not in captured.err
        result = _strict_json(captured.out.strip().splitlines()[-1])
        assert str(path) in result["error"] and result["converged"] is False
    assert main(["replay", str(good), "--json"]) == 0
    result = _strict_json(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["consistent"] is True and result["solution"] == str(good)


def test_cli_json_never_prints_nan(tmp_path, capsys, monkeypatch):
    import f1_marl.env.replay
    from f1_marl.drivers.policies import load_baseline

    path = load_baseline("nash").save(tmp_path / "nash.npz")

    def unfinished(solution, **kwargs):  # a replay whose car never reached the line
        return {"lap_time_error_s": float("nan"), "max_abs_v_error": float("inf"), "cars": {}}

    monkeypatch.setattr(f1_marl.env.replay, "replay_solution", unfinished)
    assert main(["replay", str(path), "--json"]) == 0
    result = _strict_json(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["lap_time_error_s"] is None and result["max_abs_v_error"] is None


def test_a_folder_in_place_of_the_result_file_is_refused_before_solving(
    tmp_path, capsys, monkeypatch
):
    import f1_marl.games.single

    def no_solve(*args, **kwargs):
        raise AssertionError("solved although the result file cannot be written")

    monkeypatch.setattr(f1_marl.games.single, "solve_single", no_solve)
    (tmp_path / "single_compact.npz").mkdir()
    assert main(["solve", "single", "--n", "40", "--out", str(tmp_path), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "single_compact.npz: is a folder where a result file is to be written" in err


@pytest.mark.parametrize(
    "argv, argument",
    [
        (["--eps", "-1"], "--eps"),
        (["--eps", "1e-6", "0"], "--eps"),
        (["--eps", "nan"], "--eps"),
        (["--gap", "nan"], "--gap"),
        (["--gap", "inf"], "--gap"),
        (["--energy-target", "B=nan"], "--energy-target"),
        (["--energy-target", "B=inf"], "--energy-target"),
        (["--n", "5"], "--n"),
        (["--n", "ten"], "--n"),
        (["--leader", "A"], "--leader"),  # nash has no leader: not silently ignored
        (["--car", "B"], "--car"),
        (["--jobs", "0"], "--jobs"),
    ],
)
def test_bad_solve_arguments_are_usage_errors(argv, argument, capsys):
    with pytest.raises(SystemExit) as info:
        main(["solve", "nash", *argv])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {argument}:" in err and "Traceback" not in err


def test_start_fixed_point_is_a_nash_option_only(capsys):
    with pytest.raises(SystemExit) as info:
        main(["solve", "stackelberg", "--start-fixed-point"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--start-fixed-point" in err and "Traceback" not in err


def test_unreachable_energy_target_is_refused_before_solving(tmp_path, capsys):
    code = main(["solve", "single", "--energy-target", "A=3", "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    assert "car 'A'" in err and "'dE_b_target' (3e+06 J)" in err and "E_b_max" in err
    assert not list(tmp_path.iterdir())


def test_unverified_game_exits_2_with_status_not_verified(tmp_path, capsys, monkeypatch):
    from f1_marl.games import strategy

    def gains_for_b(solution, **kwargs):  # verification finding B 81.8 ms faster
        report = {
            car: {
                "equilibrium_lap_s": c.lap_time,
                "exploitability_s": 0.0818 if car == "B" else 0.0,
            }
            for car, c in solution.cars.items()
        }
        solution.meta["verification"] = report
        solution.meta["exploitability_s"] = {c: r["exploitability_s"] for c, r in report.items()}
        return report, dict(solution.cars)

    monkeypatch.setattr(strategy, "verify_equilibrium", gains_for_b)
    argv = ["solve", "nash", "--n", "40", "--out", str(tmp_path), "--json", "--quiet", "--no-plot"]
    code = main(argv)
    result = _last_json(capsys)
    assert code == 2
    assert result["converged"] is True  # IPOPT converged ...
    assert result["verified"] is False and result["status"] == "not_verified"  # ... but B gains


def test_ctrl_c_stops_a_game_with_exit_130_and_saves_nothing(tmp_path):
    import os
    import signal
    import subprocess
    import sys

    out = tmp_path / "out"
    child = subprocess.Popen(
        [sys.executable, "-m", "f1_marl.cli", "solve", "nash", "--n", "40", "--no-plot"]
        + ["--json", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        # a run started in the background (`cmd &`) inherits SIGINT ignored: undo that
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    lines = []
    for line in child.stdout:  # wait until the IBR start point is being solved
        lines.append(line)
        if "solo lap" in line:
            break
    child.send_signal(signal.SIGINT)
    rest, err = child.communicate(timeout=120)
    assert child.returncode == 130, (lines, rest, err)
    assert "interrupted" in err and "Traceback" not in err
    assert '"converged"' not in rest  # nothing reported as a result ...
    assert not list(out.glob("*.npz"))  # ... nor saved


def test_jobs_is_for_games_only(capsys):
    with pytest.raises(SystemExit) as info:
        main(["solve", "single", "--jobs", "2"])
    assert info.value.code == 2 and "argument --jobs: only for" in capsys.readouterr().err
