"""The f1-2026 preset and the model features it needs (issue 13): the smooth MGU-K
derating against the exact rule, the recovery budget, the 4 MJ window, the aero zones,
the override switch, and the 2025 problem left as it was."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl._paths import data_dir
from f1_marl.cli import main
from f1_marl.games.single import solve_single
from f1_marl.ocp.transcription import build_agent_problem, interval_function
from f1_marl.physics import CA
from f1_marl.physics.aero_modes import (
    aero_mask,
    aero_modes_active,
    mode_params,
    straight_mode_mask,
    zone_mask,
)
from f1_marl.physics.deployment import (
    deploy_cap,
    deploy_cap_exact,
    derating_active,
    kmh,
    with_override,
)
from f1_marl.physics.powertrain import mguk_dc_power
from f1_marl.scenario import load_scenario, on_preset
from f1_marl.vehicle import (
    NEW_FIELD_DEFAULTS,
    WAKE_CURVE_FIELDS,
    load_vehicle,
    vehicle_from_dict,
)

P26 = load_vehicle("f1-2026")
P25 = load_vehicle("f1-2025")


def test_exact_rule_is_the_regulation_curve():
    # 350 kW to 290 km/h, 1800 - 5 v to 340 km/h, 6900 - 20 v to 345 km/h, 0 above.
    for v_kmh, kw in [
        (100, 350),
        (290, 350),
        (300, 300),
        (340, 100),
        (342, 60),
        (345, 0),
        (360, 0),
    ]:
        assert deploy_cap_exact(kmh(v_kmh), P26) == pytest.approx(kw * 1e3, abs=1e-6)
    over = with_override(P26)  # 7100 - 20 v, 350 kW to 337.5 km/h, 0 at 355 km/h
    for v_kmh, kw in [(300, 350), (337.5, 350), (350, 100), (355, 0)]:
        assert deploy_cap_exact(kmh(v_kmh), over) == pytest.approx(kw * 1e3, abs=1e-6)


@settings(max_examples=300, deadline=None)
@given(v=st.floats(0.0, 150.0), override=st.booleans())
def test_smooth_derating_within_its_stated_error(v, override):
    p = with_override(P26) if override else P26
    exact = float(deploy_cap_exact(v, p))
    smooth = float(deploy_cap(v, p))
    eps = p.derate_eps
    assert exact - eps - 1e-6 <= smooth <= exact + 0.5 * eps + 1e-6
    f = ca.Function("cap", [x := ca.SX.sym("v")], [deploy_cap(x, p, CA)])
    assert float(f(v)) == pytest.approx(smooth, rel=1e-12, abs=1e-6)  # one function


def test_smooth_derating_exact_away_from_the_kinks():
    for v_kmh, kw in [(200, 350), (250, 350), (315, 225), (330, 150), (350, 0), (400, 0)]:
        assert float(deploy_cap(kmh(v_kmh), P26)) == pytest.approx(kw * 1e3, abs=300.0)


def test_2025_problem_builds_nothing_new():
    assert not derating_active(P25) and not aero_modes_active(P25)
    f = interval_function(P25)
    assert f.n_in() == 8 and f.size1_out(1) == 5
    problem = build_agent_problem(load_scenario("default", mesh_n=60).mesh(), P25)
    assert "mguk_derating" not in [b.name for b in problem.g_blocks]
    # the 2026 fields off; the interaction fields are the preset's (ground-effect)
    interaction = {"grip_loss", "collision_length_min", "wake_set", "wake_gap",
                   *WAKE_CURVE_FIELDS}
    rules_2026 = {k: v for k, v in NEW_FIELD_DEFAULTS.items() if k not in interaction}
    assert {k: getattr(P25, k) for k in rules_2026} == rules_2026


def test_stored_params_without_the_new_fields_load_as_2025():
    """A solution stored before the 2026 fields and the interaction fields existed
    loads as the 2025 car with the paper's interaction model (its model then)."""
    old = {k: v for k, v in P25.as_dict().items() if k not in NEW_FIELD_DEFAULTS}
    paper = P25.replace(wake_set="paper", grip_loss="envelope", collision_length_min=0.0)
    assert vehicle_from_dict(old, source="old solution") == paper


def test_mode_params_blend_the_coefficients():
    straight = mode_params(P26, 1.0)
    assert straight.c_d1 == pytest.approx(P26.c_d1 * P26.straight_drag_ratio)
    assert straight.alpha2 == pytest.approx(P26.alpha2 * P26.straight_downforce_ratio)
    assert straight.alpha0 == P26.alpha0
    assert mode_params(P26, 0.0).c_d1 == P26.c_d1


