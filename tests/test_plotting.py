"""Figures of f1_marl.plotting, built from coarse solves of the default scenario (N = 60)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from f1_marl import plotting  # noqa: E402
from f1_marl.games.single import best_response, solve_single  # noqa: E402
from f1_marl.ocp.solution import Solution  # noqa: E402

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


N = 60  # mesh nodes of the shared scenario fixture (tests/conftest.py)


@pytest.fixture(scope="module")
def game(scenario, solo) -> Solution:
    """B's best response to A's solo lap (B starts 0.5 s behind, from its own solo lap)."""
    solo_b = solve_single(scenario, "B")
    both = Solution(
        kind="solo",
        scenario=scenario,
        s=solo.s,
        cars={"A": solo.cars["A"], "B": solo_b.cars["B"]},
        converged=True,
        status="solo",
    )
    return best_response(scenario, "B", both, guess=solo_b)


def assert_png(path: Path) -> None:
    assert path.is_file()
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert len(data) > 10_000


def axis_by_ylabel(fig, text: str):
    matches = [ax for ax in fig.axes if text in ax.get_ylabel()]
    assert len(matches) == 1, [ax.get_ylabel() for ax in fig.axes]
    return matches[0]


def test_plot_solution_single_car(solo, tmp_path):
    path = tmp_path / "solve.png"
    fig = plotting.plot_solution(solo, path)
    assert_png(path)
    # map, speed, energy, MGU-K power, the speed colorbar, the fuel-power twin axis
    assert len(fig.axes) == 6
    car = solo.cars["A"]
    (speed,) = axis_by_ylabel(fig, "speed [km/h]").get_lines()
    np.testing.assert_allclose(speed.get_xdata(), solo.s / 1e3)
    np.testing.assert_allclose(speed.get_ydata(), car.state("v") * 3.6)
    assert f"{car.lap_time:.3f} s" in speed.get_label()  # lap time in the legend

    energy = axis_by_ylabel(fig, "energy [MJ]")
    lines = {line.get_label(): line for line in energy.get_lines()}
    np.testing.assert_allclose(lines["A E_b"].get_ydata(), car.state("E_b") / 1e6)
    np.testing.assert_allclose(lines["A E_K2ES"].get_ydata(), car.state("E_K2ES") / 1e6)

    power = {line.get_label(): line for line in axis_by_ylabel(fig, "P_kdc [kW]").get_lines()}
    P_kdc = car.derived(solo.scenario.mesh().curvature)["P_kdc"]
    np.testing.assert_allclose(power["A P_kdc"].get_ydata()[:-1], P_kdc / 1e3)

    # the racing line on the map: positions of (s, y), coloured by speed
    ax_map = axis_by_ylabel(fig, "y [m]")
    (racing_line,) = ax_map.collections[-1:]
    x, y = solo.scenario.track().position(solo.s, car.state("y"))
    segments = racing_line.get_segments()
    assert len(segments) == solo.s.size - 1
    np.testing.assert_allclose([seg[0] for seg in segments], np.column_stack([x, y])[:-1])
    v = car.state("v") * 3.6
    np.testing.assert_allclose(racing_line.get_array(), 0.5 * (v[:-1] + v[1:]))
    assert "single on compact" in fig.get_suptitle()


def test_plot_solution_two_cars(game, tmp_path):
    path = tmp_path / "nested" / "two.png"
    fig = plotting.plot_solution(game, path)
    assert_png(path)
    lines = axis_by_ylabel(fig, "speed [km/h]").get_lines()
    assert [line.get_label().split()[0] for line in lines] == ["A", "B"]  # scenario order
    assert [line.get_color() for line in lines] == [
        plotting.CAR_COLORS["A"],
        plotting.CAR_COLORS["B"],
    ]
    np.testing.assert_allclose(lines[1].get_ydata(), game.cars["B"].state("v") * 3.6)


def test_plot_game(game, tmp_path):
    path = tmp_path / "game.png"
    fig = plotting.plot_game(game, path)
    assert_png(path)
    assert len(fig.axes) == 3
    ax_t, ax_y, ax_c = fig.axes
    a, b = game.cars["A"], game.cars["B"]
    gap = [line for line in ax_t.get_lines() if line.get_label() == "B - A"]
    np.testing.assert_allclose(gap[0].get_ydata(), b.state("t") - a.state("t"))
    assert gap[0].get_ydata()[0] == pytest.approx(0.5)  # B starts 0.5 s behind

    offsets = {line.get_label(): line.get_ydata() for line in ax_y.get_lines()}
    np.testing.assert_allclose(offsets["A"], a.state("y"))
    np.testing.assert_allclose(offsets["B"], b.state("y"))
    y_min, y_max = game.scenario.mesh().y_bounds(b.params.w_car)
    assert np.all(offsets["B"] <= y_max + 1e-6) and np.all(offsets["B"] >= y_min - 1e-6)

    wake = {line.get_label(): line.get_ydata() for line in ax_c.get_lines()}
    np.testing.assert_allclose(wake["B C_x_int (drag)"][:-1], b.c_x_int)
    np.testing.assert_allclose(wake["B C_z_int (downforce)"][:-1], b.c_z_int)
    assert np.max(b.c_z_int) > 0.05  # B feels A's wake
    np.testing.assert_allclose(wake["A C_x_int (drag)"], 0.0)  # A, ahead, feels none

    title = fig.get_suptitle()
    assert "best_response" in title and "responder B" in title
    assert f"{a.lap_time:.3f}" in title and f"{b.lap_time:.3f}" in title


def test_plot_game_needs_two_cars(solo):
    with pytest.raises(ValueError, match="two or more cars"):
        plotting.plot_game(solo)


def test_plot_loaded_solution(game, tmp_path):
    loaded = Solution.load(game.save(tmp_path / "game.npz"))
    fig = plotting.plot_game(loaded, tmp_path / "loaded.png")
    assert_png(tmp_path / "loaded.png")
    assert fig.get_suptitle() == plotting.plot_game(game).get_suptitle()


def test_plot_track(scenario, tmp_path):
    track, mesh = scenario.track(), scenario.mesh()
    fig = plotting.plot_track(track, mesh, tmp_path / "track.png")
    assert_png(tmp_path / "track.png")
    assert len(fig.axes) == 2  # map and the ds colorbar
    nodes = fig.axes[0].collections[-1]
    np.testing.assert_allclose(nodes.get_offsets(), np.column_stack(track.position(mesh.s)))
    assert "N = 60" in fig.axes[0].get_title()
    bare = plotting.plot_track(track)
    assert len(bare.axes) == 1


def test_car_colors():
    colors = plotting.car_colors(["B", "C", "A", "D"])
    assert colors["A"] == plotting.CAR_COLORS["A"] and colors["B"] == plotting.CAR_COLORS["B"]
    assert colors["C"] != colors["D"]
    assert {colors["C"], colors["D"]}.isdisjoint(plotting.CAR_COLORS.values())


def test_render_and_figures_share_the_colour_table():
    from f1_marl import colors
    from f1_marl.env import render

    assert plotting.car_colors is colors.car_colors is render.car_colors
    many = plotting.car_colors(["A", "B"] + [f"C{i}" for i in range(8)])
    assert len(set(many.values())) == 10  # ten cars, ten colours


def test_interrupted_figure_save_keeps_the_previous_file(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from f1_marl.track import load_track

    path = tmp_path / "track.png"
    plotting.plot_track(load_track("compact"), path=path)
    before = path.read_bytes()

    def torn_save(self, fname, **kwargs):
        Path(fname).write_bytes(PNG_SIGNATURE)  # a few bytes, then Ctrl-C
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", torn_save)
    with pytest.raises(KeyboardInterrupt):
        plotting.plot_track(load_track("oval"), path=path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["track.png"]  # no temporary left


def test_matplotlib_is_lazy_and_pyplot_unused():
    code = (
        "import sys\n"
        "import f1_marl.plotting, f1_marl.games.single\n"
        "assert 'matplotlib' not in sys.modules, 'imported at module level'\n"
        "from f1_marl.track import load_track\n"
        "f1_marl.plotting.plot_track(load_track('compact'))\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot used'\n"
    )
    subprocess.run(
        [sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[1]
    )
