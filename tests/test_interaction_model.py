"""The interaction model as data (issue 20): wake sets and their validation, the
ground-effect set against the published figures, the grip loss on the downforce share,
the collision ellipse's distance floor, the paper's model by name, the common start."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl import physics as ph
from f1_marl.errors import InvalidParameterError, ScenarioError
from f1_marl.ocp.car_solver import common_start_speed, reference_start_speed, start_values
from f1_marl.scenario import load_scenario, on_preset
from f1_marl.vehicle import (
    WAKE_CURVE_FIELDS,
    load_vehicle,
    read_vehicle_file,
    wake_set_fields,
    wake_set_names,
)

GROUND = load_vehicle("f1-2025")
PAPER = load_vehicle("f1-2025", wake_set="paper", grip_loss="envelope", collision_length_min=0.0)

#: The published downforce loss of a 2022-rules follower, nose-to-nose distance [m]:
#: Formula 1 / FIA at the 2022 car's launch (July 2021) and FIA, N. Tombazis (April
#: 2021), car lengths k at (k + 1) * 5 m as F1's release converts them (docs/spec.md).
PUBLISHED_2022 = [(10.0, 0.18), (20.0, 0.04), (10.0, 0.14), (20.0, 0.06), (40.0, 0.02)]


def test_presets_carry_the_ground_effect_set_and_paper_is_a_switch():
    assert wake_set_names() == ["ground-effect", "paper"]
    for preset in ("f1-2025", "f1-2026"):
        p = load_vehicle(preset)
        assert (p.wake_set, p.wake_gap, p.grip_loss) == ("ground-effect", "distance", "downforce")
        assert p.collision_length_min > 5.0
    # the paper's set restores today's model bit for bit: every curve field as before
    paper = load_vehicle(wake_set="paper")
    for name, value in wake_set_fields("paper").items():
        assert getattr(paper, name) == value
    assert paper.wake_gap == "time"


@pytest.mark.parametrize("speed", [30.0, 55.0, 80.0])
def test_ground_effect_wake_within_003_of_every_published_point(speed):
    """The longitudinal downforce curve straight behind (y_gap = 0), at the published
    distances, whatever the speed: the set takes the distance t_gap * v."""
    for distance, loss in PUBLISHED_2022:
        _, c_z = ph.wake_factors(distance / speed, 0.0, GROUND, v=speed)
        assert abs(c_z - loss) <= 0.03, (distance, loss, c_z)


def test_ground_effect_downforce_loss_is_a_fraction_of_the_papers():
    # at 10 m and 80 m/s (0.125 s): the old cars lose about half their downforce
    _, old = ph.wake_factors(10.0 / 80.0, 0.0, PAPER)
    _, new = ph.wake_factors(10.0 / 80.0, 0.0, GROUND, v=80.0)
    assert old > 0.45 and new < 0.2
    # ahead of the other car: nothing, exactly
    assert ph.wake_factors(-10.0 / 80.0, 0.0, GROUND, v=80.0) == (0.0, 0.0)


def test_a_distance_set_needs_the_speed():
    with pytest.raises(ValueError, match="speed v"):
        ph.wake_factors(0.2, 0.0, GROUND)
    with pytest.raises(ValueError, match="speed v"):
        ph.collision_margin(0.2, 0.0, GROUND)


def _write(tmp_path, wake_table: str, extra_vehicle: str = ""):
    base = (load_vehicle.__globals__["PRESET_DIR"] / "f1-2025.toml").read_text()
    base = base[: base.index("[wake]")]
    if extra_vehicle:  # a field of the preset given another value: drop the preset's line
        key = extra_vehicle.split("=")[0].strip()
        base = "\n".join(
            line for line in base.splitlines() if not line.startswith(key + " ")
        ) + "\n"
    text = base.replace("[vehicle]\n", "[vehicle]\n" + extra_vehicle, 1) + wake_table
    path = tmp_path / "car.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "table, extra, match",
    [
        ('[wake]\nset = "f1-1950"\n', "", "unknown wake set 'f1-1950'"),
        ('[wake]\ngap = "time"\n', "", "missing"),
        ('[wake]\nset = "paper"\ncolour = 3\n', "", "unknown key"),
        ('[wake]\nset = "paper"\ngap = "laps"\n', "", "wake_gap"),
        (
            '[wake]\nset = "paper"\ndown_long = { t0 = 0.3, t1 = 0.2, A = 0.5, b = 1.0, c = 0.1 }\n',
            "",
            "t0 < t1",
        ),
        (
            '[wake]\nset = "paper"\ndown_long = { t0 = -0.1, t1 = 0.2, A = 2.5, b = 1.0, c = 0.1 }\n',
            "",
            "below 1",
        ),
        (
            '[wake]\nset = "paper"\ndrag_long = { t0 = -0.1, t1 = 0.2, A = 0.5, b = -1.0, c = 0.0 }\n',
            "",
            "fades far behind",
        ),
        ('[wake]\nset = "paper"\ndrag_lat = { w = 1.5, s1 = 0.3, s2 = 1.2 }\n', "", "0 <= w <= 1"),
        ('[wake]\nset = "paper"\ndrag_lat = { w = 0.5, s1 = 0.3 }\n', "", "exactly"),
        ('[wake]\nset = "paper"\n', 'wake_gap = "time"\n', "given twice"),
        ('[wake]\nset = "paper"\n', 'grip_loss = "tyres"\n', "grip_loss"),
        ('[wake]\nset = "paper"\n', "collision_length_min = -1.0\n", "collision_length_min"),
    ],
)
def test_bad_wake_tables_are_refused_with_the_file_and_field(tmp_path, table, extra, match):
    path = _write(tmp_path, table, extra)
    with pytest.raises(InvalidParameterError, match=match) as info:
        read_vehicle_file(path)
    assert str(path) in str(info.value) or "override" in str(info.value)


def test_a_custom_wake_table_and_overrides_label_the_set():
    p = GROUND.replace(wake_down_long_A=0.3)
    assert p.wake_set == "custom" and p.wake_down_long_A == 0.3
    back = p.replace(wake_set="ground-effect")
    assert back == GROUND
    with pytest.raises(InvalidParameterError, match="unknown wake set"):
        GROUND.replace(wake_set="nope")
    assert len(WAKE_CURVE_FIELDS) == 16


@settings(max_examples=40, deadline=None)
@given(
    v=st.floats(10.0, 95.0),
    c_z=st.floats(0.0, 0.6),
)
def test_grip_loss_on_the_downforce_share(v, c_z):
    """"downforce": only the v^2 terms lose c_z; "envelope": the whole semi-axis. The
    downforce model never loses more grip than the paper's (mechanical grip stays)."""
    full = ph.lat_force_max(v, GROUND)
    aero = GROUND.alpha2 * v * v
    assert ph.lateral_grip(v, c_z, GROUND) == pytest.approx(full - c_z * aero, rel=1e-12)
    assert ph.lateral_grip(v, c_z, PAPER) == pytest.approx((1.0 - c_z) * full, rel=1e-12)
    assert ph.lateral_grip(v, c_z, GROUND) >= ph.lateral_grip(v, c_z, PAPER) - 1e-9
    # the ellipses: at the reduced limits the usage is exactly at the cap
    a_max = ph.lateral_grip(v, c_z, GROUND) / GROUND.m
    g_acc, g_dec = ph.envelope_margins(v, a_max, 0.0, 0.0, c_z, GROUND)
    assert abs(g_acc) < 1e-12 and abs(g_dec) < 1e-12
    a_max = ph.lateral_grip(v, c_z, PAPER) / PAPER.m
    g_acc, _ = ph.envelope_margins(v, a_max, 0.0, 0.0, c_z, PAPER)
    assert abs(g_acc) < 1e-12


