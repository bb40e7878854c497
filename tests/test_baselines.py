"""The stored reference strategies (baselines/): installed data, up to date with the
code, and replayed by the environment exactly (a full-mesh two-car Nash replay)."""

from __future__ import annotations

import numpy as np
import pytest

from f1_marl.drivers.policies import baseline_names, load_baseline
from f1_marl.env.replay import replay_solution
from f1_marl.scenario import load_scenario


def test_baselines_are_installed():
    assert {"nash", "stackelberg_A_leads", "stackelberg_B_leads"} <= set(baseline_names())
    with pytest.raises(FileNotFoundError, match="known"):
        load_baseline("nonexistent")


@pytest.mark.parametrize("name", ["nash", "stackelberg_A_leads", "stackelberg_B_leads"])
def test_baseline_matches_the_code_and_replays(name):
    solution = load_baseline(name)
    assert solution.converged
    # made on today's default scenario and mesh (regenerate with scripts/make_baselines.py)
    np.testing.assert_array_equal(solution.s, load_scenario("default").mesh().s)
    report = replay_solution(solution)
    assert abs(report["lap_time_error_s"]) < 1e-3
    assert report["max_abs_v_error"] < 0.01
    assert report["projections"] == 0
    if name == "nash":
        assert all(e < 1e-3 for e in solution.meta["exploitability_s"].values())
