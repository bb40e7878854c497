"""What the cars of a race do to each other at a node, and the lap's end, written once
over the simulator's ``ops`` namespaces (:data:`~f1_marl.sim.core.NPX` on arrays,
:data:`~f1_marl.sim.core.MATHX` on floats) for the batched and the scalar path.

Gaps are this car minus the other (docs/spec.md): ``t_gap`` [s] (> 0: this car is
behind), ``y_gap`` [m]; ``v`` [m/s] is this car's speed (the distance gap of a wake set
that takes it, and the collision ellipse's distance floor). The paths differ only in
how they lay out the pairs: arrays of shape (n_envs, n_cars, n_cars - 1) or a Python
loop over the other cars.
"""

from __future__ import annotations

from typing import Any

from f1_marl.physics import collision_margin, longitudinal_gap, wake_factors
from f1_marl.sim.model import SimModel


def wake_felt(t_gap: Any, v: Any, racing: Any, other_racing: Any, p: Any) -> Any:
    """Pairs in which this car can feel the other's wake: both racing and the
    longitudinal gap past the curves' gate ``p.wake_gate`` (below it every wake curve is
    exactly 0: this car is ahead)."""
    gap = longitudinal_gap(t_gap, p, v)
    return racing & other_racing & (gap > p.wake_gate)  # flags first: often both True


def pair_wake(
    t_gap: Any, y_gap: Any, v: Any, felt: Any, p: Any, ops: Any
) -> tuple[Any, Any]:
    """(C_x, C_z) [-] felt from each pair's other car, evaluated where ``felt`` holds
    only and exactly 0 elsewhere (a plain 0.0 when no pair feels a wake)."""
    if felt is True:  # the scalar path's one pair: nothing to select
        return wake_factors(t_gap, y_gap, p, ops, v=v)
    if not ops.any(felt):
        return 0.0, 0.0
    sub = ops.subset(felt)
    t, y, vs = sub.take(t_gap, y_gap, v)
    c_x, c_z = wake_factors(t, y, sub.params(p), ops, v=vs)
    return sub.put(0.0, c_x), sub.put(0.0, c_z)


def pair_collides(t_gap: Any, y_gap: Any, v_pair: Any, p: Any, ops: Any) -> Any:
    """Whether this car is inside the other's collision ellipse beyond the tolerance
    (``v_pair`` [m/s]: the pair's mean speed, read by the ellipse's distance floor)."""
    return collision_margin(t_gap, y_gap, p, ops, v=v_pair) < -p.tol_collision


def lap_end(model: SimModel, node: Any, lap: Any, ops: Any) -> tuple[Any, Any, Any, Any, Any]:
    """After a step onto mesh node ``node`` with ``lap`` laps done: ``(node, lap, line,
    finished, wrap)``. ``line``: the node is the line (N-1); ``finished``: on the last
    lap; ``wrap``: laps are left, so the race goes on from node 0 of the next lap (the
    caller resets the per-lap counters E_f and E_K2ES there)."""
    line = node == model.n_nodes - 1
    finished = line & (lap + 1 >= model.laps)
    wrap = line & (lap + 1 < model.laps)
    if ops.any(wrap):
        node, lap = ops.where(wrap, 0, node), lap + wrap
    return node, lap, line, finished, wrap
