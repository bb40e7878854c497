"""Imports that point up the layers of docs/architecture.md.

    python scripts/check_layers.py [--list]

Every import of one of the package's modules by another (at the top or inside a
function; not under ``if TYPE_CHECKING:``) is compared with the layers below: a module
may import from its own layer and the layers under it. Prints the upward imports
(file:line, from-layer -> to-layer) and their count; exit status 1 when there is one
that :data:`ALLOWED` does not name.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "f1_marl"

#: The layers, lowest first; a module belongs to the first entry its name starts with
#: (the longest prefix wins: ``f1_marl.drivers.policies`` before ``f1_marl.drivers``).
LAYERS: list[tuple[str, tuple[str, ...]]] = [
    ("ground", ("errors", "fileio", "validation", "_arrays", "_paths", "colors",
                "benchmarking")),
    ("track", ("track",)),
    ("physics", ("wake_curves", "physics", "vehicle", "presets")),
    ("scenario", ("scenario", "checks")),
    ("sim/ocp", ("sim", "ocp", "plotting")),
    ("driving primitives", ("drivers.policies",)),
    ("env", ("env",)),
    ("games", ("games",)),
    ("drivers", ("drivers",)),
    ("rl/sweep/studies", ("rl", "sweep", "studies")),
    ("distributed", ("distributed",)),
    ("cli", ("cli", "")),  # "": the package's __init__, the public facade
]

#: Upward imports on purpose (none since the drivers' model-folder loaders moved down).
ALLOWED: set[tuple[str, str]] = set()


def module_name(path: Path) -> str:
    """Dotted name of a module file of the package."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> int:
    """Index in :data:`LAYERS` of ``module``."""
    rest = module.removeprefix("f1_marl").removeprefix(".")
    best, best_len = None, -1
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            hit = rest == prefix or rest.startswith(prefix + ".") or prefix == ""
            if hit and len(prefix) > best_len:
                best, best_len = index, len(prefix)
    assert best is not None, module
    return best


def imports(path: Path, modules: set[str]) -> list[tuple[int, str]]:
    """(line, imported module) of every import of a package module in ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    typing_only: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            typing_only.update(id(n) for n in ast.walk(node))
    found = []
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names = [f"{node.module}.{a.name}" for a in node.names]
            targets = [n for n in names if n in modules] or [node.module]
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            continue
        found += [(node.lineno, t) for t in targets if t in modules]
    return found


def main(argv: list[str]) -> int:
    files = sorted(PACKAGE.rglob("*.py"))
    modules = {module_name(p) for p in files}
    upward = []
    for path in files:
        here = module_name(path)
        for line, target in imports(path, modules):
            if here == target or here.startswith(target + "."):
                continue  # a package's own __init__
            if layer_of(target) > layer_of(here):
                upward.append((path, line, here, target))
    bad = 0
    for path, line, here, target in upward:
        allowed = (here, target) in ALLOWED
        bad += not allowed
        if "--list" in argv or not allowed:
            print(
                f"{'allowed' if allowed else 'UPWARD'}: {path.relative_to(ROOT)}:{line} "
                f"{LAYERS[layer_of(here)][0]} -> {LAYERS[layer_of(target)][0]} ({target})"
            )
    print(f"{len(upward)} upward imports, {len(upward) - bad} of them allowed")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
