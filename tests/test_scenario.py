"""Scenarios: the shipped files, overrides, serialization, and clear errors."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl.errors import ScenarioError
from f1_marl.scenario import (
    load_scenario,
    scenario_from_dict,
    scenario_names,
    scenario_to_dict,
)

GOOD = """
[scenario]
name = "duel"
track = "oval"
mesh_n = 80
wake = true
collision = false

[[car]]
name = "A"
t_init = 0.0

[[car]]
name = "B"
t_init = 0.4
dE_b_target = -1.0e6
t_init_range = [0.2, 0.6]
"""


def test_default_scenario():
    scenario = load_scenario()
    assert "default" in scenario_names()
    assert scenario.car_names == ("A", "B")
    assert scenario.track_name == "compact" and scenario.mesh_n == 300
    assert scenario.car("B").t_init == 0.5 and scenario.car("A").t_init == 0.0
    assert scenario.mesh().n == 300  # envs/default.toml (the track's rule gives 430)
    assert scenario.start == "common" and scenario.model == "preset"
    with pytest.raises(ScenarioError, match="no car named 'C'"):
        scenario.car("C")


def test_file_overrides_and_round_trip(tmp_path):
    path = tmp_path / "duel.toml"
    path.write_text(GOOD)
    scenario = load_scenario(path, mesh_n=60)
    assert scenario.name == "duel" and scenario.mesh_n == 60 and scenario.collision is False
    b = scenario.car("B")
    assert b.params.dE_b_target == -1.0e6 and b.t_init_range == (0.2, 0.6)
    changed = scenario.with_car("B", t_init=0.7, m=900.0)
    assert changed.car("B").t_init == 0.7 and changed.car("B").params.m == 900.0
    assert scenario.car("B").t_init == 0.4  # the original is unchanged
    assert scenario_from_dict(scenario_to_dict(changed)) == changed
    assert load_scenario(path, track="speedway").track_name == "speedway"


@pytest.mark.parametrize(
    "text, message",
    [
        (GOOD.replace("wake = true", "wake = 1"), r"field 'wake' must be true or false"),
        (GOOD.replace("mesh_n = 80", "mesh_n = 5"), r"field 'mesh_n'"),
        (GOOD.replace("wake = true", "wakes = true"), r"unknown field\(s\) \['wakes'\]"),
        (GOOD.replace('name = "B"', 'name = "A"'), r"car names must be unique"),
        (GOOD.replace("t_init = 0.4", 't_init = "soon"'), r"car 2 \(B\): field 't_init'"),
        (GOOD.replace("[0.2, 0.6]", "[0.6, 0.2]"), r"field 't_init_range' must have low <= high"),
        (GOOD.replace("dE_b_target = -1.0e6", "c_d1 = -1.0"), r"car 2 \(B\).*'c_d1' must be >= 0"),
        (
            GOOD.replace("dE_b_target = -1.0e6", "mass = 800"),
            r"car 2 \(B\).*unknown vehicle parameter",
        ),
        (GOOD.replace("collision = false", 'start = "rolling"'), r"field 'start' must be one of"),
        ("[scenario]\nname = 'x'\n", r"needs at least one \[\[car\]\] table"),
        (GOOD + "\n[extra]\na = 1\n", r"unknown table\(s\) \['extra'\]"),
        ("[scenario\n", r"not valid TOML"),
        (  # the battery target beyond a full battery: found at load, not after 167 iterations
            GOOD.replace("dE_b_target = -1.0e6", "dE_b_target = 3.0e6"),
            r"car 2 \(B\).*'E_b0' \(2e\+06 J\) \+ 'dE_b_target' \(3e\+06 J\).*full battery",
        ),
        (  # no harvest, auxiliaries draining: a charge-sustaining lap cannot exist
            GOOD.replace("dE_b_target = -1.0e6", "E_K2ES_max = 0.0"),
            r"car 2 \(B\).*'dE_b_target' \(0 J\) is out of reach.*'E_K2ES_max' \(0 J\)",
        ),
        (
            GOOD.replace("t_init_range = [0.2, 0.6]", "E_b0_range = [0.5e6, 1.5e6]"),
            r"car 2 \(B\): field 'E_b0_range' \[500000, 1.5e\+06\] J",
        ),
    ],
)
def test_bad_files_name_the_file_and_field(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=message) as info:
        load_scenario(path)
    assert "bad.toml" in str(info.value)


def test_bad_names_and_overrides(tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario 'nope'"):
        load_scenario("nope")
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match="cannot override"):
        load_scenario(laps=3)
    with pytest.raises(ScenarioError, match="mesh_n"):
        load_scenario(mesh_n=3)
    with pytest.raises(ScenarioError, match="car 'B'.*'m' must be > 0"):
        load_scenario().with_car("B", m=-1.0)


def test_battery_targets_outside_the_window_name_car_field_and_values():
    scenario = load_scenario()
    with pytest.raises(ScenarioError, match=r"car 'B'.*= 5e\+06 J.*\[0, E_b_max = 4e\+06 J\]"):
        scenario.with_car("B", dE_b_target=3.0e6)
    with pytest.raises(ScenarioError, match=r"car 'B'.*= -1e\+06 J.*silently slack"):
        scenario.with_car("B", dE_b_target=-3.0e6)
    with pytest.raises(ScenarioError, match=r"car 'A'.*'E_b0_range'"):
        scenario.with_car("A", dE_b_target=1.9e6)  # E_b0 2 MJ fits, the range's 2.2 MJ not
    # a target the harvest limit allows is kept
    assert (
        scenario.with_car("B", E_K2ES_max=0.0, dE_b_target=-1.0e6).car("B").params.E_K2ES_max == 0
    )


@settings(max_examples=40, deadline=None)
@given(
    gap=st.floats(-3.0, 3.0, allow_nan=False),
    n=st.integers(2, 4),
    first=st.floats(-5.0, 5.0, allow_nan=False),
)
def test_with_gap_spaces_the_cars_and_keeps_the_earliest_start(gap, n, first):
    from dataclasses import replace

    base = load_scenario("default")
    spec = base.car("B")
    cars = (replace(base.car("A"), t_init=first), spec) + tuple(
        replace(spec, name=f"C{i}") for i in range(n - 2)
    )
    sc = base.replace(cars=cars).with_gap(gap)
    times = [c.t_init for c in sc.cars]
    assert min(times) == pytest.approx(first, abs=1e-12)
    for a, b in zip(times, times[1:], strict=False):
        assert b - a == pytest.approx(gap, abs=1e-9)
    mirrored = base.replace(cars=cars).with_gap(-gap)
    assert [c.t_init for c in mirrored.cars][::-1] == pytest.approx(times, abs=1e-9)


@pytest.mark.parametrize("gap", [float("nan"), float("inf"), "0.5", True])
def test_with_gap_rejects_what_is_not_a_finite_number(gap):
    with pytest.raises(ScenarioError, match="gap"):
        load_scenario("default").with_gap(gap)
