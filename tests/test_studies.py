"""Case-study code: overtakes from the time gap (constructed gaps, property tests and a
coarse-mesh game where B overtakes), the wake split against what the solver stored,
the situations on the stored default equilibrium, and the study reports and figures
from a sweep folder."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl.fileio import append_jsonl
from f1_marl.ocp.solution import Solution
from f1_marl.studies import find_overtakes, find_situations, last_overtake, wake_split
from f1_marl.studies import figures, report
from f1_marl.sweep import load_sweep, run_sweep
from f1_marl.sweep.execute import solution_figures

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "baselines" / "nash.npz"


def test_overtakes_interpolated_on_s():
    s = np.array([0.0, 100.0, 200.0, 300.0, 400.0, 500.0])
    t_gap = np.array([0.3, 0.1, -0.3, -0.1, 0.1, -0.2])
    found = find_overtakes(s, t_gap)
    assert [o.by for o in found] == ["B", "A", "B"]
    assert [o.passed for o in found] == ["A", "B", "A"]
    assert found[0].s == pytest.approx(125.0) and found[1].s == pytest.approx(350.0)
    assert found[2].s == pytest.approx(400.0 + 100.0 / 3.0)
    assert last_overtake(found, "B").s == pytest.approx(found[2].s)
    assert last_overtake(found, "A").s == pytest.approx(350.0)


def test_no_overtake_and_side_by_side_zeros():
    s = np.linspace(0.0, 1000.0, 11)
    assert find_overtakes(s, np.full(11, 0.4)) == []
    assert last_overtake([], "B") is None
    gap = np.array([0.2, 0.1, 0.0, 0.0, -0.1, -0.2, -0.1, 0.0, -0.1, -0.2, -0.3])
    found = find_overtakes(s, gap)  # a touch of zero without a change is no overtake
    assert len(found) == 1 and found[0].by == "B" and found[0].s == pytest.approx(200.0)


def test_overtakes_refuse_bad_input():
    with pytest.raises(ValueError, match="same length"):
        find_overtakes(np.arange(3.0), np.arange(4.0))
    with pytest.raises(ValueError, match="increasing"):
        find_overtakes(np.array([0.0, 2.0, 1.0]), np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        find_overtakes(np.arange(3.0), np.array([0.1, np.nan, 0.2]))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=2, max_size=40),
       st.floats(1.0, 50.0))
def test_overtakes_are_the_sign_changes(gaps, step):
    t_gap = np.array(gaps)
    s = step * np.arange(t_gap.size)
    found = find_overtakes(s, t_gap)
    signs = np.sign(t_gap[t_gap != 0.0])
    assert len(found) == int(np.sum(signs[1:] != signs[:-1]))
    for a, b in zip(found[:-1], found[1:], strict=False):
        assert a.by != b.by and a.s <= b.s  # passes alternate, in driving order
    for o in found:
        assert s[0] <= o.s <= s[-1]
        assert abs(np.interp(o.s, s, t_gap)) <= 1e-9 or np.any(t_gap == 0.0)


def test_wake_split_is_what_the_solver_stored():
    sol = Solution.load(BASELINE)
    split = wake_split(sol, "B", "A")
    assert np.allclose(split.c_x, sol.car("B").c_x_int, atol=1e-12)
    assert np.allclose(split.c_z, sol.car("B").c_z_int, atol=1e-12)
    # the car ahead feels (almost) no wake. The stored Nash is a fixed point of the best
    # responses: A's stored wake is from B's trajectory before B's last answer, which
    # moved B by less than the fixed point's tolerance (1e-8 here, not 1e-16)
    ahead = wake_split(sol, "A", "B")
    assert np.allclose(ahead.c_x, sol.car("A").c_x_int, atol=1e-6)
    assert np.max(ahead.c_x) < 1e-3


def test_situations_on_the_stored_default_equilibrium():
    sol = Solution.load(BASELINE)
    slow, straight, fast = find_situations(sol)
    assert (slow.kind, straight.kind, fast.kind) == ("slow corner", "straight",
                                                     "high-speed corner")
    mesh = sol.scenario.mesh()
    v_b = sol.car("B").state("v")
    # found, not given: the slow corner holds the lap's slowest point of B, the straight
    # is the longest, and the high-speed corner is taken faster than the slow one
    assert slow.v == pytest.approx(v_b.min())
    assert max(r.length for r in mesh.straights()) == pytest.approx(
        sum(b - a for a, b in straight.spans))
    assert fast.v > slow.v + 20.0
    # the paper's pattern: B leaves the line in the slow corner (downforce recovered)
    # and stays in the wake on the straight (drag reduced; with the ground-effect wake
    # there is little downforce to lose there)
    w_car = sol.car("B").params.w_car
    assert abs(slow.wake["y_gap_m"]) > 0.5 * w_car and slow.wake["down_lat"] < 0.05
    assert abs(straight.wake["y_gap_m"]) < 0.5 and straight.wake["C_x_int"] > 0.1
    assert straight.wake["C_z_int"] < 0.05


# A coarse-mesh game where B, with 1.5 MJ more battery energy, overtakes: iterated best
# response, N = 60, with the paper's model and flying start (the study machinery is
# tested, not the model; with the final defaults this case's IBR did not reach a fixed
# point in its sweeps, 231 s) (a fixed point in 6 sweeps, 14 s; at N = 40 B's lap drifted by 2 ms
# a sweep and IBR ended at max_sweeps; the verified KKT Nash of this case takes 83 s).
OVERTAKE = """
[sweep]
name = "overtake-test"
game = "ibr"
verify = false
[base]
mesh_n = 60
model = "paper"
start = "flying"
[[case]]
name = "energy"
gap = 0.1
B.dE_b_target = -1.5e6
"""
STORED = {"nash": ("nash", None), "stackelberg_A_leads": ("stackelberg", "A"),
          "stackelberg_B_leads": ("stackelberg", "B")}


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    """A sweep folder: the stored default equilibria (B behind) as records, and the
    coarse overtake case run by the sweep runner."""
    folder = tmp_path_factory.mktemp("study")
    out = folder / "out"
    spec_path = folder / "overtake.toml"
    spec_path.write_text(OVERTAKE)
    # the sweep first: a sweep refuses a folder whose records hold cases it does not have
    summary = run_sweep(load_sweep(spec_path), out, jobs=1, progress=None)
    assert (summary["done"], summary["failed"]) == (1, 0), json.dumps(summary)
    for stem in STORED:
        sol = Solution.load(ROOT / "baselines" / f"{stem}.npz")
        path = sol.save(out / "cases" / f"{stem}.npz")
        append_jsonl(out / "results.jsonl", {
            "case": stem, "game": sol.kind, "leader": sol.meta.get("leader"),
            "solution": str(path.relative_to(out)), **solution_figures(sol, 1e-3)})
    return out


def test_mirror_error_of_swapped_cars():
    sol = Solution.load(BASELINE)
    swapped = dataclasses.replace(
        sol, cars={"A": dataclasses.replace(sol.car("B"), name="A"),
                   "B": dataclasses.replace(sol.car("A"), name="B")})
    assert report.mirror_error(sol, swapped) == 0.0
    assert report.mirror_error(sol, sol) > 0.5  # B starts 0.5 s behind: not a mirror


def test_coarse_game_where_b_overtakes(study_dir):
    data = report.energy_study(study_dir)
    energy = next(c for c in data["cases"] if c["case"] == "energy")
    assert energy["dE_b_target_B_J"] == -1.5e6
    assert energy["last_overtake_s"] is not None and energy["B_finishes_ahead"]
    assert energy["overtakes"][-1]["by"] == "B"
    sol = Solution.load(study_dir / "cases" / "energy.npz")
    t_gap, _ = sol.gap("B", "A")
    assert abs(np.interp(energy["last_overtake_s"], sol.s, t_gap)) < 1e-9
    behind = next(c for c in data["cases"] if c["case"] == "nash")
    assert behind["last_overtake_s"] is None and not behind["B_finishes_ahead"]
    assert data["not_converged"] == []
    figures.plot_overtakes(sol.scenario.mesh().track, data["cases"], study_dir / "cs3.png")
    assert (study_dir / "cs3.png").stat().st_size > 10_000


def test_games_report_and_figures(study_dir, tmp_path):
    data = report.games_study(study_dir)
    kinds = sorted((c["game"], c["leader"] or "") for c in data["cases"])
    assert kinds == [("ibr", ""), ("nash", ""), ("stackelberg", "A"), ("stackelberg", "B")]
    assert data["taxonomy"]["B behind"]["case"] in (
        "non-dominant", "dominant", "concurrent", "nonconcurrent", "stalemate")
    assert data["checks"] == {}  # no B-ahead cases here: nothing to mirror
    cs1 = report.trajectories_study(study_dir)
    assert cs1["case"] == "nash"
    assert [r["kind"] for r in cs1["situations"]] == ["slow corner", "straight",
                                                      "high-speed corner"]
    for row in cs1["situations"]:
        assert row["C_x_int"] == pytest.approx(row["drag_long"] * row["drag_lat"])
        assert set(row["paper"]) == {"y_gap_m", "C_x_int", "C_z_int"}
    sol = Solution.load(study_dir / "cases" / "nash.npz")
    figures.plot_trajectories(sol, find_situations(sol), tmp_path / "cs1.png")
    t_gap, _ = sol.gap("B", "A")
    figures.plot_gaps({"Nash": [("B behind", sol.s, t_gap, "-")]}, tmp_path / "cs2.png")
    assert (tmp_path / "cs1.png").stat().st_size > 10_000
    assert (tmp_path / "cs2.png").stat().st_size > 5_000
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_stored_case_study_1_shows_the_papers_pattern():
    """baselines/studies/trajectories.json (Nash on Catalunya, B 0.5 s behind, the final
    defaults: common start, ground-effect wake; made by scripts/case_studies.py):
    verified and replaying; B stays close behind all lap; in the middle of the straight
    in line (drag reduced, the paper's pattern) with almost no downforce lost (the
    ground-effect wake); in the slow corner it leaves A's line and gets its downforce
    back, as the paper's B does (docs/case-studies.md)."""
    data = json.loads((ROOT / "baselines" / "studies" / "trajectories.json").read_text())
    assert data["track"] == "Catalunya" and data["not_converged"] == []
    assert all(e <= 1e-3 for e in data["exploitability_s"].values())
    assert data["replay_lap_error_s"] < 1e-3
    assert data["lap_time_s"]["B"] < data["lap_time_s"]["A"]  # the tow pays
    rows = {r["kind"]: r for r in data["situations"]}
    assert set(rows) == {"slow corner", "straight", "high-speed corner"}
    slow, straight = rows["slow corner"], rows["straight"]
    assert slow["t_gap_s"] < 0.5 and abs(slow["y_gap_m"]) > 1.0
    assert slow["down_lat"] < 0.1 and slow["C_z_int"] < 0.01
    assert abs(straight["y_gap_m"]) < 0.25 and straight["C_x_int"] > 0.1
    assert straight["drag_lat"] > 0.99 and straight["C_z_int"] < 0.01
    for r in rows.values():
        assert r["C_x_int"] == pytest.approx(r["drag_long"] * r["drag_lat"])
        assert r["t_gap_s"] < 0.6  # close behind everywhere


