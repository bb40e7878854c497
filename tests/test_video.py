"""Races one can watch (f1_marl.drivers.video): the GIF of one episode, and the errors
before any racing for a file that cannot be written."""

from __future__ import annotations

import pytest

pytest.importorskip("matplotlib")
from PIL import Image  # noqa: E402

from f1_marl.drivers.specs import resolve_all  # noqa: E402
from f1_marl.drivers.video import VideoError, check_video_path, record_race  # noqa: E402
from f1_marl.errors import OutputPathError  # noqa: E402
from f1_marl.scenario import load_scenario  # noqa: E402


def test_gif_of_one_episode(tmp_path) -> None:
    scenario = load_scenario("default", mesh_n=40)
    drivers = resolve_all({"A": "random:1", "B": "random:2"}, scenario)
    out = record_race(drivers, scenario, tmp_path / "race.gif", seed=3, every=10)
    with Image.open(out["video"]) as gif:
        assert gif.n_frames == out["frames"] >= 2
        assert gif.size == (600, 338)  # the env's 1200 x 675 frame, halved
    assert [p.name for p in tmp_path.iterdir()] == ["race.gif"]  # no temporary left


def test_bad_video_paths_are_refused_before_racing(tmp_path, monkeypatch) -> None:
    with pytest.raises(VideoError, match=r"\.gif or an \.mp4"):
        check_video_path(tmp_path / "race.avi")
    with pytest.raises(OutputPathError, match="no such folder"):
        check_video_path(tmp_path / "missing" / "race.gif")
    monkeypatch.setattr("importlib.util.find_spec", lambda name: None)
    with pytest.raises(VideoError, match="imageio-ffmpeg"):
        check_video_path(tmp_path / "race.mp4")
