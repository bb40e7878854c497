"""Tests of the benchmark helpers (f1_marl.benchmarking) and of the resumable, interruptible
``scripts/bench_solver.py --all`` (the solves replaced by a stand-in: this tests the
bookkeeping, not the solver)."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
from pathlib import Path

import pytest

from f1_marl.benchmarking import machine_info, machine_line, refresh_docs, run_header

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_solver.py"


def _load_bench_solver():
    spec = importlib.util.spec_from_file_location("bench_solver_under_test", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_machine_line_and_header():
    info = machine_info()
    assert info["cpu_count"] == os.cpu_count()
    line = machine_line(info)
    assert f"{info['cpu_count']} cores" in line and f"CasADi {info['casadi']}" in line
    header = run_header("scripts/x.py", ["--n", "a b"], info)
    assert "python scripts/x.py --n 'a b'" in header and line in header


def test_refresh_docs_replaces_between_markers_and_keeps_the_rest(tmp_path):
    page = tmp_path / "bench.md"
    refresh_docs(page, "tool", "k", "first table", "## Tool")
    text = page.read_text()
    assert text.startswith("# Benchmarks") and "## Tool" in text and "first table" in text
    page.write_text(
        text.replace("## Tool", "## Tool\n\nhand-written words") + "\n## Other\n\nkept\n"
    )
    refresh_docs(page, "tool", "k", "second table", "## Tool")
    refresh_docs(page, "tool", "new key", "third", "## Tool")
    text = page.read_text()
    assert "first table" not in text and "second table" in text
    assert "hand-written words" in text and text.endswith("## Other\n\nkept\n")
    # a new block goes at the end of its section, before the next one
    assert text.index("third") < text.index("## Other")
    assert text.count("<!-- tool:k:start -->") == 1


@pytest.fixture()
def circuits(tmp_path, monkeypatch):
    folder = tmp_path / "tracks"
    folder.mkdir()
    for name in ("Aaa", "Bbb", "Ccc"):
        (folder / f"{name}.csv").write_text("# x_m,y_m,w_tr_right_m,w_tr_left_m\n")
    monkeypatch.setenv("F1_MARL_TRACKS", str(folder))
    return tmp_path / "results.jsonl"


def _fake_record(track: str, args) -> dict:
    return {"track": track, "n": args.n, "status": "stand-in", "converged": True}


def _done(out: Path) -> list[str]:
    return [json.loads(line)["track"] for line in out.read_text().splitlines() if line.strip()]


def test_all_resumes_after_a_torn_last_line(circuits, monkeypatch):
    bench = _load_bench_solver()
    solved = []

    def fake(track, args):
        solved.append(track)
        return _fake_record(track, args)

    monkeypatch.setattr(bench, "bench_or_error", fake)
    good = {**_fake_record("Aaa", bench.parse_args([])), "n_setting": None}
    good.update(abs_eps_setting=None, max_iter_setting=None, ipopt_setting={})
    circuits.write_text(json.dumps(good) + "\n" + '{"track": "Bbb", "n": nu')  # torn
    with pytest.warns(UserWarning, match="torn"):
        assert bench.main(["--all", "--out", str(circuits)]) == 0
    assert solved == ["Bbb", "Ccc"]  # Aaa was done, the torn Bbb is run again
    assert _done(circuits) == ["Aaa", "Bbb", "Ccc"]


def test_all_ctrl_c_stops_and_is_never_a_result(circuits, monkeypatch, capsys):
    bench = _load_bench_solver()
    # Python's own handler to start from: in the full suite an earlier test left SIGINT
    # ignored (SIG_IGN) in this process (seen in three full runs of 2026-12-20, not when
    # this file runs alone); the test is that main() restores the handler it found
    signal.signal(signal.SIGINT, signal.default_int_handler)

    def fake(track, args):
        if track == "Bbb":
            # What CasADi's IPOPT does: the KeyboardInterrupt of Ctrl-C is caught inside
            # the solve and comes back as a failure status.
            try:
                os.kill(os.getpid(), signal.SIGINT)
            except KeyboardInterrupt:
                return {"track": track, "status": "NonIpopt_Exception_Thrown", "converged": False}
        return _fake_record(track, args)

    monkeypatch.setattr(bench, "bench_or_error", fake)
    assert bench.main(["--all", "--out", str(circuits)]) == 130
    assert _done(circuits) == ["Aaa"]
    assert "interrupted" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    monkeypatch.setattr(bench, "bench_or_error", _fake_record)
    assert bench.main(["--all", "--out", str(circuits)]) == 0  # the rerun resumes
    assert _done(circuits) == ["Aaa", "Bbb", "Ccc"]