def test_aero_zone_rule():
    ds = np.full(100, 10.0)  # a 1 km lap of 10 m intervals
    curvature = np.full(100, 0.02)
    curvature[:10] = 0.0  # 100 m straight after the line ...
    curvature[-30:] = 0.0  # ... joined with the 300 m before it: one 400 m straight
    curvature[40:60] = 0.001  # a 200 m straight: shorter than 250 m, no zone
    mask = straight_mode_mask(ds, curvature, P26)
    # the 400 m straight is a zone but its last 150 m: intervals 70..94 (250 m)
    assert mask.sum() == 25 and mask[70:95].all() and not mask[95:].any()
    assert not mask[40:60].any() and not mask[:10].any()


@pytest.fixture(scope="module")
def speedway_2026():
    scenario = on_preset(load_scenario("default", track="speedway", mesh_n=150), "f1-2026")
    return scenario, solve_single(scenario, "A")


def test_2026_lap_respects_derating_recovery_and_window(speedway_2026):
    scenario, sol = speedway_2026
    car = sol.cars["A"]
    v = car.state("v")[:-1]
    P_kdc = mguk_dc_power(car.control("P_k"), P26)
    assert v.max() * 3.6 > 300.0  # the derating acts on this track
    slack = 0.5 * P26.derate_eps + 1.0
    assert np.all(P_kdc <= deploy_cap_exact(v, P26) + slack)
    assert np.all(P_kdc >= P26.P_kdc_min - 1.0)  # 350 kW harvest limit
    # recovery budget: the 8.5 MJ per lap, no limit on deployment
    assert car.state("E_K2ES")[-1] <= P26.E_K2ES_max + 10.0
    # the 4 MJ window: the store stays in its band [0, E_b_max]
    E_b = car.state("E_b")
    assert E_b.min() >= -1.0 and E_b.max() <= P26.E_b_max + 1.0
    assert E_b.max() - E_b.min() <= 4.0e6 + 1.0


def test_override_switch_gives_more_power_and_recovery(speedway_2026):
    scenario, sol = speedway_2026
    car = scenario.car("A")
    boosted = scenario.with_car(
        "A", **{k: v for k, v in with_override(car.params).as_dict().items() if k != "name"}
    )
    over = solve_single(boosted, "A")
    assert over.lap_times()["A"] < sol.lap_times()["A"]
    assert over.cars["A"].state("E_K2ES")[-1] > P26.E_K2ES_max + 1e5


def test_cli_solve_single_on_the_2026_preset(tmp_path, capsys):
    code = main(
        [
            "solve",
            "single",
            "--track",
            "compact",
            "--n",
            "120",
            "--preset",
            "f1-2026",
            "--out",
            str(tmp_path),
            "--no-plot",
            "--quiet",
            "--json",
        ]
    )
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 0 and summary["converged"]
    from f1_marl.ocp.solution import Solution

    saved = Solution.load(summary["solution"])
    assert saved.scenario.cars[0].params.name == "f1-2026"


def test_cli_refuses_an_unknown_preset(tmp_path, capsys):
    code = main(["solve", "single", "--preset", "f1-1950", "--out", str(tmp_path), "--json"])
    assert code == 1 and "f1-1950" in capsys.readouterr().out


def test_env_replays_a_2026_lap_within_1_ms(speedway_2026):
    from f1_marl.env.replay import replay_solution

    scenario, sol = speedway_2026  # derating and straight-mode zones both act here
    mesh = scenario.mesh()
    assert straight_mode_mask(mesh.ds, mesh.curvature, P26).any()
    report = replay_solution(sol)
    assert abs(report["lap_time_error_s"]) < 1e-3 and report["projections"] == 0
    assert report["consistent"]


def test_2026_scenarios_load():
    for name in ("2026-default", "2026-override"):
        scenario = load_scenario(name)
        assert {c.params.name for c in scenario.cars} == {"f1-2026"}
    over = load_scenario("2026-override").car("B").params
    assert over.derate_P1 == P26.override_P and over.E_K2ES_max == 9.0e6


def _drive_lap(env, scenario, gap_s):
    from f1_marl.drivers.policies import CenterlinePolicy

    policies = {a: CenterlinePolicy(scenario, a) for a in env.possible_agents}
    obs, infos = env.reset(seed=0, options={"start": {"A": {"t": 0.0}, "B": {"t": gap_s}}})
    seen = []
    while env.agents:
        actions = {a: policies[a](obs[a], infos[a]) for a in env.agents}
        obs, _, _, _, infos = env.step(actions)
        if "B" in infos:
            seen.append((infos["B"]["node"], infos["B"]["override"], float(obs["B"][-2])))
            assert infos["A"]["override"] is False  # nobody ahead of A within 1 s
    return seen


