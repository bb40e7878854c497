"""The math namespace that physics functions take: one for numpy, one for CasADi.

Arithmetic operators already work on numpy arrays and CasADi symbols alike; the
functions below are the rest. Physics code never branches on values: where a model
needs a kink it uses a smooth function from here, so that both backends agree and the
NLP stays twice differentiable.
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np


def _np_smooth_abs(x: Any, eps: float) -> Any:
    return np.sqrt(x * x + eps * eps)


def _ca_smooth_abs(x: Any, eps: float) -> Any:
    return ca.sqrt(x * x + eps * eps)


def _np_clamp(x: Any, lo: float, hi: float) -> Any:
    return np.minimum(np.maximum(x, lo), hi)


def _ca_clamp(x: Any, lo: float, hi: float) -> Any:
    return ca.fmin(ca.fmax(x, lo), hi)


#: numpy backend: works on floats and arrays of any shape (batched over cars/envs).
NP = SimpleNamespace(
    name="numpy",
    sin=np.sin,
    cos=np.cos,
    tan=np.tan,
    tanh=np.tanh,
    sqrt=np.sqrt,
    exp=np.exp,
    fmax=np.maximum,
    fmin=np.minimum,
    clamp=_np_clamp,
    smooth_abs=_np_smooth_abs,
)

#: CasADi backend: works on SX/MX symbols and DM values.
CA = SimpleNamespace(
    name="casadi",
    sin=ca.sin,
    cos=ca.cos,
    tan=ca.tan,
    tanh=ca.tanh,
    sqrt=ca.sqrt,
    exp=ca.exp,
    fmax=ca.fmax,
    fmin=ca.fmin,
    clamp=_ca_clamp,
    smooth_abs=_ca_smooth_abs,
)


def _math_smooth_abs(x: float, eps: float) -> float:
    return math.sqrt(x * x + eps * eps)


def _math_clamp(x: float, lo: float, hi: float) -> float:
    return min(max(x, lo), hi)


#: Scalar backend on Python floats (the standard ``math`` module): about ten times
#: faster than numpy for one car of one environment, where array overhead dominates.
MATH = SimpleNamespace(
    name="math",
    sin=math.sin,
    cos=math.cos,
    tan=math.tan,
    tanh=math.tanh,
    sqrt=math.sqrt,
    exp=math.exp,
    fmax=max,
    fmin=min,
    clamp=_math_clamp,
    smooth_abs=_math_smooth_abs,
)

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def ops_for(*values: Any) -> SimpleNamespace:
    """The backend for these values: CasADi if any is a CasADi object, else numpy."""
    for value in values:
        if isinstance(value, _CASADI_TYPES):
            return CA
    return NP
