"""Equilibrium taxonomy of appendix B: compare the two Stackelberg games with Nash.

Costs are lap times (lower is better). With Nash costs ``J_A,N``, ``J_B,N`` and the two
Stackelberg games SG(A,B) (A leads) and SG(B,A):

* SG(i,-i) is *dominant* if leader and follower both do at least as well as in Nash
  (and one strictly better, by more than ``tol``);
* case 1, ``non-dominant``: neither is dominant, both are disequilibria;
* case 2, ``dominant``: exactly one is, and it is the equilibrium both agree on;
* case 3, both dominant, then by the relative Stackelberg values:
  ``concurrent`` (one player does better as follower than as leader and the other
  better as leader: both agree the latter leads), ``nonconcurrent`` (both do better
  leading: disequilibria), ``stalemate`` (both do better following: disequilibria).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class GameCosts:
    """Lap times [s] of players A and B in the three games."""

    nash: tuple[float, float]  # (J_A,N, J_B,N)
    a_leads: tuple[float, float]  # SG(A,B): (J_A,L, J_B,F)
    b_leads: tuple[float, float]  # SG(B,A): (J_A,F, J_B,L)


@dataclass(frozen=True)
class Classification:
    """Result of :func:`classify`."""

    case: str  # non-dominant | dominant | concurrent | nonconcurrent | stalemate
    dominant: tuple[str, ...]  # the dominant games among "SG(A,B)", "SG(B,A)"
    equilibrium: str | None  # the game both players agree on, if any
    explanation: str


def _better_or_equal(x: float, ref: float, tol: float) -> bool:
    return x <= ref + tol


def is_dominant(
    leader_cost: float,
    follower_cost: float,
    leader_nash: float,
    follower_nash: float,
    tol: float = 1e-4,
) -> bool:
    """Both players at least as good as in Nash, one strictly better (by > tol)."""
    both = _better_or_equal(leader_cost, leader_nash, tol) and _better_or_equal(
        follower_cost, follower_nash, tol
    )
    strict = leader_cost < leader_nash - tol or follower_cost < follower_nash - tol
    return both and strict


def classify(costs: GameCosts, tol: float = 1e-4) -> Classification:
    """Classify the solution set {NG, SG(A,B), SG(B,A)} (appendix B); ``tol`` [s]."""
    (a_n, b_n), (a_l, b_f), (a_f, b_l) = costs.nash, costs.a_leads, costs.b_leads
    dom_ab = is_dominant(a_l, b_f, a_n, b_n, tol)
    dom_ba = is_dominant(b_l, a_f, b_n, a_n, tol)
    dominant = tuple(g for g, d in (("SG(A,B)", dom_ab), ("SG(B,A)", dom_ba)) if d)
    if not dominant:
        return Classification(
            "non-dominant", dominant, None, "no Stackelberg game improves both players on Nash"
        )
    if len(dominant) == 1:
        return Classification(
            "dominant", dominant, dominant[0], f"only {dominant[0]} improves both players on Nash"
        )
    a_pref = _preference(a_l, a_f, tol)
    b_pref = _preference(b_l, b_f, tol)
    if a_pref == b_pref == "lead":
        return Classification(
            "nonconcurrent", dominant, None, "both do better under their own leadership"
        )
    if a_pref == b_pref == "follow":
        return Classification("stalemate", dominant, None, "both do better as followers")
    if a_pref == b_pref == "indifferent":
        return Classification(
            "concurrent", dominant, None, "both are indifferent between leading and following"
        )
    leader = "A" if "lead" in (a_pref,) or b_pref == "follow" else "B"
    game = "SG(A,B)" if leader == "A" else "SG(B,A)"
    return Classification(
        "concurrent", dominant, game, f"the preferences agree: both prefer {leader} to lead"
    )


def _preference(lead_cost: float, follow_cost: float, tol: float) -> str:
    """What a player prefers, by its costs as leader and as follower."""
    if lead_cost < follow_cost - tol:
        return "lead"
    if follow_cost < lead_cost - tol:
        return "follow"
    return "indifferent"