@settings(max_examples=40, deadline=None)
@given(v=st.floats(6.0, 95.0))
def test_collision_floor_is_a_car_length_at_any_speed(v):
    """Straight behind, the cars are clear at a car length or more, at any speed; the
    time axis is t_gap_min where that is longer (above about 56 m/s)."""
    L = GROUND.collision_length_min
    axis = ph.collision_time_axis(GROUND, v)
    assert axis >= max(GROUND.t_gap_min, L / v) - 1e-12
    assert axis <= max(GROUND.t_gap_min, L / v) + 5 * ph.aero.COLLISION_FLOOR_EPS / 32 + 1e-12
    if L / v <= GROUND.t_gap_min - ph.aero.COLLISION_FLOOR_EPS:  # fast: exactly the paper's
        assert axis == GROUND.t_gap_min
    assert ph.collision_margin(0.99 * L / v, 0.0, GROUND, v=v) < 0  # overlapping
    assert ph.collision_margin(axis, 0.0, GROUND, v=v) == pytest.approx(0.0, abs=1e-12)
    # the paper's ellipse is in time only
    assert ph.collision_margin(0.1, 0.0, PAPER) == pytest.approx(0.0, abs=1e-12)
    assert math.isclose(ph.collision_time_axis(PAPER), 0.1)


def test_paper_model_by_name_survives_a_preset_change():
    sc = load_scenario("default", model="paper")
    assert sc.model == "paper"
    assert {c.params.wake_set for c in sc.cars} == {"paper"}
    assert {c.params.grip_loss for c in sc.cars} == {"envelope"}
    moved = on_preset(sc, "f1-2026")
    assert {c.params.wake_set for c in moved.cars} == {"paper"}
    assert {c.params.name for c in moved.cars} == {"f1-2026"}
    with pytest.raises(ScenarioError, match="model"):
        load_scenario("default", model="1950s")


def test_the_default_start_is_common_for_games_and_flying_alone():
    sc = load_scenario("default")
    assert sc.start == "common"
    assert sc.replace(cars=sc.cars[:1], start="auto").start == "flying"
    with pytest.raises(ScenarioError, match="start = 'common'"):
        sc.with_car("B", v_init=60.0)
    with pytest.raises(ScenarioError, match="start"):
        load_scenario("default", start="rolling")