def test_stored_case_study_2_is_mirrored_and_verified():
    """baselines/studies/games-compared.json (Catalunya, made by scripts/case_studies.py):
    a mirrored case (places, and roles, swapped; Scenario.with_gap keeps the car ahead at
    the first start time) is the same solution with the names swapped, every stored
    case's followers are verified and it replays, the stored overtakes are sign changes
    of the gap, the cases not verified are listed, not stored, and a start whose three
    games are all stored has its taxonomy."""
    data = json.loads((ROOT / "baselines" / "studies" / "games-compared.json").read_text())
    assert data["checks"]["nash_mirrored_max_error_s"] < 1e-9
    by_start = {c["start"]: c for c in data["cases"] if c["game"] == "nash"}
    for car, other in (("A", "B"), ("B", "A")):
        assert by_start["B behind"]["lap_time_s"][car] == pytest.approx(
            by_start["B ahead"]["lap_time_s"][other], abs=1e-3)
    assert len(data["cases"]) + len(data["not_converged"]) == 6
    assert not {c["case"] for c in data["cases"]} & {c["case"] for c in data["not_converged"]}
    assert all(c["replay_lap_error_s"] < 1e-3 for c in data["cases"])
    for mirrored in ("sg_leader_ahead_mirrored_max_error_s", "sg_leader_behind_mirrored_max_error_s"):
        if mirrored in data["checks"]:
            assert data["checks"][mirrored] < 1e-9
    for start in ("B behind", "B ahead"):
        games = {(c["game"], c["leader"]) for c in data["cases"] if c["start"] == start}
        if len(games) == 3:
            assert data["taxonomy"][start]["case"] in (
                "non-dominant", "dominant", "concurrent", "nonconcurrent", "stalemate")
    nash = [c for c in data["cases"] if c["game"] == "nash"]
    assert sorted(c["start"] for c in nash) == ["B ahead", "B behind"]
    for case in data["cases"]:
        followers = [c for c in "AB" if case["game"] == "nash" or c != case["leader"]]
        assert all(case["exploitability_s"][c] <= 1e-3 for c in followers), case
        ahead_at_end = case["t_gap_final_s"] < 0
        ahead_at_start = case["t_gap_init_s"] < 0
        passes = len(case["overtakes"])
        assert (passes % 2 == 1) == (ahead_at_end != ahead_at_start), case


