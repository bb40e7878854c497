"""The sweep runner: sweep files (grid, cases, errors naming file and field), one case
solved and written, resume after a kill (only the missing cases run), the CLI's JSON
line, and the structure cache of game NLPs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl.errors import SweepSpecError
from f1_marl.fileio import read_jsonl
from f1_marl.scenario import load_scenario
from f1_marl.sweep import Case, load_sweep, parse_sweep, run_case, run_sweep
from f1_marl.sweep.cache import SolverCache, structure_key

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "envs" / "studies"

# Three single-car laps at a coarse mesh: about a second each.
SINGLES = """
[sweep]
name = "singles"
game = "single"
car = "B"
[base]
mesh_n = 30
[grid]
B.dE_b_target = [0.0, -2.0e5, -4.0e5]
"""


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_smoke_sweep_file():
    smoke = load_sweep(STUDIES / "smoke.toml")
    assert len(smoke.cases) == 4
    assert all(c.build_scenario().mesh_n == 40 for c in smoke.cases)
    assert {c.game for c in smoke.cases} == {"nash", "stackelberg", "single"}


@pytest.mark.needs_shared_tracks
def test_shipped_study_files_parse():
    names = sorted(p.stem for p in STUDIES.glob("*.toml"))
    assert {"smoke", "trajectories", "games-compared", "energy-overtake"} <= set(names)
    for path in STUDIES.glob("*.toml"):
        assert load_sweep(path).cases, path
    games = load_sweep(STUDIES / "games-compared.toml")
    kinds = sorted((c.game, c.leader) for c in games.cases)
    assert len(kinds) == 6 and kinds.count(("nash", None)) == 2


@pytest.mark.needs_shared_tracks
def test_energy_study_has_the_papers_eleven_cases():
    spec = load_sweep(STUDIES / "energy-overtake.toml")
    targets = sorted(c.build_scenario().car("B").params.dE_b_target for c in spec.cases)
    assert np.allclose(targets, np.linspace(-2.0e6, 0.0, 11))
    for case in spec.cases:
        sc = case.build_scenario()
        assert case.game == "nash" and sc.track_name == "Monza"
        assert sc.car("B").t_init - sc.car("A").t_init == pytest.approx(0.1)
        assert sc.car("A").params.dE_b_target == 0.0


def test_grid_times_cases_dotted_keys_and_order(tmp_path):
    spec = parse_sweep(
        {
            "sweep": {"game": "nash"},
            "base": {"mesh_n": 30, "A": {"E_b0": 1.5e6}},
            "grid": {"gap": [0.5, -0.5], "B": {"dE_b_target": [0.0, -1.0e5]}},
            "case": [{"name": "x"}, {"B.t_init": 2.0, "game": "stackelberg", "leader": "B"}],
        },
        "mem.toml",
    )
    assert len(spec.cases) == 8
    names = [c.name for c in spec.cases]
    assert len(set(names)) == 8 and names[0] == "x_gap=0.5_B.dE_b_target=0"
    last = spec.cases[-1]
    assert last.game == "stackelberg" and last.leader == "B"
    sc = last.build_scenario()
    # per-car fields come after the gap: B.t_init wins
    assert sc.car("B").t_init == 2.0 and sc.car("A").params.E_b0 == 1.5e6
    assert sc.car("B").params.dE_b_target == -1.0e5 and sc.mesh_n == 30
    first = spec.cases[0].build_scenario()
    assert first.car("B").t_init == pytest.approx(first.car("A").t_init + 0.5)
    assert spec.cases[0].leader is None  # only a Stackelberg case has a leader


@settings(max_examples=25, deadline=None)
@given(
    gaps=st.lists(st.floats(-2.0, 2.0, allow_nan=False), min_size=1, max_size=4, unique=True),
    targets=st.lists(st.floats(-1.0e6, 0.0), min_size=1, max_size=3, unique=True),
)
def test_grid_is_the_product_with_unique_stable_names(gaps, targets):
    data = {"sweep": {"game": "single"}, "grid": {"gap": gaps, "B.dE_b_target": targets}}
    spec = parse_sweep(data, "mem.toml")
    assert len(spec.cases) == len(gaps) * len(targets)
    names = [c.name for c in spec.cases]
    if len({f"{g:g}" for g in gaps}) == len(gaps) and len({f"{t:g}" for t in targets}) == len(targets):
        assert len(set(names)) == len(names)
    assert names == [c.name for c in parse_sweep(data, "mem.toml").cases]
    fingerprints = {c.fingerprint() for c in spec.cases}
    assert len(fingerprints) == len(spec.cases)


@pytest.mark.parametrize(
    "text, words",
    [
        ("[sweep]\ngame = 'chess'\n", ["[sweep]", "'game'", "chess"]),
        ("[sweep]\nspeed = 1\n", ["[sweep]", "speed"]),
        ("[base]\nmesh_n = 5\n", ["[base]", "mesh_n"]),
        ("[base]\nC.t_init = 1.0\n", ["[base]", "'C.t_init'", "no car 'C'"]),
        ("[base]\ncolour = 'red'\n", ["[base]", "colour", "unknown override"]),
        ("[grid]\ngap = []\n", ["[grid]", "gap", "non-empty list"]),
        ("[grid]\ngap = 0.5\n", ["[grid]", "gap", "non-empty list"]),
        ("[grid]\nwake = [1, 2]\n", ["[grid]", "wake", "true or false"]),
        ("[[case]]\nname = 'a b'\n", ["[[case]] 1", "name"]),
        ("[[case]]\nname = 'a'\n[[case]]\nname = 'a'\n", ["unique", "'a'"]),
        ("[base]\nB.c_d1 = -3.0\n", ["case", "B", "c_d1"]),
        ("[table]\nx = 1\n", ["unknown table", "table"]),
        ("[sweep]\nscenario = 'nowhere'\n", ["'scenario'", "nowhere"]),
        ("[sweep]\nexploit_tol = -1\n", ["exploit_tol"]),
        ("[sweep]\nrepairs = -1\n", ["[sweep]", "'repairs'", "integer >= 0"]),
        ("[sweep]\nrepair_responses = 2.5\n", ["'repair_responses'", "integer >= 1"]),
        ("[sweep\n", ["not valid TOML"]),
        ("[base]\ntrack = 'no-such-track'\n", ["'track'", "no-such-track"]),
    ],
)
def test_bad_sweep_files_name_file_and_field(tmp_path, text, words):
    path = _write(tmp_path, text, "bad.toml")
    with pytest.raises(SweepSpecError) as err:
        load_sweep(path)
    message = str(err.value)
    assert str(path) in message
    for word in words:
        assert word in message, message


def test_missing_or_directory_sweep_file(tmp_path):
    with pytest.raises(SweepSpecError, match="does not exist"):
        load_sweep(tmp_path / "none.toml")
    with pytest.raises(SweepSpecError, match="directory"):
        load_sweep(tmp_path)


def test_repair_settings_reach_the_game_and_the_fingerprint(tmp_path):
    from f1_marl.sweep.execute import _game_options

    plain = load_sweep(_write(tmp_path, "[sweep]\ngame = 'nash'\n", "plain.toml")).cases[0]
    tuned = load_sweep(
        _write(tmp_path, "[sweep]\ngame = 'nash'\nrepairs = 4\nrepair_responses = 12\n", "t.toml")
    ).cases[0]
    options = _game_options(tuned)
    assert options.repairs == 4 and options.repair_responses == 12
    assert _game_options(plain).repairs == 2  # GameOptions' default
    assert tuned.fingerprint() != plain.fingerprint()
    assert Case.from_dict(json.loads(json.dumps(tuned.to_dict()))) == tuned


def test_case_round_trips_as_plain_data():
    spec = load_sweep(STUDIES / "smoke.toml")
    for case in spec.cases:
        data = json.loads(json.dumps(case.to_dict()))
        again = Case.from_dict(data)
        assert again == case and again.fingerprint() == case.fingerprint()


def test_run_case_writes_solution_and_record(tmp_path):
    spec = parse_sweep({"sweep": {"game": "single", "car": "B"}, "base": {"mesh_n": 30}}, "m")
    record = run_case(spec.cases[0], tmp_path)
    assert record["status"] == "Solve_Succeeded" and record["converged"] is True
    assert record["verified"] is None  # a single lap has nothing to verify
    assert set(record["lap_time_s"]) == {"B"} and 30 < record["lap_time_s"]["B"] < 60
    path = tmp_path / record["solution"]
    assert path.is_file() and path.parent.name == "cases"
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".")]
    json.dumps(record, allow_nan=False)


def test_failed_case_is_a_record_not_an_exception(tmp_path):
    # Built directly (a sweep file with an unknown track is refused at load).
    case = Case(name="bad", scenario="default", game="single",
                overrides=(("mesh_n", 30), ("track", "no-such-track")))
    record = run_case(case, tmp_path)
    assert record["status"] == "failed" and record["converged"] is False
    assert "no-such-track" in record["error"]


def _sweep_cli(spec: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "f1_marl.cli", "sweep", str(spec), "--out", str(out),
         "--jobs", "1", "--json", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT,
    )


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_killed_sweep_reruns_only_the_missing_cases(tmp_path, sig):
    spec = _write(tmp_path, SINGLES)
    out = tmp_path / "out"
    results = out / "results.jsonl"
    proc = _sweep_cli(spec, out)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if results.is_file() and len(read_jsonl(results)) >= 1:
            break
        time.sleep(0.05)
    assert proc.poll() is None, "the sweep ended before it could be killed"
    proc.send_signal(sig)
    _, stderr = proc.communicate(timeout=60)
    if sig == signal.SIGINT:  # Ctrl-C: a clean stop, no traceback, nothing half-written
        assert proc.returncode == 130 and "Traceback" not in stderr, stderr
        assert not [p for p in (out / "cases").iterdir() if p.name.startswith(".")]
    first = [r["case"] for r in read_jsonl(results)]
    assert 1 <= len(first) < 3
    # a torn last line, as a writer killed mid-line would leave
    with open(results, "a") as fh:
        fh.write('{"case": "B.dE_b_tar')
    proc = _sweep_cli(spec, out)
    stdout, stderr = proc.communicate(timeout=180)
    assert proc.returncode == 0, stderr
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["cases"] == 3 and summary["skipped"] == len(first)
    assert summary["done"] == 3 - len(first) and summary["failed"] == 0
    records = read_jsonl(summary["results"])
    assert sorted(r["case"] for r in records) == sorted(c.name for c in load_sweep(spec).cases)
    for r in records:
        assert {"case", "status", "converged", "lap_time_s"} <= set(r)
        assert (out / r["solution"]).is_file()
    # a third run has nothing left to do
    proc = _sweep_cli(spec, out)
    stdout, _ = proc.communicate(timeout=120)
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert (summary["done"], summary["skipped"]) == (0, 3)


def test_changed_case_in_the_same_folder_is_refused(tmp_path):
    spec = load_sweep(_write(tmp_path, SINGLES.replace("[0.0, -2.0e5, -4.0e5]", "[0.0]")))
    run_sweep(spec, tmp_path / "out", jobs=1, progress=None)
    changed = load_sweep(_write(tmp_path, SINGLES.replace("mesh_n = 30", "mesh_n = 32")
                                .replace("[0.0, -2.0e5, -4.0e5]", "[0.0]"), "b.toml"))
    with pytest.raises(SweepSpecError, match="different definition"):
        run_sweep(changed, tmp_path / "out", jobs=1, progress=None)


def test_parallel_sweep_over_two_processes(tmp_path):
    spec = load_sweep(_write(tmp_path, SINGLES.replace("[0.0, -2.0e5, -4.0e5]", "[0.0, -2.0e5]")))
    lines = []
    summary = run_sweep(spec, tmp_path / "out", jobs=2, progress=lines.append)
    assert (summary["done"], summary["failed"], summary["skipped"]) == (2, 0, 0)
    assert any("ETA" in line for line in lines) and any("running" in line for line in lines)
    records = read_jsonl(summary["results"])
    assert sorted(r["case"] for r in records) == sorted(c.name for c in spec.cases)


def test_structure_cache_shares_builds_across_starts_and_energy_targets_only():
    sc = load_scenario("default", mesh_n=12)
    moved = sc.with_car("B", t_init=0.9)  # still behind A: the same order of blocks
    swapped = sc.with_car("B", t_init=-0.5)  # B ahead: its block first
    other_energy = sc.with_car("B", dE_b_target=-1.0e5, E_b0=1.9e6)
    heavier = sc.with_car("B", m=900.0)
    assert structure_key(sc, (), "o") == structure_key(moved, (), "o")
    assert structure_key(sc, (), "o") != structure_key(swapped, (), "o")
    assert structure_key(sc, (), "o") == structure_key(other_energy, (), "o")
    assert structure_key(sc, (), "o") != structure_key(heavier, (), "o")
    assert structure_key(sc, (), "o") != structure_key(sc, ("A",), "o")
    from f1_marl.games.game import GameNLP

    cache = SolverCache()
    first = cache.game_nlp(sc, (), None)
    for changed in (moved, other_energy):
        bound = cache.game_nlp(changed, (), None)
        assert bound.nlp is first.nlp and first.scenario is sc  # the cached one is untouched
        fresh = GameNLP(changed, leaders=())
        assert np.array_equal(bound.param_vector(1e-6), fresh.param_vector(1e-6))
        assert not np.array_equal(first.param_vector(1e-6), fresh.param_vector(1e-6))
        # the solutions carry the case's vehicle parameters, not the first build's
        assert bound.problems["B"].params == changed.car("B").params
        assert first.problems["B"].params == sc.car("B").params
    assert (cache.hits, cache.misses) == (2, 1) and cache.saved_build_s > 0
    cache.game_nlp(heavier, (), None)
    assert cache.misses == 2


def test_cli_sweep_json_line_and_bad_jobs(tmp_path):
    spec = _write(tmp_path, SINGLES.replace("[0.0, -2.0e5, -4.0e5]", "[0.0]"))
    proc = subprocess.run(
        [sys.executable, "-m", "f1_marl.cli", "sweep", str(spec), "--out", str(tmp_path / "o"),
         "--jobs", "0", "--json"], capture_output=True, text=True, cwd=ROOT,
    )
    assert proc.returncode == 1 and "--jobs" in proc.stderr


def test_cached_build_gives_the_fresh_solution_bit_for_bit():
    from f1_marl.games.options import GameOptions
    from f1_marl.games.registry import solve_game

    sc = load_scenario("default", mesh_n=40)
    later = sc.with_car("B", t_init=1.0)
    options = GameOptions(verify=False)
    fresh = solve_game("nash", later, options=options, raise_on_failure=False)
    cache = SolverCache()
    cache.game_nlp(sc, (), options.game_solver)
    game = cache.game_nlp(later, (), options.game_solver)
    assert cache.hits == 1
    again = solve_game("nash", later, options=options, game=game, raise_on_failure=False)
    assert fresh.converged and again.converged
    for car in ("A", "B"):
        assert np.array_equal(fresh.car(car).states, again.car(car).states)


def test_energy_cases_share_one_build_and_match_fresh_solves():
    """Two cases that differ in B's energy target: the second reuses the first's game
    NLP and car solvers and finds what a fresh build finds, bit for bit, with B's own
    target in its solution."""
    from f1_marl.games.options import GameOptions
    from f1_marl.games.registry import solve_game

    sc = load_scenario("default", mesh_n=40).with_car("B", t_init=0.3)
    spend = sc.with_car("B", dE_b_target=-2.0e5)
    options = GameOptions(verify=False, start_sweeps=1)
    fresh = solve_game("nash", spend, options=options, raise_on_failure=False)
    cache = SolverCache()
    for case in (sc, spend):
        solvers = cache.response_solvers(case, options.car_solver, None, 1)
        game = cache.game_nlp(case, (), options.game_solver)
        again = solve_game("nash", case, options=options, game=game, solvers=solvers,
                           raise_on_failure=False)
    assert cache.hits == 1 and len(cache.cars) == 2  # one solo and one response build
    # converged or not (at N = 40 from one start sweep that depends on the path), the
    # shared build's solve is the fresh build's
    assert (fresh.converged, fresh.status) == (again.converged, again.status)
    assert again.car("B").params.dE_b_target == -2.0e5
    for car in ("A", "B"):
        assert np.array_equal(fresh.car(car).states, again.car(car).states)


def test_grid_neighbours_are_one_step_in_one_field(tmp_path):
    spec = load_sweep(_write(tmp_path, """
