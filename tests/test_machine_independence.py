"""Results that do not hinge on the machine's floating-point path (issue 21): the track
is built from C-library values on every CPU, the verification's seeded starts are drawn
the same everywhere, and its report says how many starts the gain is the best of."""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from f1_marl._arrays import libm_arctan2, libm_power
from f1_marl.games.response import (
    NOISE_AMPLITUDE_M,
    THOROUGH_STARTS,
    lateral_noise,
    parse_start,
    perturbed,
)
from f1_marl.scenario import load_scenario

finite = st.floats(-1e6, 1e6, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(finite, finite), min_size=1, max_size=40))
def test_libm_functions_are_the_c_library_values(pairs):
    y, x = np.array(pairs).T
    np.testing.assert_array_equal(libm_arctan2(y, x), [math.atan2(a, b) for a, b in pairs])
    base = np.abs(x) + 1e-3
    np.testing.assert_array_equal(libm_power(base, 3.0), [math.pow(b, 3.0) for b in base])


_DIGEST = """
import hashlib, numpy as np
from f1_marl.scenario import load_scenario
for name in ("compact", "oval"):
    mesh = load_scenario("default", track=name).mesh()
    arrays = [mesh.track.heading, mesh.track.curvature, mesh.s, mesh.curvature, mesh.ds]
    print(name, hashlib.sha256(b"".join(a.tobytes() for a in arrays)).hexdigest())
"""


def test_tracks_are_the_same_bits_with_and_without_avx512_kernels():
    """The built-in tracks' heading, curvature and mesh, built in a process whose numpy
    may not use its AVX-512 kernels, are those of this process (on a CPU without
    AVX-512 the two are the same path; with it, they are what this test is for)."""
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL")
    other = subprocess.run(
        [sys.executable, "-c", _DIGEST], env=env, capture_output=True, text=True, check=True
    ).stdout.split()
    here = []
    for name in ("compact", "oval"):
        mesh = load_scenario("default", track=name).mesh()
        arrays = [mesh.track.heading, mesh.track.curvature, mesh.s, mesh.curvature, mesh.ds]
        here += [name, hashlib.sha256(b"".join(a.tobytes() for a in arrays)).hexdigest()]
    assert other == here


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31), st.floats(200.0, 7000.0))
def test_lateral_noise_is_seeded_bounded_and_periodic(seed, length):
    s = np.linspace(0.0, length, 301)
    noise = lateral_noise(s, length, seed)
    np.testing.assert_array_equal(noise, lateral_noise(s, length, seed))
    assert np.all(np.abs(noise) <= NOISE_AMPLITUDE_M)
    assert noise[0] == noise[-1]  # the lap closes
    assert not np.array_equal(noise, lateral_noise(s, length, seed + 1))


def test_seeded_starts_parse_and_stay_on_track():
    assert parse_start("noisy_solo:7") == ("noisy_solo", 7.0)
    assert parse_start("noisy_primal:0") == ("noisy_primal", 0.0)
    for bad in ("noisy_solo:-1", "noisy_solo:1.5", "noisy_solo", "noisy_primal:x"):
        with pytest.raises(ValueError, match="seed must be a whole number"):
            parse_start(bad)
    with pytest.raises(ValueError, match="finite"):
        parse_start("solo:inf")
    assert {"follow:+2.5", "follow:-2.5"} <= set(THOROUGH_STARTS)
    assert any(parse_start(k)[0] == "noisy_solo" for k in THOROUGH_STARTS)
    assert any(parse_start(k)[0] == "noisy_primal" for k in THOROUGH_STARTS)


def test_perturbed_start_moves_the_line_within_the_track(scenario):
    from f1_marl.games.response import ResponseSolvers

    solo = ResponseSolvers(scenario).solo("B")
    moved = perturbed(solo, 3, scenario)
    y_min, y_max = scenario.mesh().y_bounds(solo.params.w_car)
    y = moved.state("y")
    assert np.all(y >= y_min) and np.all(y <= y_max)
    assert 0.1 < np.max(np.abs(y - solo.state("y"))) <= NOISE_AMPLITUDE_M + 1e-12
    assert moved.w is None and moved.lam_x is None  # a start point only
    np.testing.assert_array_equal(moved.state("v"), solo.state("v"))


def test_verification_report_counts_its_starts(scenario):
    from f1_marl.games.response import ResponseSolvers
    from f1_marl.games.verify import format_gains, verify_equilibrium
    from f1_marl.ocp.solution import Solution

    solvers = ResponseSolvers(scenario)
    solo = {c: solvers.solo(c) for c in scenario.car_names}
    sol = Solution("nash", scenario, scenario.mesh().s, solo, True, "solo laps")
    starts = ("solo", "noisy_solo:1", "follow:+2.5")
    report, _ = verify_equilibrium(sol, solvers=solvers, starts=starts, restarts=0, cars=["B"])
    entry = report["B"]
    assert entry["starts_tried"] == len(entry["attempts"]) == 3
    assert entry["starts_converged"] == sum(a["converged"] for a in entry["attempts"])
    best = min((a for a in entry["attempts"] if a["converged"]), key=lambda a: a["lap_s"])
    assert entry["best_start"] == best["start"]
    assert entry["best_response_lap_s"] == pytest.approx(best["lap_s"])
    assert f"over {entry['starts_converged']}/3 converged starts" in format_gains(report)