def test_stored_case_study_3_overtakes_and_verification():
    """baselines/studies/energy-overtake.json (Monza, N = 250, the final defaults, made
    by scripts/case_studies.py from the continuation sweep of 2026-12-22, which was
    stopped with 6 of the 11 energies run, docs/case-studies.md): every stored case
    verified, its overtakes consistent with who finishes ahead, no pass in the first
    180 m (the common start: both cars at the same speed); a case solved from a
    neighbour names a grid neighbour; the cases that did not converge are listed,
    never stored as results."""
    data = json.loads((ROOT / "baselines" / "studies" / "energy-overtake.json").read_text())
    cases = data["cases"]
    assert cases and data["start_straight_s"] is not None
    stored = {c["case"] for c in cases}
    assert not stored & {c["case"] for c in data["not_converged"]}
    assert len(stored) + len(data["not_converged"]) <= 11  # of the paper's grid
    for case in cases:
        assert all(e <= 1e-3 for e in case["exploitability_s"].values()), case["case"]
        net = sum(1 if o["by"] == "B" else -1 for o in case["overtakes"])
        assert case["B_finishes_ahead"] == (net > 0), case["case"]
        assert all(o["s"] > 180.0 for o in case["overtakes"]), case["case"]
        if case["start_case"] is not None:  # a neighbour start: a grid neighbour
            started_from = float(case["start_case"].partition("=")[2])
            assert abs(started_from - case["dE_b_target_B_J"]) == pytest.approx(0.2e6)
    targets = sorted(c["dE_b_target_B_J"] for c in cases)
    assert targets == sorted(set(targets))
