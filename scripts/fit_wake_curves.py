"""Fit the wake reduction curves of a wake set (``f1_marl/presets/wake/<set>.toml``).

``--set paper`` (default): the four curves of the paper (2017-2021 cars), in the time gap
[s], fitted to the anchor tables of docs/spec.md ("The wake"). Prints the coefficients
of ``presets/wake/paper.toml`` (and of ``f1_marl/physics/aero.py``) and the largest
anchor error of each curve.

``--set ground-effect``: the 2022+ ground-effect cars, with the longitudinal curves in
the nose-to-nose distance g = t_gap * v [m] (``gap = "distance"``):

* downforce loss: fitted to the published figures in ``PUBLISHED_DOWNFORCE_2022``
  (F1/FIA, July 2021; FIA/Tombazis, April 2021; car lengths k converted to distance as
  F1's release does, (k + 1) * 5 m), with the gate fixed by assumption
  (``GATE_DOWN_2022``: 0 from 5 m ahead, fully open 15 m behind);
* drag reduction (tow): no published figure; the paper's drag anchors converted to
  distance at ``V_REF`` = 80 m/s (g = 80 t), i.e. the same tow at a given distance as the
  2017-2021 cars (an upper bound: drivers reported a weaker tow after 2022 testing);
* lateral curves: no published figure; the paper's lateral curves, copied from
  ``presets/wake/paper.toml``.

It prints the coefficients, the error at each published point and anchor, and the
largest error; ``--write`` also writes ``presets/wake/ground-effect.toml``.

The forms are ``f1_marl.physics.aero``'s own curves, fitted by minimizing the maximum
error (plus a small RMS term) with Nelder-Mead from 30 seeded starts (deterministic).

    python scripts/fit_wake_curves.py
    python scripts/fit_wake_curves.py --set ground-effect [--write]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from f1_marl.physics.aero import (
    LateralCurve,
    LongitudinalCurve,
    lateral_reduction,
    longitudinal_reduction,
)

WAKE_DIR = Path(__file__).resolve().parent.parent / "f1_marl" / "presets" / "wake"

# --- the paper set (2017-2021 cars), time gap [s] -----------------------------------
T = np.array([-0.2, 0.0, 0.1, 0.2, 0.5, 1.0, 1.5, 2.0])
X = np.array([0.0, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 2.5])
ANCHORS = {
    "DRAG_LONG": (T, np.array([0, 0.05, 0.30, 0.40, 0.25, 0.13, 0.06, 0.02])),
    "DOWN_LONG": (T, np.array([0, 0.08, 0.45, 0.60, 0.42, 0.24, 0.11, 0.04])),
    "DRAG_LAT": (X, np.array([1.00, 0.93, 0.78, 0.62, 0.48, 0.20, 0.06, 0.01])),
    "DOWN_LAT": (X, np.array([1.00, 0.55, 0.15, 0.03, 0.00, 0.00, 0.00, 0.00])),
}
STARTS = {
    "DRAG_LONG": [-0.1, 0.25, 0.5, 0.5, 0.1],
    "DOWN_LONG": [-0.1, 0.25, 0.7, 0.5, 0.1],
    "DRAG_LAT": [0.5, 0.8, 1.2],
    "DOWN_LAT": [0.5, 0.3, 0.5],
}

# --- the ground-effect set (2022+ cars), nose-to-nose distance [m] --------------------
# Published downforce loss of a 2022-rules car following another: (g [m], loss, source).
# Car lengths k -> nose-to-nose distance as F1's own release does: (k + 1) * 5 m
# (1 car length = 10 m, 3 = 20 m, so 7 = 40 m).
PUBLISHED_DOWNFORCE_2022 = [
    (10.0, 0.18, "F1/FIA July 2021"),  # 2022 car launch, British GP: 18 % at 10 m
    (10.0, 0.14, "FIA Tombazis April 2021"),  # 14 % at 1 car length
    (20.0, 0.04, "F1/FIA July 2021"),  # 4 % at 20 m
    (20.0, 0.06, "FIA Tombazis April 2021"),  # 6 % at 3 car lengths
    (40.0, 0.02, "FIA Tombazis April 2021"),  # 2 % at 7 car lengths
]
# Assumed gate of the downforce curve [m]: exactly 0 from 5 m ahead (about one car
# length: the other car is then behind this one), fully open 15 m behind. t1 = 15 m keeps
# the curve below the published near value (0.18) everywhere and modest side by side.
GATE_DOWN_2022 = (-5.0, 15.0)
V_REF = 80.0  # m/s, reference speed converting the paper's drag anchors to distance
DRAG_DISTANCE = (V_REF * T, ANCHORS["DRAG_LONG"][1])  # g = 80 t [m]
STARTS_DISTANCE = {
    # the paper's drag start converted to distance: t0, t1 [m], A, b [1/m], c [1/m^2]
    "DRAG_LONG": [-0.1 * V_REF, 0.25 * V_REF, 0.5, 0.5 / V_REF, 0.1 / V_REF**2],
    "DOWN_LONG": [0.5, 0.12, 0.001],  # A, b [1/m], c [1/m^2] (gate fixed)
}
SEEDS = 30


def longitudinal(c: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The model's longitudinal curve (physics/aero.py) with coefficients (t0, t1, A, b, c)."""
    return longitudinal_reduction(t, LongitudinalCurve(*c))