@pytest.mark.parametrize("gap_s, granted", [(0.5, True), (1.5, False)])
def test_override_by_the_1_s_rule_at_detection_points(gap_s, granted):
    from f1_marl.env.parallel import F1RacingEnv

    scenario = load_scenario("2026-default")
    env = F1RacingEnv(scenario, action_mode="physical")
    assert env.layout.names[-2:] == ("override", "straight_mode")
    seen = _drive_lap(env, scenario, gap_s)
    first = env.model.detection_nodes[1]  # the first detection point after the line
    before = [flag for node, flag, _ in seen if node < first]
    after = [(flag, ob) for node, flag, ob in seen if node >= first]
    assert not any(before)  # nothing granted before a detection point
    assert after[0] == (granted, float(granted))  # the verdict, in info and observation


def test_override_parameters_in_the_simulator():
    from f1_marl.physics import Control, State
    from f1_marl.sim import build_model
    from f1_marl.sim.core import MATHX, project_controls
    from f1_marl.sim.model import car_params

    model = build_model(load_scenario("2026-default"))
    x = State(v=kmh(342.0), E_f=0.0, E_b=2.0e6, t=0.0, E_K2ES=0.0, y=0.0, phi=0.0)
    u = Control(P_f=0.0, P_k=3.0e5, P_brk=0.0, P_K2ES=0.0, a_lat=0.0)
    deployed = {}
    for over in (False, True):
        p = car_params(model, 0, 1, over)
        applied, viol, _ = project_controls(x, u, 1.0, 0.0, 0.0, p, MATHX)
        deployed[over] = mguk_dc_power(applied.P_k, p)
        assert p.E_K2ES_max == P26.E_K2ES_max + (P26.override_E_K2ES_extra if over else 0.0)
    # 342 km/h: the rule allows 60 kW, the override curve 260 kW (within derate_eps)
    assert deployed[False] == pytest.approx(deploy_cap(kmh(342.0), P26), abs=1.0)
    assert deployed[True] == pytest.approx(260e3, abs=P26.derate_eps)


def test_2025_observations_keep_their_layout():
    from f1_marl.env.parallel import F1RacingEnv

    env = F1RacingEnv(load_scenario("default"))
    assert env.layout.rules == () and "override" not in env.layout.names
    assert env.model.mode_cars is None and env.model.override_cars is None


def test_batched_and_scalar_simulators_agree_under_the_2026_rules():
    from f1_marl.physics import Control
    from f1_marl.sim import build_model, scalar
    from f1_marl.sim import simulator as batched

    model = build_model(load_scenario("2026-default"))
    zone = int(np.flatnonzero(model.aero_mask[:, 0])[5])  # an interval in straight mode
    v, E_b, t = [88.0, 92.0], [2.0e6, 1.0e6], [0.0, 0.4]
    race = scalar.initial_state(model, v=v, y=[0.0, 2.0], phi=[0.0, 0.0], t=t, E_b=E_b)
    race = race._replace(node=zone)
    u = Control(P_f=8e5, P_k=3.4e5, P_brk=0.0, P_K2ES=0.0, a_lat=0.5)
    one, _ = scalar.step(model, race, [u, u])
    state = batched.initial_state(
        model, 1, v=np.array([v]), y=np.array([[0.0, 2.0]]), t=np.array([t]), E_b=np.array([E_b])
    )
    state = state._replace(node=np.array([zone]))
    many, _ = batched.step(model, state, Control(*(np.full((1, 2), c) for c in u)))
    for i in range(2):
        assert many.v[0, i] == pytest.approx(one.cars[i].v, rel=1e-12)
        assert many.E_b[0, i] == pytest.approx(one.cars[i].E_b, rel=1e-12)


def test_nash_of_two_2026_cars_converges_and_is_verified():
    from f1_marl.games.nash import solve_nash

    scenario = load_scenario("2026-default", mesh_n=60)
    nash = solve_nash(scenario)
    assert nash.converged and nash.meta["verified"]
    assert all(e < 1e-3 for e in nash.meta["exploitability_s"].values())
    laps = nash.lap_times()
    # B starts behind at A's speed: in the ground-effect wake the tow outweighs its
    # downforce loss
    assert laps["B"] < laps["A"]
    for car in nash.cars.values():  # both on the 2026 limits
        assert car.state("E_K2ES")[-1] <= P26.E_K2ES_max + 10.0
        assert np.all(
            mguk_dc_power(car.control("P_k"), P26)
            <= deploy_cap_exact(car.state("v")[:-1], P26) + 0.5 * P26.derate_eps + 1.0
        )


