"""Shared test setup: the real circuits of ../shared/tracks (read in place, never copied).

``F1_MARL_TRACKS`` defaults to ``<repo>/../shared/tracks`` when that folder exists; tests
marked ``needs_shared_tracks`` are skipped when no such folder is available.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

_SHARED_TRACKS = Path(__file__).resolve().parents[1].parent / "shared" / "tracks"
if _SHARED_TRACKS.is_dir():
    os.environ.setdefault("F1_MARL_TRACKS", str(_SHARED_TRACKS))


def shared_tracks_dir() -> Path | None:
    """The folder of real circuits named by F1_MARL_TRACKS, or None if there is none."""
    folder = Path(os.environ.get("F1_MARL_TRACKS", ""))
    return folder if folder.name and folder.is_dir() else None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if shared_tracks_dir() is not None:
        return
    skip = pytest.mark.skip(reason="no folder of real circuits (set F1_MARL_TRACKS)")
    for item in items:
        if "needs_shared_tracks" in item.keywords:
            item.add_marker(skip)


@pytest.fixture
def shared_tracks() -> Path:
    """Path of the real circuits' folder (tests using it need the needs_shared_tracks mark)."""
    folder = shared_tracks_dir()
    if folder is None:
        pytest.skip("no folder of real circuits (set F1_MARL_TRACKS)")
    return folder
