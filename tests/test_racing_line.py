"""The minimum-curvature reference line, the scripted ``racingline`` driver and the RL
``"racing"`` action map (residuals around that driver)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl.drivers.policies import CenterlinePolicy
from f1_marl.drivers.policy_eval import evaluate_drivers
from f1_marl.drivers.specs import resolve_all
from f1_marl.errors import InvalidParameterError
from f1_marl.physics.powertrain import fuel_and_brake_for
from f1_marl.scenario import load_scenario
from f1_marl.track.racing_line import min_curvature_line, reference_line


@pytest.fixture(scope="module")
def compact():
    return load_scenario("default", mesh_n=200)


@settings(max_examples=8, deadline=None)
@given(margin=st.floats(0.0, 3.0))
def test_min_curvature_line_keeps_its_margin_and_bends_less(margin) -> None:
    scenario = load_scenario("default", mesh_n=120)
    mesh = scenario.mesh()
    w_car = scenario.car("A").params.w_car
    line = min_curvature_line(mesh, w_car, margin)
    y_min, y_max = mesh.y_bounds(w_car)
    assert np.all(line.y >= y_min + margin - 1e-6) and np.all(line.y <= y_max - margin + 1e-6)
    assert line.y[0] == line.y[-1] and line.kappa[0] == line.kappa[-1]  # a closed lap
    # the objective: less summed squared curvature than the centerline's own
    assert np.sum(line.kappa**2) < np.sum(line.gamma**2)
    if margin > 0.5:  # with room to move, markedly less
        assert np.sum(line.kappa**2) < 0.9 * np.sum(line.gamma**2)


def test_reference_lines_and_their_errors(compact) -> None:
    mesh = compact.mesh()
    w_car = compact.car("A").params.w_car
    centre = reference_line(mesh, w_car, "centerline")
    assert not np.any(centre.y) and not np.any(centre.phi)
    np.testing.assert_array_equal(centre.kappa, centre.gamma)
    with pytest.raises(InvalidParameterError, match="reference line must be one of"):
        reference_line(mesh, w_car, "apex")
    with pytest.raises(InvalidParameterError, match="margin_m = 9.0 m leaves no room"):
        min_curvature_line(mesh, w_car, 9.0)
    with pytest.raises(InvalidParameterError, match="margin_m must be >= 0"):
        min_curvature_line(mesh, w_car, -1.0)


def test_racingline_driver_is_faster_than_the_centerline_and_finishes(compact) -> None:
    def lap(spec: str) -> dict:
        drivers = resolve_all({"A": spec, "B": spec}, compact)
        return evaluate_drivers(drivers, compact, episodes=2, reference=False)["cars"]

    centre, racing = lap("centerline"), lap("racingline")
    for car in ("A", "B"):
        assert racing[car]["finish_rate"] == 1.0 and centre[car]["finish_rate"] == 1.0
    assert racing["A"]["mean_lap_time_s"] < centre["A"]["mean_lap_time_s"] - 2.0


def test_centerline_policy_is_the_line_it_always_was(compact) -> None:
    default = CenterlinePolicy(compact, "A")
    explicit = CenterlinePolicy(compact, "A", line="centerline", margin=0.0)
    np.testing.assert_array_equal(default.v_target, explicit.v_target)
    assert not np.any(default.reference.y)


def test_fuel_and_brake_split_of_arrays_is_the_float_split(compact) -> None:
    p = compact.car("A").params
    P_p = np.linspace(-3e6, 2e6, 41)
    P_k = np.linspace(-1.2e5, 1.2e5, 41)
    fuel, brake = fuel_and_brake_for(P_p, P_k, p, P_g_max=7e5)
    pairs = zip(P_p, P_k, strict=True)
    one = np.array([fuel_and_brake_for(float(a), float(b), p, P_g_max=7e5) for a, b in pairs])
    np.testing.assert_array_equal(fuel, one[:, 0])
    np.testing.assert_array_equal(brake, one[:, 1])


def test_racing_map_at_zero_residual_drives_the_scripted_line() -> None:
    pytest.importorskip("stable_baselines3")
    from f1_marl.env.vec_env import F1VecEnv
    from f1_marl.rl.actions import LineLaw, to_env_actions
    from f1_marl.rl.vec_eval import evaluate_vec

    scenario = load_scenario("default")
    law = LineLaw.for_scenario(scenario, mapping="racing")

    def predict(obs: np.ndarray) -> np.ndarray:
        return to_env_actions(np.zeros((obs.shape[0], 3)), "racing", obs, law)

    result = evaluate_vec(predict, F1VecEnv(scenario, 4, seed=3))
    assert result["clean_rate"] == 1.0
    drivers = resolve_all({"A": "racingline", "B": "racingline"}, scenario)
    scripted = evaluate_drivers(drivers, scenario, episodes=1, reference=False)["cars"]["A"]
    # the same plan and laws, read from the observation instead of the state: close
    assert abs(result["lead_time_s"] - scripted["mean_lap_time_s"]) < 0.5
    with pytest.raises(Exception, match="needs the raw observations"):
        to_env_actions(np.zeros((2, 3)), "racing")