def test_recovery_budget_binds_when_tight():
    # the compact track's free lap harvests about 5.7 MJ: a 3 MJ budget binds
    scenario = on_preset(load_scenario("default", mesh_n=120), "f1-2026")
    free = solve_single(scenario, "A")
    tight = solve_single(scenario.with_car("A", E_K2ES_max=3.0e6), "A")
    harvest = {}
    for key, sol in (("free", free), ("tight", tight)):
        car = sol.cars["A"]
        P_kdc = mguk_dc_power(car.control("P_k"), P26)
        harvest[key] = -np.sum(np.minimum(P_kdc, 0.0) * np.diff(car.state("t")))
        assert harvest[key] <= car.state("E_K2ES")[-1] + 10.0  # every harvested J counted
    assert harvest["free"] > 4.0e6 and harvest["tight"] <= 3.0e6 + 10.0
    car = free.cars["A"]  # no deployment limit per lap: more than the old 4 MJ
    P_kdc = mguk_dc_power(car.control("P_k"), P26)
    assert np.sum(np.maximum(P_kdc, 0.0) * np.diff(car.state("t"))) > 4.0e6
    assert tight.cars["A"].state("E_K2ES")[-1] == pytest.approx(3.0e6, abs=10.0)
    assert tight.lap_times()["A"] > free.lap_times()["A"] + 0.01


# --- explicit straight-mode zones (scenario [aero] table, track file [aero] table) ---

_ZONES = [[0.0, 850.0], [1900.0, 2400.0]]


def _scenario_file(tmp_path, aero: str) -> str:
    text = (data_dir("envs") / "2026-default.toml").read_text() + "\n[aero]\n" + aero + "\n"
    path = tmp_path / "zones.toml"
    path.write_text(text)
    return str(path)


def test_scenario_zones_set_the_mask_of_solver_and_env(tmp_path):
    from f1_marl.env.replay import replay_solution
    from f1_marl.scenario import scenario_from_dict, scenario_to_dict
    from f1_marl.sim import build_model

    path = _scenario_file(tmp_path, f"straight_zones = {_ZONES}")
    scenario = load_scenario(path, mesh_n=120)
    mesh = scenario.mesh()
    assert mesh.straight_zones == tuple(map(tuple, _ZONES))
    mask = zone_mask(mesh.s, _ZONES)
    mid = 0.5 * (mesh.s[:-1] + mesh.s[1:])
    assert mask[mid < 850.0].all() and not mask[(mid > 850.0) & (mid < 1900.0)].any()
    assert not np.array_equal(mask, straight_mode_mask(mesh.ds, mesh.curvature, P26))
    model = build_model(scenario)
    assert np.array_equal(model.aero_mask[:, 0], mask) and np.array_equal(
        aero_mask(mesh, P26), mask
    )
    assert model.detection_nodes == (0, int(np.flatnonzero(mid > 1900.0)[0]))
    assert scenario_from_dict(scenario_to_dict(scenario)).straight_zones == mesh.straight_zones
    # the NLP reads the same mask: the env replays the solved lap within 1 ms
    report = replay_solution(solve_single(scenario, "A"))
    assert abs(report["lap_time_error_s"]) < 1e-3 and report["consistent"]


@pytest.mark.parametrize(
    "aero, message",
    [
        ("straight_zones = [[900.0, 1000.0], [0.0, 850.0]]", "increasing order"),
        ("straight_zones = [[0.0, 850.0], [800.0, 1000.0]]", "without overlap"),
        ("straight_zones = [[500.0, 400.0]]", "s_start < s_end"),
        ("straight_zones = [[-1.0, 400.0]]", "0 <= s_start"),
        ("straight_zones = [[0.0, 400.0, 500.0]]", "pair"),
        ('straight_zones = "main straight"', "must be a list of"),
        ("zones = [[0.0, 400.0]]", "one field 'straight_zones'"),
    ],
)
def test_bad_scenario_zones_are_refused_naming_file_and_field(tmp_path, aero, message):
    from f1_marl.errors import ScenarioError

    path = _scenario_file(tmp_path, aero)
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(path)
    assert path in str(err.value) and "[aero]" in str(err.value)