@pytest.fixture(scope="module")
def compact():
    return load_scenario("default", mesh_n=40)


@settings(max_examples=15, deadline=None)
@given(
    dE=st.floats(-1.0e6, 1.0e6),
    gap=st.floats(-1.0, 1.0),
    y=st.floats(-1.0, 1.0),
)
def test_common_start_does_not_depend_on_the_other_cars_end_of_lap(compact, dE, gap, y):
    """B's energy target and start gap (what decides how its lap ends) leave the start
    speed and heading of both cars unchanged: the first car's solo flying lap's."""
    base = common_start_speed(compact)
    sc = compact.with_gap(gap).with_car("B", dE_b_target=dE, y_init=y)
    for car in ("A", "B"):
        values = start_values(sc, car)
        assert values["v0"] == base and values["phi0"] == 0.0
    assert start_values(sc, "B")["y0"] == y
    assert reference_start_speed(sc) == base


def test_env_resets_start_every_car_at_the_solvers_common_speed(compact):
    from f1_marl.env.rules import start_speeds

    v = start_speeds(compact)
    assert np.all(v == common_start_speed(compact))
    flying = compact.replace(start="flying")
    assert start_speeds(flying).shape == (2,)


SETTINGS = {
    "paper, flying start": {"model": "paper", "start": "flying"},
    "paper, common start": {"model": "paper", "start": "common"},
    "defaults": {},
    "defaults, whole-envelope grip loss": {"grip": "envelope"},
}


@pytest.mark.parametrize("setting", sorted(SETTINGS))
def test_an_equilibrium_replays_under_every_setting(setting):
    """The Nash game at N = 40 (B 0.5 s behind): the environment reproduces the
    solver's laps within 1e-6 s with every model switch (wake set, grip loss, collision
    floor, start) in the solver and the simulator alike; with the common start both
    cars cross the line at the same speed."""
    from f1_marl.env.replay import replay_solution
    from f1_marl.games.nash import solve_nash
    from f1_marl.games.options import GameOptions

    cfg = SETTINGS[setting]
    changes = {k: v for k, v in cfg.items() if k in ("model", "start")}
    sc = load_scenario("default", mesh_n=40, **changes)
    if "grip" in cfg:
        for car in sc.car_names:
            sc = sc.with_car(car, grip_loss=cfg["grip"])
    nash = solve_nash(sc, options=GameOptions(verify=False))
    assert nash.converged
    assert np.max(nash.car("B").c_z_int) > 0.0  # B drove in A's wake
    v0 = {car: nash.car(car).state("v")[0] for car in sc.car_names}
    if sc.start == "common":
        assert v0["A"] == v0["B"] == common_start_speed(sc)
    replay = replay_solution(nash)
    assert replay["max_abs_lap_time_error_s"] < 1e-6, replay
    assert replay["consistent"], replay


def test_a_sweep_file_runs_with_the_papers_model_by_set(tmp_path):
    """``f1-marl sweep --set model=paper --set start=flying``: the same study, every case
    on the paper's model and start (and a bad value named)."""
    from f1_marl.cli import _parser
    from f1_marl.errors import SweepSpecError
    from f1_marl.sweep import load_sweep

    spec_file = tmp_path / "s.toml"
    spec_file.write_text(
        '[sweep]\nname = "s"\nscenario = "default"\n[base]\nmesh_n = 40\n'
        "[grid]\ngap = [0.3, 0.5]\n"
    )
    args = _parser().parse_args(
        ["sweep", str(spec_file), "--out", str(tmp_path / "o"), "--set", "model=paper",
         "--set", "start=flying"]
    )
    spec = load_sweep(args.spec, base=dict(args.set))
    for case in spec.cases:
        sc = case.build_scenario()
        assert sc.model == "paper" and sc.start == "flying"
        assert {c.params.wake_set for c in sc.cars} == {"paper"}
    plain = load_sweep(spec_file)
    assert {case.build_scenario().start for case in plain.cases} == {"common"}
    with pytest.raises(SweepSpecError, match="model"):
        load_sweep(spec_file, base={"model": "1950s"})


def test_a_fixed_start_inside_the_collision_ellipse_is_refused():
    from f1_marl.ocp.car_solver import CarSolver

    sc = load_scenario("default", mesh_n=40).with_car("B", t_init=0.05)
    with pytest.raises(ScenarioError, match="start inside each other's collision ellipse"):
        CarSolver(sc, "B", others=["A"])
    # side by side, a car width apart: clear
    CarSolver(sc.with_car("B", y_init=2.5), "B", others=["A"])


def test_another_track_takes_its_own_mesh_rule():
    """envs/default.toml's mesh size is the compact track's; a scenario moved to another
    track without a mesh size takes that track's rule, with one the given size."""
    default = load_scenario("default")
    assert default.mesh_n == 300
    assert load_scenario("default", track="oval").mesh_n is None
    assert load_scenario("default", track="oval", mesh_n=120).mesh_n == 120
    assert load_scenario(default, mesh_n=80).mesh_n == 80
