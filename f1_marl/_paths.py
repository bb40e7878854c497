"""Where the package's data folders (tracks/, envs/, baselines/) live.

A wheel carries them inside the package as ``f1_marl/_data/<kind>``; an editable
install (or a plain checkout on ``sys.path``) finds them at the repository root.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def data_dir(kind: str) -> Path:
    """Folder of the package data ``kind`` ("tracks", "envs" or "baselines")."""
    if kind not in ("tracks", "envs", "baselines"):
        raise ValueError(f"unknown data folder {kind!r}")
    installed = _PACKAGE / "_data" / kind
    if installed.is_dir():
        return installed
    return _PACKAGE.parent / kind