def test_scenario_zones_beyond_the_lap_are_refused(tmp_path):
    from f1_marl.errors import ScenarioError

    scenario = load_scenario(_scenario_file(tmp_path, "straight_zones = [[0.0, 3000.0]]"))
    with pytest.raises(ScenarioError, match="'straight_zones' zone 0 .* beyond the lap length"):
        scenario.mesh()


def test_track_file_zones_and_the_scenario_taking_precedence(tmp_path):
    from f1_marl.errors import TrackFormatError
    from f1_marl.track import load_track

    compact = (data_dir("tracks") / "compact.toml").read_text()
    path = tmp_path / "zoned.toml"
    path.write_text(compact + "\n[aero]\nstraight_zones = [[100.0, 900.0]]\n")
    track = load_track(str(path))
    assert track.straight_zones == ((100.0, 900.0),)
    scenario = on_preset(load_scenario("default", track=str(path), mesh_n=120), "f1-2026")
    mesh = scenario.mesh()
    assert np.array_equal(aero_mask(mesh, P26), zone_mask(mesh.s, [[100.0, 900.0]]))
    own = scenario.replace(straight_zones=((0.0, 500.0),)).mesh()
    assert np.array_equal(aero_mask(own, P26), zone_mask(own.s, [[0.0, 500.0]]))
    path.write_text(compact + "\n[aero]\nstraight_zones = [[100.0, 9000.0]]\n")
    with pytest.raises(TrackFormatError, match="zoned.toml: \\[aero\\]: field 'straight_zones'"):
        load_track(str(path))


# --- the override rule in both envs ---


def _fixed_start_2026(gap_s: float):
    scenario = load_scenario("2026-default").with_car("B", t_init=gap_s)
    for car in ("A", "B"):
        scenario = scenario.with_car(car, t_init_range=None, y_init_range=None, E_b0_range=None)
    return scenario


@pytest.mark.parametrize("gap_s, granted", [(0.5, True), (1.5, False)])
def test_batched_and_parallel_envs_grant_the_same_override(gap_s, granted):
    from f1_marl.env.parallel import F1RacingEnv
    from f1_marl.env.vec_env import F1VecEnv

    scenario = _fixed_start_2026(gap_s)
    # collisions penalized, not ending the race: at the common start's equal speeds and
    # equal actions B, in A's tow, reaches A (a collision within 130 steps otherwise)
    env = F1RacingEnv(scenario, track_limits="wall", collisions="penalize")
    vec = F1VecEnv(scenario, 1, track_limits="wall", collisions="penalize")
    obs, _ = env.reset(seed=0)
    vobs = vec.reset()
    action = np.array([0.6, 1.0, -1.0, 0.0])  # normalized: part throttle, full MGU-K
    steps = flagged = 0
    while True:
        obs, _, _, _, infos = env.step({a: action for a in env.agents})
        vobs, _, dones, vinfos = vec.step(np.stack([action, action]))
        if dones[0]:
            break
        steps += 1
        assert np.allclose(vobs, np.stack([obs["A"], obs["B"]]), rtol=0.0, atol=1e-6)
        assert vobs[1, -2] == float(infos["B"]["override"]) and vobs[0, -2] == 0.0
        flagged += infos["B"]["override"]
    assert steps > 400 and (flagged > 100) == granted and (flagged == 0 or granted)
    for i, car in enumerate(("A", "B")):  # the same end (B in override reaches A), times
        assert vinfos[i]["retired"] == infos[car]["retired"]
        assert vinfos[i]["finished"] == infos[car]["finished"]
        race_time = env._race.cars[i].t - scenario.car(car).t_init
        assert vinfos[i]["race_time"] == pytest.approx(race_time, abs=1e-6)


def test_override_changes_the_batched_step():
    from f1_marl.physics import Control
    from f1_marl.sim import build_model
    from f1_marl.sim import simulator as batched

    model = build_model(load_scenario("2026-default"))
    state = batched.initial_state(model, 2, v=kmh(342.0))
    u = Control(*(np.full((2, 2), c) for c in (0.0, 3.0e5, 0.0, 0.0, 0.0)))
    flags = np.array([[False, False], [False, True]])
    _, report = batched.step(model, state, u, override=flags)
    P_kdc = mguk_dc_power(report.controls.P_k, P26)
    # 342 km/h: the rule allows 60 kW, the override curve 260 kW (within derate_eps)
    assert np.allclose(P_kdc[0], deploy_cap(kmh(342.0), P26), atol=1.0)
    assert P_kdc[1, 0] == pytest.approx(P_kdc[0, 0]) and abs(P_kdc[1, 1] - 260e3) < P26.derate_eps
