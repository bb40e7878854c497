"""The three case studies' results as data, from a sweep's output folder.

Each function reads the sweep's records and solutions (``f1-marl sweep ... --out DIR``)
and returns one JSON-friendly dict: the per-case figures, the checks of the paper's
qualitative results, and the paper's numbers beside ours. Cases that did not converge
to a verified result are listed under ``not_converged`` with their status, never used.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from f1_marl.fileio import inside
from f1_marl.games.taxonomy import GameCosts, classify
from f1_marl.ocp.solution import Solution
from f1_marl.studies.overtakes import last_overtake, solution_overtakes
from f1_marl.studies.situations import find_situations
from f1_marl.sweep.execute import case_record_ok, replay_figures
from f1_marl.sweep.runner import finished_records

# The paper's numbers (section "Results"): case study 1 at the three situations.
PAPER_SITUATIONS = {
    "slow corner": {"y_gap_m": -3.3, "C_x_int": 0.02, "C_z_int": 0.0},
    "straight": {"y_gap_m": 0.0, "C_x_int": 0.13, "C_z_int": 0.24},
    "high-speed corner": {"y_gap_m": 0.85, "C_x_int": 0.084, "C_z_int": 0.042},
}
# Case study 3: last overtake near s = 5400 m at 0 MJ, moving to about 800 m at -2 MJ.
PAPER_LAST_OVERTAKE_S = {0.0: 5400.0, -2.0e6: 800.0}


def sweep_results(out_dir: str | Path) -> tuple[list[tuple[dict, Solution]], list[dict]]:
    """([(record, solution)] of the usable cases, [record] of the others) of a sweep's
    output folder, in the order the records were written. Usable: converged, verified
    where verification applies and, for a verified game, replayed consistently in the
    environment (checked here for records written before the sweep checked it; status
    ``not_replayable``)."""
    out_dir = Path(out_dir)
    good, bad = [], []
    for record in finished_records(out_dir).values():
        if case_record_ok(record) and record.get("solution"):
            solution = Solution.load(inside(out_dir, record["solution"]))
            if "replay" not in record:  # written before the sweep checked replays
                record = {**record, **replay_figures(solution, record.get("verified"))}
                if not case_record_ok(record):
                    bad.append(record)
                    continue
            good.append((record, solution))
        else:
            bad.append(record)
    return good, bad


def _not_converged(bad: list[dict]) -> list[dict]:
    return [{k: r.get(k) for k in ("case", "status", "converged", "verified",
                                   "exploitability_s", "replay", "error")} for r in bad]


def _replay_error(record: dict) -> float | None:
    """The largest lap-time error [s] of the case's replay in the environment (every
    usable game case replayed consistently: within 1 ms, no projection)."""
    return (record.get("replay") or {}).get("max_abs_lap_time_error_s")


def _gap_of(solution: Solution, car: str = "B", other: str = "A") -> float:
    """Initial time gap t_init,car - t_init,other [s]."""
    return solution.car(car).t_init - solution.car(other).t_init


def trajectories_study(out_dir: str | Path, case: str | None = None) -> dict[str, Any]:
    """Case study 1: the situations of the Nash solution with B behind (``case``, or
    the first usable Nash case with B starting behind)."""
    good, bad = sweep_results(out_dir)
    chosen = [(r, s) for r, s in good if (case is None and r["game"] == "nash"
                                          and _gap_of(s) > 0) or r["case"] == case]
    if not chosen:
        raise ValueError(f"{out_dir}: no usable Nash case with B behind"
                         + (f" named {case!r}" if case else ""))
    record, solution = chosen[0]
    situations = find_situations(solution)
    rows = []
    for sit in situations:
        rows.append({**sit.as_dict(), "paper": PAPER_SITUATIONS[sit.kind]})
    return {
        "study": "trajectories",
        "case": record["case"],
        "track": solution.scenario.track_name,
        "lap_time_s": solution.lap_times(),
        "exploitability_s": record.get("exploitability_s"),
        "replay_lap_error_s": _replay_error(record),
        "situations": rows,
        "not_converged": _not_converged(bad),
    }


def mirror_error(first: Solution, second: Solution) -> float:
    """max |t_gap_1(s) + t_gap_2(s)| [s]: 0 when ``second`` is ``first`` with the cars'
    places swapped (same mesh)."""
    g1, _ = first.gap("B", "A")
    g2, _ = second.gap("B", "A")
    return float(np.max(np.abs(g1 + g2)))


def games_study(out_dir: str | Path) -> dict[str, Any]:
    """Case study 2: the six games (Nash, SG A leads, SG B leads x B behind/ahead), the
    symmetry checks and the taxonomy (appendix B) for each start."""
    good, bad = sweep_results(out_dir)
    by_key: dict[tuple[str, str | None, str], tuple[dict, Solution]] = {}
    cases = []
    for record, sol in good:
        start = "B behind" if _gap_of(sol) > 0 else "B ahead"
        by_key[(record["game"], record.get("leader"), start)] = (record, sol)
        t_gap, _ = sol.gap("B", "A")
        cases.append({
            "case": record["case"], "game": record["game"], "leader": record.get("leader"),
            "start": start, "lap_time_s": sol.lap_times(),
            "exploitability_s": record.get("exploitability_s"),
            "replay_lap_error_s": _replay_error(record),
            "t_gap_init_s": float(t_gap[0]), "t_gap_final_s": float(t_gap[-1]),
            "overtakes": [o.__dict__ for o in solution_overtakes(sol)],
        })
    checks: dict[str, Any] = {}
    pairs = {
        "nash_mirrored": (("nash", None, "B behind"), ("nash", None, "B ahead")),
        # swapping places and roles is the same problem (the paper's check)
        "sg_leader_ahead_mirrored": (("stackelberg", "A", "B behind"),
                                     ("stackelberg", "B", "B ahead")),
        "sg_leader_behind_mirrored": (("stackelberg", "A", "B ahead"),
                                      ("stackelberg", "B", "B behind")),
    }
    for name, (k1, k2) in pairs.items():
        if k1 in by_key and k2 in by_key:
            checks[name + "_max_error_s"] = mirror_error(by_key[k1][1], by_key[k2][1])
    taxonomy = {}
    for start in ("B behind", "B ahead"):
        keys = [("nash", None, start), ("stackelberg", "A", start), ("stackelberg", "B", start)]
        if all(k in by_key for k in keys):
            laps = [by_key[k][1].lap_times() for k in keys]
            c = classify(GameCosts(*((lap["A"], lap["B"]) for lap in laps)))
            taxonomy[start] = {"case": c.case, "equilibrium": c.equilibrium,
                               "explanation": c.explanation}
    return {"study": "games-compared", "cases": cases, "checks": checks,
            "taxonomy": taxonomy, "not_converged": _not_converged(bad)}


def energy_study(out_dir: str | Path) -> dict[str, Any]:
    """Case study 3: per case B's energy target, every overtake and the last one of B
    (``last_overtake_s`` None when B never overtakes), sorted by energy target, and the
    span [m] of the straight the cars start on (``start_straight_s``)."""
    good, bad = sweep_results(out_dir)
    cases = []
    for record, sol in good:
        overtakes = solution_overtakes(sol)
        last = last_overtake(overtakes, "B")
        y_b = None if last is None else float(np.interp(last.s, sol.s, sol.car("B").state("y")))
        t_gap, _ = sol.gap("B", "A")
        cases.append({
            "case": record["case"],
            "dE_b_target_B_J": sol.scenario.car("B").params.dE_b_target,
            "dE_b_target_A_J": sol.scenario.car("A").params.dE_b_target,
            "lap_time_s": sol.lap_times(),
            "exploitability_s": record.get("exploitability_s"),
            "overtakes": [o.__dict__ for o in overtakes],
            "last_overtake_s": None if last is None else last.s,
            "y_B_m": y_b,
            "B_finishes_ahead": bool(t_gap[-1] < 0),
            "status": record.get("status"),
            "replay_lap_error_s": _replay_error(record),
            "start_case": record.get("start_case"),  # solved from this neighbour's solution
        })
    cases.sort(key=lambda c: -c["dE_b_target_B_J"])
    straight = None
    if good:  # the straight the cars start on (found by code), to place the overtakes
        mesh = good[0][1].scenario.mesh()
        on_start = [st for st in mesh.straights() if st.start_s <= 0.0 < st.start_s + st.length]
        first = on_start[0] if on_start else None
        if first is not None:
            straight = [float(first.start_s), float(first.start_s + first.length)]
    return {"study": "energy-overtake", "cases": cases, "start_straight_s": straight,
            "paper_last_overtake_s": {f"{k:g}": v for k, v in PAPER_LAST_OVERTAKE_S.items()},
            "not_converged": _not_converged(bad)}
