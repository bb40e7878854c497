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
            "40",
            "--gap",
            "0.6",
            "--energy-target",
            "B=-0.5",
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