def lateral(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The model's lateral curve (physics/aero.py) with coefficients (w, s1, s2)."""
    return lateral_reduction(x, LateralCurve(*c))


def minimax(form, xs: np.ndarray, ys: np.ndarray, start: list[float]) -> np.ndarray:
    """Coefficients of ``form`` minimizing max |error| + 0.1 RMS error over (xs, ys),
    best of SEEDS perturbed starts (seeded)."""
    start = np.array(start)

    def objective(c: np.ndarray) -> float:
        r = form(c, xs) - ys
        return float(np.max(np.abs(r)) + 0.1 * np.sqrt(np.mean(r * r)))

    best = None
    for seed in range(SEEDS):
        c0 = start * (1 + 0.3 * np.random.default_rng(seed).standard_normal(start.size))
        res = minimize(
            objective,
            c0,
            method="Nelder-Mead",
            options={"maxiter": 20000, "xatol": 1e-10, "fatol": 1e-12},
        )
        if best is None or res.fun < best.fun:
            best = res
    return best.x


def fit(name: str) -> np.ndarray:
    """Best coefficients for one curve of the paper set, from 30 perturbed starts."""
    xs, ys = ANCHORS[name]
    form = longitudinal if name.endswith("LONG") else lateral
    return minimax(form, xs, ys, STARTS[name])


def main_paper() -> None:
    for name in ANCHORS:
        coef = fit(name)
        xs, ys = ANCHORS[name]
        form = longitudinal if name.endswith("LONG") else lateral
        err = form(coef, xs) - ys
        values = ", ".join(f"{c:.6g}" for c in coef)
        print(f"{name} = {values}   max anchor error {np.max(np.abs(err)):.4f}")


# --- ground-effect ----------------------------------------------------------------------


def _down_form(p: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Downforce curve with the assumed gate and (A, b, c), c clipped at 0 (c >= 0)."""
    return longitudinal(np.array([*GATE_DOWN_2022, p[0], p[1], max(p[2], 0.0)]), g)


def _drag_form(p: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Drag curve (t0, t1, A, b, c), c clipped at 0 (c >= 0)."""
    return longitudinal(np.array([*p[:4], max(p[4], 0.0)]), g)


def _score(form, c: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> float:
    """minimax's objective: max |error| + 0.1 RMS error."""
    r = form(c, xs) - ys
    return float(np.max(np.abs(r)) + 0.1 * np.sqrt(np.mean(r * r)))


def fit_ground_effect() -> dict[str, np.ndarray]:
    """The four curves of the ground-effect set: {curve: coefficients}."""
    g_pub = np.array([p[0] for p in PUBLISHED_DOWNFORCE_2022])
    y_pub = np.array([p[1] for p in PUBLISHED_DOWNFORCE_2022])
    down = minimax(_down_form, g_pub, y_pub, STARTS_DISTANCE["DOWN_LONG"])
    # The published losses decay more slowly with distance from 20 m on than from 10 to
    # 20 m, which c >= 0 cannot follow: the bound c = 0 is active. Fit (A, b) with c = 0
    # too and keep it unless c > 0 does strictly better (so c is 0, not 1e-13).
    flat = minimax(lambda p, g: _down_form(np.array([*p, 0.0]), g), g_pub, y_pub, [0.5, 0.12])
    if (
        _score(_down_form, np.array([*flat, 0.0]), g_pub, y_pub)
        <= _score(_down_form, down, g_pub, y_pub) + 1e-9
    ):
        down = np.array([*flat, 0.0])
    drag = minimax(_drag_form, *DRAG_DISTANCE, STARTS_DISTANCE["DRAG_LONG"])
    paper = tomllib.loads((WAKE_DIR / "paper.toml").read_text())["wake"]
    return {
        "drag_long": np.array([*drag[:4], max(drag[4], 0.0)]),
        "down_long": np.array([*GATE_DOWN_2022, down[0], down[1], max(down[2], 0.0)]),
        "drag_lat": np.array([paper["drag_lat"][k] for k in ("w", "s1", "s2")]),
        "down_lat": np.array([paper["down_lat"][k] for k in ("w", "s1", "s2")]),
    }


def _num(x: float) -> str:
    """6 significant digits; an exact (assumed) integer value as N.0."""
    x = float(x)
    if x == round(x) and abs(x) < 1e6:
        return f"{x:.1f}"
    return f"{x:#.6g}"


def ground_effect_toml(curves: dict[str, np.ndarray], errors: dict[str, float]) -> str:
    """The text of presets/wake/ground-effect.toml."""
    pub = "\n".join(f"#     g = {g:g} m: {y:.2f} ({src})" for g, y, src in PUBLISHED_DOWNFORCE_2022)
    head = f"""\
# Wake set "ground-effect": the 2022+ ground-effect cars' wake. The longitudinal curves
# take the nose-to-nose distance g = t_gap * v [m] (t0, t1 in m, b in 1/m, c in 1/m^2),
# the lateral curves the lateral gap in car widths. Coefficients from
# `python scripts/fit_wake_curves.py --set ground-effect --write`.
#
# down_long: fitted (minimax) to the published downforce loss of a 2022-rules follower:
#   Formula 1 / FIA at the 2022 car's launch (British GP, July 2021): 18 % at 10 m,
#   4 % at 20 m; FIA, Nikolas Tombazis (April 2021): about 14 / 6 / 2 % at 1 / 3 / 7
#   car lengths. Car lengths k -> distance as F1's release does, (k + 1) * 5 m
#   (1 = 10 m, 3 = 20 m, 7 = 40 m). Points:
{pub}
#   Largest error {errors["down"]:.4f} (the two sources differ by 0.04 at 10 m); c = 0
#   (the bound c >= 0 is active: the figures decay more slowly beyond 20 m).
#   Assumption (no figure below 10 m): the gate, 0 from 5 m ahead (t0 = -5 m), fully
#   open at t1 = 15 m; the curve stays below 0.18 everywhere (peak {errors["peak"]:.3f} at
#   {errors["at"]:.1f} m) and is modest side by side ({errors["zero"]:.3f} at g = 0).
# drag_long: no published figure for 2022+ cars. Assumption: the paper's drag curve at
#   the same distance, its anchors (t = -0.2 ... 2.0 s) converted at 80 m/s (g = 80 t),
#   largest error {errors["drag"]:.4f}. The leading car's drag (CdA about 1.1-1.2 m^2 in
#   both eras) makes the velocity deficit; drivers after 2022 testing
#   (Russell, Bottas, Norris, Barcelona, Feb 2022; Autosport, GMM) reported a weaker
#   tow, without a figure, so this is an upper bound.
# drag_lat, down_lat: no published figure for 2022+ cars; the paper's lateral curves
#   (copied from paper.toml).
"""
    lines = [head + "[wake]"]
    lines.append(
        'gap = "distance"   # the longitudinal curves\' argument: "time" (t_gap [s]) or '
        '"distance" (t_gap * v [m])'
    )
    for name in ("drag_long", "down_long"):
        t0, t1, a, b, c = curves[name]
        lines.append(
            f"{name} = {{ t0 = {_num(t0)}, t1 = {_num(t1)}, A = {_num(a)}, "
            f"b = {_num(b)}, c = {_num(c)} }}"
        )
    for name in ("drag_lat", "down_lat"):
        w, s1, s2 = curves[name]
        lines.append(f"{name} = {{ w = {_num(w)}, s1 = {_num(s1)}, s2 = {_num(s2)} }}")
    return "\n".join(lines) + "\n"


def main_ground_effect(write: bool) -> None:
    curves = fit_ground_effect()
    for name, coef in curves.items():
        keys = ("t0", "t1", "A", "b", "c") if name.endswith("long") else ("w", "s1", "s2")
        print(f"{name} = " + ", ".join(f"{k}={_num(v)}" for k, v in zip(keys, coef, strict=True)))
    down, drag = curves["down_long"], curves["drag_long"]

    print("\ndownforce loss at the published points (nose-to-nose distance):")
    errs = []
    for g, y, src in PUBLISHED_DOWNFORCE_2022:
        d = float(longitudinal(down, np.array(g)))
        errs.append(d - y)
        print(f"  g = {g:5.1f} m  published {y:.2f}  fitted {d:.4f}  error {d - y:+.4f}  ({src})")
    e_down = float(np.max(np.abs(errs)))
    print(f"  max error {e_down:.4f}")

    print(f"\ndrag reduction at the paper's anchors converted at {V_REF:g} m/s (g = 80 t):")
    gs, ys = DRAG_DISTANCE
    err = longitudinal(drag, gs) - ys
    for g, y, e in zip(gs, ys, err, strict=True):
        print(f"  g = {g:6.1f} m  anchor {y:.2f}  fitted {y + e:.4f}  error {e:+.4f}")
    e_drag = float(np.max(np.abs(err)))
    print(f"  max error {e_drag:.4f}")

    grid = np.linspace(-100.0, 2000.0, 210001)
    shape = {}
    for name, coef in (("down_long", down), ("drag_long", drag)):
        d = longitudinal(coef, grid)
        zero = float(longitudinal(coef, np.array(0.0)))
        shape[name] = (float(d.max()), float(grid[d.argmax()]), zero)
        print(
            f"\n{name}: at g = 0 {zero:.4f}, "
            f"peak {d.max():.4f} at {grid[d.argmax()]:.2f} m, min {d.min():.4f}, "
            f"at 2000 m {d[-1]:.2e}"
        )
        assert 0.0 <= d.min() and d.max() < 1.0
        assert coef[4] > 0 or (coef[4] == 0 and coef[3] > 0)

    paper = tomllib.loads((WAKE_DIR / "paper.toml").read_text())["wake"]
    keys = ("t0", "t1", "A", "b", "c")
    p_down = np.array([paper["down_long"][k] for k in keys])
    p_drag = np.array([paper["drag_long"][k] for k in keys])
    print(f"\n  g [m]  ground-effect: down  drag   paper at {V_REF:g} m/s (t = g/80): down  drag")
    for g in (0.0, 10.0, 20.0, 40.0, 80.0):
        t = np.array(g / V_REF)
        print(
            f"  {g:5.0f}  {float(longitudinal(down, np.array(g))):.4f}"
            f"  {float(longitudinal(drag, np.array(g))):.4f}"
            f"   {float(longitudinal(p_down, t)):.4f}  {float(longitudinal(p_drag, t)):.4f}"
        )

    if write:
        path = WAKE_DIR / "ground-effect.toml"
        peak, at, zero = shape["down_long"]
        info = {"down": e_down, "drag": e_drag, "peak": peak, "at": at, "zero": zero}
        path.write_text(ground_effect_toml(curves, info))
        print(f"\nwrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--set", choices=("paper", "ground-effect"), default="paper")
    parser.add_argument(
        "--write", action="store_true", help="write presets/wake/ground-effect.toml"
    )
    args = parser.parse_args()
    if args.set == "paper":
        if args.write:
            parser.error("--write writes the ground-effect set only")
        main_paper()
    else:
        main_ground_effect(args.write)


if __name__ == "__main__":
    main()