[sweep]
game = "nash"
neighbour_starts = true
[base]
mesh_n = 30
[grid]
gap = [0.1, 0.2, 0.3]
B.dE_b_target = [0.0, -1.0e5]
[[case]]
name = "x"
[[case]]
name = "y"
A.dE_b_target = -1.0e5
"""))
    names = {c.name: c for c in spec.cases}
    assert len(names) == 12 and all(c.neighbour_starts for c in spec.cases)
    middle = "x_gap=0.2_B.dE_b_target=0"
    assert spec.neighbours[middle] == (
        "x_gap=0.1_B.dE_b_target=0", "x_gap=0.3_B.dE_b_target=0", "x_gap=0.2_B.dE_b_target=-100000"
    )
    corner = "y_gap=0.1_B.dE_b_target=-100000"
    assert spec.neighbours[corner] == (
        "y_gap=0.2_B.dE_b_target=-100000", "y_gap=0.1_B.dE_b_target=0"
    )
    # neighbours never cross [[case]] entries, and the relation is symmetric
    for name, near in spec.neighbours.items():
        assert all(n[0] == name[0] and name in spec.neighbours[n] for n in near)


def test_neighbour_starts_setting_and_the_fingerprint(tmp_path):
    plain = load_sweep(_write(tmp_path, "[sweep]\ngame = 'nash'\n", "p.toml")).cases[0]
    off = load_sweep(_write(tmp_path, "[sweep]\ngame = 'nash'\nneighbour_starts = false\n",
                            "f.toml")).cases[0]
    on = load_sweep(_write(tmp_path, "[sweep]\ngame = 'nash'\nneighbour_starts = true\n",
                           "t.toml")).cases[0]
    assert off.fingerprint() == plain.fingerprint() != on.fingerprint()
    import dataclasses

    started = dataclasses.replace(on, start_from="cases/x.npz", start_case="x")
    assert started.fingerprint() == on.fingerprint()  # where a run starts is not the case
    assert Case.from_dict(json.loads(json.dumps(started.to_dict()))) == started
    single = load_sweep(_write(tmp_path, "[sweep]\ngame = 'single'\nneighbour_starts = true\n",
                               "s.toml")).cases[0]
    assert single.neighbour_starts is False  # KKT games only
    with pytest.raises(SweepSpecError, match="neighbour_starts"):
        load_sweep(_write(tmp_path, "[sweep]\ngame = 'nash'\nneighbour_starts = 1\n", "b.toml"))


def _failing_first(spec, calls, solve):
    """An executor (run_sweep's engine hook) whose first run of every case but the first
    fails, as Monza's hard cases do from their default start; ``solve(case, out_dir)``
    gives the record otherwise."""
    from f1_marl.fileio import append_jsonl

    def executor(cases, out_dir, results, bar, verbose):
        for case in cases:
            bar.started(case.name)
            calls.append((case.name, case.start_case))
            if case.name != spec.cases[0].name and case.start_from is None:
                record = {"case": case.name, "fingerprint": case.fingerprint(),
                          "status": "not_verified", "converged": True, "verified": False,
                          "lap_time_s": None}
            else:
                record = solve(case, out_dir)
            append_jsonl(results, record)
            bar.finished(record)

    return executor


def test_neighbour_passes_chain_along_the_grid_and_stop(tmp_path):
    spec = load_sweep(_write(tmp_path, """
[sweep]
game = "nash"
neighbour_starts = true
[grid]
B.dE_b_target = [0.0, -2.0e5, -4.0e5, -6.0e5]
"""))
    names = [c.name for c in spec.cases]
    fake_ok = lambda case, out: {"case": case.name, "fingerprint": case.fingerprint(),  # noqa: E731
                                 "status": "Solve_Succeeded", "converged": True,
                                 "verified": True, "solution": f"cases/{case.name}.npz",
                                 "start_case": case.start_case}
    calls = []
    lines = []
    summary = run_sweep(spec, tmp_path / "out", jobs=1, progress=lines.append,
                        executor=_failing_first(spec, calls, fake_ok))
    # each round solves the next case from the one before it
    assert calls[4:] == [(names[1], names[0]), (names[2], names[1]), (names[3], names[2])]
    assert (summary["done"], summary["failed"], summary["solved_from_neighbours"]) == (4, 0, 3)
    assert sum("neighbour starts" in line for line in lines) == 3
    # a neighbour start that fails is not repeated, and solves nothing further on
    calls.clear()
    never = lambda case, out: {**fake_ok(case, out), "verified": case.start_from is None}  # noqa: E731
    summary = run_sweep(spec, tmp_path / "again", jobs=1, progress=None,
                        executor=_failing_first(spec, calls, never))
    assert calls[4:] == [(names[1], names[0])]
    assert (summary["done"], summary["failed"], summary["solved_from_neighbours"]) == (1, 3, 0)


#: a continuation sweep over one grid field of five values (no solve is run from it)
CONTINUATION_LINE = """
[sweep]
game = "nash"
neighbour_starts = "first"
[grid]
B.dE_b_target = [0.0, -2.0e5, -4.0e5, -6.0e5, -8.0e5]
"""


def test_continuation_grows_from_the_seeds_and_reaches_the_rest(tmp_path):
    """neighbour_starts = "first": the grid's ends from the solo laps, then each case from
    its verified parent (here through another engine, in waves); a case that no
    verified neighbour reaches runs from the solo laps, and a case that failed from
    every verified neighbour stays failed."""
    from f1_marl.fileio import append_jsonl

    spec = load_sweep(_write(tmp_path, CONTINUATION_LINE))
    names = [c.name for c in spec.cases]
    assert spec.neighbours_first and spec.seeds() == (names[0], names[4])
    assert spec.continuation_parents() == {names[1]: names[0], names[3]: names[4],
                                           names[2]: names[1]}

    def executor_of(verified, calls):
        def executor(cases, out_dir, results, bar, verbose):
            calls.append([(c.name, c.start_case) for c in cases])
            for case in cases:
                bar.started(case.name)
                record = {"case": case.name, "fingerprint": case.fingerprint(),
                          "status": "Solve_Succeeded", "converged": True,
                          "verified": verified(case), "start_case": case.start_case,
                          "solution": f"cases/{case.name}.npz"}
                append_jsonl(results, record)
                bar.finished(record)
        return executor

    calls = []
    summary = run_sweep(spec, tmp_path / "out", jobs=2, progress=None,
                        executor=executor_of(lambda case: True, calls))
    assert calls == [[(names[0], None), (names[4], None)],
                     [(names[1], names[0]), (names[3], names[4])],
                     [(names[2], names[1])]]
    assert (summary["done"], summary["failed"], summary["solved_from_neighbours"]) == (5, 0, 3)
    # neighbour starts that never verify: the middle case, which no verified neighbour
    # reaches, runs from the solo laps and is then tried as a neighbour itself; a case
    # whose parent failed tries its other verified neighbours
    calls = []
    summary = run_sweep(spec, tmp_path / "again", jobs=2, progress=None,
                        executor=executor_of(lambda case: case.start_from is None, calls))
    assert calls == [[(names[0], None), (names[4], None)],
                     [(names[1], names[0]), (names[3], names[4])],
                     [(names[2], None)],
                     [(names[1], names[2]), (names[3], names[2])]]
    assert (summary["done"], summary["failed"], summary["solved_from_neighbours"]) == (3, 2, 0)
    # a resumed continuation: the seeds finished before, their children run first
    calls = []
    records = read_jsonl(tmp_path / "out" / "results.jsonl")
    (tmp_path / "part").mkdir()
    from f1_marl.fileio import append_jsonl as add
    for r in records:
        if r["case"] in (names[0], names[4]):
            add(tmp_path / "part" / "results.jsonl", r)
    part = run_sweep(spec, tmp_path / "part", jobs=1, progress=None,
                     executor=executor_of(lambda case: True, calls))
    assert calls == [[(names[1], names[0]), (names[3], names[4])], [(names[2], names[1])]]
    assert (part["done"], part["skipped"]) == (3, 2)
    # a rerun of the finished sweep runs nothing
    calls = []
    again = run_sweep(spec, tmp_path / "out", jobs=2, progress=None,
                      executor=executor_of(lambda case: True, calls))
    assert (again["done"], again["skipped"]) == (0, 5) and calls in ([], [[]])
    with pytest.raises(SweepSpecError, match="'neighbour_starts'"):
        load_sweep(_write(tmp_path, "[sweep]\ngame = 'nash'\nneighbour_starts = 'last'\n",
                          "c.toml"))


def test_continuation_gives_a_waiting_process_a_spare_case(tmp_path):
    """A case whose parent's chain is still solving is spare work for an idle process
    once another neighbour of it is verified."""
    from f1_marl.sweep.runner import _Continuation

    spec = load_sweep(_write(tmp_path, CONTINUATION_LINE))
    n = [c.name for c in spec.cases]
    tried = set()
    cont = _Continuation(spec, list(spec.cases), {}, tried)
    assert [c.name for c in cont.first] == [n[0], n[4]] and cont.spare() is None
    ok = lambda name: {"case": name, "status": "Solve_Succeeded", "converged": True,  # noqa: E731
                       "verified": True, "solution": f"cases/{name}.npz"}
    assert [(c.name, c.start_case) for c in cont.follow(ok(n[4]))] == [(n[3], n[4])]
    assert cont.spare() is None  # n[1] and n[2] have no verified neighbour yet
    assert cont.follow(ok(n[3])) == []  # n[2]'s parent is n[1]
    spare = cont.spare()
    assert (spare.name, spare.start_case, spare.start_from) == (n[2], n[3], f"cases/{n[3]}.npz")
    assert cont.spare() is None and (n[2], n[3]) in tried
    assert cont.follow({**ok(n[0]), "verified": False}) == []  # a failed case starts nothing


def test_continuation_over_two_processes_solves_each_case_from_its_parent(tmp_path):
    """A real continuation sweep on two worker processes: the two ends from the solo
    laps, the middle case handed to the first free process once a neighbour is
    verified (its parent, or the other end if that one finishes first: a process does
    not wait when there is a spare case), from that neighbour's solution."""
    spec = load_sweep(_write(tmp_path, """
[sweep]
game = "nash"
neighbour_starts = "first"
[base]
mesh_n = 40
gap = 0.5
[grid]
B.dE_b_target = [0.0, -1.0e5, -2.0e5]
"""))
    names = [c.name for c in spec.cases]
    lines = []
    summary = run_sweep(spec, tmp_path / "out", jobs=2, progress=lines.append)
    records = {r["case"]: r for r in read_jsonl(summary["results"])}
    # Each end runs from the solo laps; one that fails there runs again from a verified
    # neighbour (which of them does depends on the local optima of this machine's path)
    assert (summary["done"], summary["failed"]) == (3, 0)
    ends = [records[n].get("start_case") for n in (names[0], names[2])]
    assert summary["solved_from_neighbours"] == 1 + sum(e is not None for e in ends)
    started = records[names[1]]["start_case"]
    assert started in (names[0], names[2])
    order = list(records)
    assert order.index(names[1]) > order.index(started)  # after the case it starts from
    assert any("continuation" in line for line in lines)


def test_a_failed_case_runs_again_from_a_verified_neighbour(tmp_path):
    """The neighbour start solves the case for real: from the neighbour's solution,
    with the case's own parameters, verified."""
    from f1_marl.ocp.solution import Solution

    spec = load_sweep(_write(tmp_path, """
[sweep]
game = "nash"
neighbour_starts = true
[base]
mesh_n = 60
gap = 0.5
[grid]
B.dE_b_target = [0.0, -2.0e5]
"""))
    first, hard = (c.name for c in spec.cases)
    calls = []
    summary = run_sweep(spec, tmp_path / "out", jobs=1, progress=None,
                        executor=_failing_first(spec, calls, run_case))
    assert calls == [(first, None), (hard, None), (hard, first)]
    assert (summary["done"], summary["failed"], summary["solved_from_neighbours"]) == (2, 0, 1)
    records = {r["case"]: r for r in read_jsonl(summary["results"])}
    assert records[hard]["verified"] is True and records[hard]["start_case"] == first
    solution = Solution.load(tmp_path / "out" / records[hard]["solution"])
    assert solution.meta["start"]["neighbour"] == first
    assert solution.cars["B"].params.dE_b_target == -2.0e5  # the case's own parameters
    # the target is a bound, E_b(S) >= E_b0 + dE_b_target: met (the equilibrium may leave
    # some energy unspent)
    assert solution.car("B").energy_summary()["dE_b"] >= -2.0e5 - 1.0
    assert solution.stats["start_s"] > 0
    # a rerun finds every case finished
    again = run_sweep(spec, tmp_path / "out", jobs=1, progress=None,
                      executor=_failing_first(spec, calls, run_case))
    assert (again["done"], again["skipped"], again["solved_from_neighbours"]) == (0, 2, 0)
    # the Ray task form: the neighbour's file travels with the task, and only the
    # case's own file comes back
    import dataclasses

    from f1_marl.distributed.sweep import solve_case_files

    started = dataclasses.replace(spec.cases[1], start_from=records[first]["solution"],
                                  start_case=first)
    record, files = solve_case_files(
        started.to_dict(), (tmp_path / "out" / records[first]["solution"]).read_bytes()
    )
    assert record["start_case"] == first and record["verified"] is True
    assert list(files) == [records[hard]["solution"]]
