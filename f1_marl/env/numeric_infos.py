"""The infos of :class:`~f1_marl.env.F1RacingEnv` as flat, fixed-size numbers per agent
(``infos="numeric"``), for array-based libraries (TorchRL, BenchMARL) that turn every
info entry into a tensor; the rich dict (``infos="dict"``) stays the default.

Every agent gets the same keys, in this order (units SI, as in the dict infos):

* ``state_<x>`` for x in v, E_f, E_b, t, E_K2ES, y, phi (``info["state"]``);
* ``s`` [m], ``node``, ``lap`` (whole numbers as ints);
* ``wake_C_x``, ``wake_C_z`` (``info["wake"]``);
* ``controls_<u>`` for u in P_f, P_k, P_brk, P_K2ES [W], a_lat [m/s^2] (the applied
  controls; 0 at reset, before any step);
* ``projection_<limit>`` for every limit of :data:`f1_marl.sim.LIMITS` (the violation
  projected away on the step, in that limit's unit; 0 where the limit did not act);
* the flags ``infeasible``, ``off_track``, ``wall``, ``collision``, ``stalled``,
  ``spun``, ``finished`` (bool);
* ``retired`` (bool) and ``retired_<reason>`` for every reason of
  :data:`f1_marl.env.rules.RETIRE_REASONS` (the dict's reason string, one-hot);
* ``lap_time_<k>`` for k = 1 .. laps and ``sector_time_<k>`` for k = 1 .. laps x
  sectors [s] (0 until timed; ``laps_timed`` and ``sectors_timed`` count the timed ones);
* ``gap_t_<car>`` [s], ``gap_y_<car>`` [m] and ``gap_racing_<car>`` (bool) for every car
  of the scenario, the agent itself included (so that all agents share the keys): this
  car minus that one while that car races (the dict's ``gaps``), else 0 and False;
* ``observed_v_<car>`` [m/s] and ``observed_phi_<car>`` [rad] for every car: that
  car's speed and heading while it races (the dict's ``observed``), else 0;
* ``override`` (bool) where a car of the scenario has an override curve (2026 rules).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from f1_marl.env.rules import RETIRE_REASONS
from f1_marl.physics import CONTROL_NAMES, STATE_NAMES
from f1_marl.sim import LIMITS

INFO_LAYOUTS = ("dict", "numeric")
"""Values of the envs' ``infos`` argument: the rich dict (default) or flat numbers."""

FLAGS = ("infeasible", "off_track", "wall", "collision", "stalled", "spun", "finished")

Number = float | int | bool


@dataclass(frozen=True)
class NumericInfos:
    """The flat info layout of one env: its cars, laps, sectors and whether the
    override flag is reported; :meth:`flatten` turns a dict info into it."""

    cars: tuple[str, ...]
    laps: int
    sectors: int
    override: bool

    @property
    def keys(self) -> tuple[str, ...]:
        """Every key of a flat info, in order (the same for every agent)."""
        keys = [f"state_{x}" for x in STATE_NAMES]
        keys += ["s", "node", "lap", "wake_C_x", "wake_C_z"]
        keys += [f"controls_{u}" for u in CONTROL_NAMES]
        keys += [f"projection_{limit}" for limit in LIMITS]
        keys += list(FLAGS)
        keys += ["retired", *(f"retired_{r}" for r in RETIRE_REASONS)]
        keys += [f"lap_time_{k}" for k in range(1, self.laps + 1)] + ["laps_timed"]
        keys += [f"sector_time_{k}" for k in range(1, self.laps * self.sectors + 1)]
        keys += ["sectors_timed"]
        for car in self.cars:
            keys += [f"gap_t_{car}", f"gap_y_{car}", f"gap_racing_{car}"]
        for car in self.cars:
            keys += [f"observed_v_{car}", f"observed_phi_{car}"]
        if self.override:
            keys.append("override")
        return tuple(keys)

    def flatten(self, info: Mapping[str, Any]) -> dict[str, Number]:
        """The flat numbers of one agent's dict ``info`` (:meth:`keys`, in order). A key
        of ``info`` this layout does not know raises a KeyError: no content is dropped
        silently."""
        out: dict[str, Number] = {}
        for key, value in info.items():
            handler = _HANDLERS.get(key)
            if handler is None:
                raise KeyError(f"info key {key!r} has no numeric form (f1_marl.env.numeric_infos)")
            handler(self, value, out)
        if not self.override:
            out.pop("override", None)
        return {key: out[key] for key in self.keys}


def _state(layout: NumericInfos, value: Mapping[str, float], out: dict) -> None:
    out.update({f"state_{x}": float(value[x]) for x in STATE_NAMES})


def _scalar(name: str, kind: Callable[[Any], Number]) -> Callable[..., None]:
    def put(layout: NumericInfos, value: Any, out: dict) -> None:
        out[name] = kind(value)

    return put


def _wake(layout: NumericInfos, value: Mapping[str, float], out: dict) -> None:
    out["wake_C_x"], out["wake_C_z"] = float(value["C_x"]), float(value["C_z"])


def _controls(layout: NumericInfos, value: Mapping[str, float], out: dict) -> None:
    out.update({f"controls_{u}": float(value.get(u, 0.0)) for u in CONTROL_NAMES})


def _projections(layout: NumericInfos, value: Mapping[str, float], out: dict) -> None:
    out.update({f"projection_{limit}": float(value.get(limit, 0.0)) for limit in LIMITS})


def _retired(layout: NumericInfos, value: str | None, out: dict) -> None:
    out["retired"] = value is not None
    out.update({f"retired_{r}": value == r for r in RETIRE_REASONS})


def _times(name: str, slots: Callable[[NumericInfos], int]) -> Callable[..., None]:
    def put(layout: NumericInfos, value: Sequence[float], out: dict) -> None:
        n = slots(layout)
        times = [float(t) for t in value[:n]]
        out.update({f"{name}_time_{k + 1}": t for k, t in enumerate(times)})
        out.update({f"{name}_time_{k + 1}": 0.0 for k in range(len(times), n)})
        out[f"{name}s_timed"] = len(times)

    return put


def _gaps(layout: NumericInfos, value: Mapping[str, tuple[float, float]], out: dict) -> None:
    for car in layout.cars:
        t_gap, y_gap = value.get(car, (0.0, 0.0))
        out[f"gap_t_{car}"], out[f"gap_y_{car}"] = float(t_gap), float(y_gap)
        out[f"gap_racing_{car}"] = car in value


def _observed(layout: NumericInfos, value: Mapping[str, Mapping[str, float]], out: dict) -> None:
    for car in layout.cars:
        seen = value.get(car, {})
        out[f"observed_v_{car}"] = float(seen.get("v", 0.0))
        out[f"observed_phi_{car}"] = float(seen.get("phi", 0.0))


_HANDLERS: dict[str, Callable[[NumericInfos, Any, dict], None]] = {
    "state": _state,
    "s": _scalar("s", float),
    "node": _scalar("node", int),
    "lap": _scalar("lap", int),
    "wake": _wake,
    "controls": _controls,
    "projections": _projections,
    "retired": _retired,
    "lap_times": _times("lap", lambda layout: layout.laps),
    "sector_times": _times("sector", lambda layout: layout.laps * layout.sectors),
    "gaps": _gaps,
    "observed": _observed,
    "override": _scalar("override", bool),
    **{flag: _scalar(flag, bool) for flag in FLAGS},
}

__all__ = ["INFO_LAYOUTS", "NumericInfos", "FLAGS"]
