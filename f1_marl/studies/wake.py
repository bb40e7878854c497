"""The wake a car feels, split into its longitudinal and lateral parts (paper eq. 9-10).

C_x_int = delta_drag,long(g) * delta_drag,lat(y_gap / w_car), and the same for the
downforce (g the longitudinal gap of the car's wake set: the time gap, or the distance
t_gap * v), computed by the one model (:mod:`f1_marl.physics.aero`) at the interval
starts, where the solver evaluates them; for two cars the product equals the
``c_x_int`` / ``c_z_int`` a solution stores.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from f1_marl.physics.aero import (
    d_down_lat,
    d_down_long,
    d_drag_lat,
    d_drag_long,
    longitudinal_gap,
)


@dataclass(frozen=True)
class WakeSplit:
    """Per interval start (N-1 values): gaps and the four factors of the wake felt by
    one car from one other car; dimensionless unless noted."""

    s: np.ndarray  # m
    t_gap: np.ndarray  # s, > 0: this car behind
    y_gap: np.ndarray  # m, > 0: this car to the right
    drag_long: np.ndarray
    drag_lat: np.ndarray
    down_long: np.ndarray
    down_lat: np.ndarray

    @property
    def c_x(self) -> np.ndarray:
        """Total drag reduction C_x_int [-]."""
        return self.drag_long * self.drag_lat

    @property
    def c_z(self) -> np.ndarray:
        """Total downforce reduction C_z_int [-]."""
        return self.down_long * self.down_lat

    def at(self, k: int) -> dict[str, float]:
        """Every quantity at interval start ``k`` (plain floats, for tables)."""
        return {
            "s_m": float(self.s[k]),
            "t_gap_s": float(self.t_gap[k]),
            "y_gap_m": float(self.y_gap[k]),
            "drag_long": float(self.drag_long[k]),
            "drag_lat": float(self.drag_lat[k]),
            "C_x_int": float(self.c_x[k]),
            "down_long": float(self.down_long[k]),
            "down_lat": float(self.down_lat[k]),
            "C_z_int": float(self.c_z[k]),
        }


def wake_split(solution, car: str = "B", other: str = "A") -> WakeSplit:
    """The wake ``car`` feels from ``other`` in ``solution``, split (module docstring)."""
    t_gap, y_gap = (g[:-1] for g in solution.gap(car, other))
    sol_car = solution.car(car)
    p = sol_car.params
    x = y_gap / p.w_car
    g = longitudinal_gap(t_gap, p, sol_car.state("v")[:-1])
    return WakeSplit(
        s=np.asarray(solution.s[:-1], float),
        t_gap=t_gap,
        y_gap=y_gap,
        drag_long=np.asarray(d_drag_long(g, p)),
        drag_lat=np.asarray(d_drag_lat(x, p)),
        down_long=np.asarray(d_down_long(g, p)),
        down_lat=np.asarray(d_down_lat(x, p)),
    )
