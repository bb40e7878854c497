"""Races one can watch: one episode of a set of drivers rendered into an animation.

The frames are the PettingZoo env's own (``render_mode="rgb_array"``,
:mod:`f1_marl.env.render`: the track, every car with its recent line, speed, gaps and
the wake it feels), one per mesh step (``every`` keeps one in so many). ``.gif`` is
written with Pillow (matplotlib's own dependency); ``.mp4`` with imageio and its
ffmpeg plugin (``pip install imageio imageio-ffmpeg``), a clear error naming them when
they are missing. The file is written atomically: an interrupted render leaves no
partial file.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from f1_marl.drivers.policy_eval import fixed_starts, race_env
from f1_marl.drivers.specs import Driver
from f1_marl.errors import F1MarlError, OutputPathError
from f1_marl.fileio import atomic_path
from f1_marl.scenario import Scenario

#: the animation formats by file suffix
VIDEO_SUFFIXES = (".gif", ".mp4")


class VideoError(F1MarlError, ValueError):
    """An animation cannot be written (unknown format, missing writer)."""


def check_video_path(path: str | Path) -> Path:
    """``path`` as a Path if it names a writable animation file (``.gif`` or ``.mp4``
    in an existing folder, the writer installed), else a :class:`VideoError` or
    :class:`~f1_marl.errors.OutputPathError` naming it; checked before any racing."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise VideoError(
            f"{path}: an animation is a .gif or an .mp4 file, got suffix {path.suffix!r}"
        )
    if not path.parent.is_dir():
        raise OutputPathError(f"{path}: no such folder {path.parent}")
    if path.is_dir():
        raise OutputPathError(f"{path}: is a folder, not a file")
    if suffix == ".mp4" and (
        importlib.util.find_spec("imageio") is None
        or importlib.util.find_spec("imageio_ffmpeg") is None
    ):
        raise VideoError(
            f"{path}: writing .mp4 needs imageio and its ffmpeg plugin "
            "(pip install imageio imageio-ffmpeg); .gif needs only Pillow"
        )
    return path


def race_frames(
    drivers: Mapping[str, Driver],
    scenario: Scenario,
    *,
    seed: int = 0,
    every: int = 2,
    starts: Mapping[str, Mapping[str, float]] | None = None,
    scale: int = 2,
) -> list[np.ndarray]:
    """The env's frames (H, W, 3) uint8 of one episode of ``drivers`` (seed ``seed``,
    the same starts as :func:`f1_marl.drivers.policy_eval.race_once`), one every
    ``every`` steps and the last, each downsampled by ``scale`` (2: 338 x 600)."""
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be an integer >= 1, got {every!r}")
    env = race_env(drivers, scenario, render_mode="rgb_array")
    fixed = fixed_starts(drivers, starts)
    obs, infos = env.reset(seed=seed, options={"start": fixed} if fixed else None)
    frames = [env.render()[::scale, ::scale]]
    step = 0
    while env.agents:
        actions = {a: drivers[a].policy(obs[a], infos[a]) for a in env.agents}
        obs, _, _, _, infos = env.step(actions)
        step += 1
        if step % every == 0 or not env.agents:
            frames.append(env.render()[::scale, ::scale])
    env.close()
    return frames


def write_video(frames: list[np.ndarray], path: str | Path, fps: float = 20.0) -> Path:
    """Write ``frames`` as an animation at ``fps`` frames per second to ``path``
    (``.gif`` or ``.mp4``, :func:`check_video_path`); returns the path."""
    path = check_video_path(path)
    if not frames:
        raise VideoError(f"{path}: no frames to write")
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            from PIL import Image  # matplotlib's dependency, needed only here

            images = [Image.fromarray(np.ascontiguousarray(f)) for f in frames]
            images[0].save(
                tmp, save_all=True, append_images=images[1:], duration=int(1000 / fps),
                loop=0, optimize=False,
            )
        else:
            import imageio.v2 as imageio  # optional: the .mp4 writer

            imageio.mimwrite(tmp, frames, fps=fps, format="FFMPEG")
    return path


def record_race(
    drivers: Mapping[str, Driver],
    scenario: Scenario,
    path: str | Path,
    *,
    seed: int = 0,
    every: int = 2,
    fps: float = 20.0,
    starts: Mapping[str, Mapping[str, float]] | None = None,
) -> dict[str, Any]:
    """Render one episode of ``drivers`` (seed ``seed``) into ``path``; returns the
    path and the number of frames."""
    check_video_path(path)
    frames = race_frames(drivers, scenario, seed=seed, every=every, starts=starts)
    return {"video": str(write_video(frames, path, fps=fps)), "frames": len(frames)}
