"""KKT conditions of one car's problem with respect to its own variables.

For an :class:`~f1_marl.ocp.transcription.AgentProblem` (other cars as symbols ``q``)
the Lagrangian is ``L = J + lam' h + mu' c`` with every finite one-sided inequality
written ``c_j(w, p, q) <= 0``: the variable bounds (``lb - w <= 0``, ``w - ub <= 0``) and
the general rows (``lbg - g <= 0``, ``g - ubg <= 0``). The conditions are

* stationarity ``dL/dw = 0`` (the other cars' variables ``q`` held constant),
* primal feasibility ``h = 0``, ``c <= 0`` (kept in the problem's own form: bounds on w
  and ``lbg <= g <= ubg``),
* dual feasibility ``mu >= 0``,
* complementarity, relaxed by Scholtes: ``mu_j c_j >= -eps``.

Multipliers map one to one onto IPOPT's (CasADi's sign convention: ``lam_x``/``lam_g``
positive where an upper bound is active, negative for a lower one), so a single-car
solve warm-starts a game and a game's multipliers warm-start a best response.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from f1_marl.ocp.transcription import AgentProblem


@dataclass
class KKTBlock:
    """Multiplier symbols and KKT expressions of one car (see module docstring)."""

    problem: AgentProblem
    lam: ca.SX  # (n_h,) equality multipliers
    mu: ca.SX  # (m,) inequality multipliers, >= 0
    c: ca.SX  # (m,) inequality functions, <= 0 when feasible
    stationarity: ca.SX  # (n_w,) gradient of the Lagrangian w.r.t. the car's own w
    bound_var: np.ndarray  # (m_b,) index in w of each bound row
    bound_side: np.ndarray  # (m_b,) +1 upper, -1 lower
    g_row: np.ndarray  # (m - m_b,) index in g of each general inequality row
    g_side: np.ndarray  # (m - m_b,) +1 upper, -1 lower

    @property
    def n_bound_rows(self) -> int:
        """Number of inequality rows that are variable bounds (they come first)."""
        return int(self.bound_var.size)

    def matches_ipopt(self, lam_x: np.ndarray, lam_g: np.ndarray) -> bool:
        """Whether IPOPT multipliers ``(lam_x, lam_g)`` have this problem's layout (a
        car's solo lap has the same variables but no collision rows)."""
        n_w = int(self.problem.w.shape[0])
        n_hg = int(self.problem.h.shape[0]) + int(self.problem.g.shape[0])
        return np.shape(lam_x) == (n_w,) and np.shape(lam_g) == (n_hg,)

    def multipliers_from_ipopt(
        self, lam_x: np.ndarray, lam_g: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(lam, mu) from IPOPT's multipliers of the single-car NLP [h; g]."""
        if not self.matches_ipopt(lam_x, lam_g):
            raise ValueError(
                f"{self.problem.name}: multipliers of another layout (lam_x "
                f"{np.shape(lam_x)}, lam_g {np.shape(lam_g)}) for this problem"
            )
        n_h = int(self.problem.h.shape[0])
        lam = np.asarray(lam_g[:n_h], float)
        lam_gen = np.asarray(lam_g[n_h:], float)
        mu_b = np.maximum(self.bound_side * np.asarray(lam_x, float)[self.bound_var], 0.0)
        mu_g = np.maximum(self.g_side * lam_gen[self.g_row], 0.0)
        return lam, np.concatenate([mu_b, mu_g])

    def multipliers_to_ipopt(
        self, lam: np.ndarray, mu: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """IPOPT's (lam_x, lam_g) of the single-car NLP from (lam, mu)."""
        n_w = int(self.problem.w.shape[0])
        n_g = int(self.problem.g.shape[0])
        m_b = self.n_bound_rows
        lam_x = np.zeros(n_w)
        np.add.at(lam_x, self.bound_var, self.bound_side * mu[:m_b])
        lam_gen = np.zeros(n_g)
        np.add.at(lam_gen, self.g_row, self.g_side * mu[m_b:])
        return lam_x, np.concatenate([np.asarray(lam, float), lam_gen])


def _one_sided(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices and sides (+1 upper, -1 lower) of the finite sides of lower <= . <= upper."""
    lo = np.flatnonzero(np.isfinite(lower))
    hi = np.flatnonzero(np.isfinite(upper))
    index = np.concatenate([lo, hi])
    side = np.concatenate([-np.ones(lo.size), np.ones(hi.size)])
    order = np.argsort(index, kind="stable")
    return index[order], side[order]


def kkt_block(problem: AgentProblem) -> KKTBlock:
    """The KKT conditions of ``problem`` w.r.t. its own variables ``w``."""
    name = problem.name
    if np.any(problem.lbw == problem.ubw):
        raise ValueError(f"{name}: fixed variables must be parameters, not equal bounds")
    bound_var, bound_side = _one_sided(problem.lbw, problem.ubw)
    g_row, g_side = _one_sided(problem.lbg, problem.ubg)
    w, g = problem.w, problem.g
    lb = np.where(bound_side > 0, problem.ubw[bound_var], problem.lbw[bound_var])
    glim = np.where(g_side > 0, problem.ubg[g_row], problem.lbg[g_row])
    c_bound = bound_side * (w[bound_var.tolist()] - lb) if bound_var.size else ca.SX(0, 1)
    c_gen = g_side * (g[g_row.tolist()] - glim) if g_row.size else ca.SX(0, 1)
    c = ca.vertcat(c_bound, c_gen)
    lam = ca.SX.sym(f"lam_{name}", int(problem.h.shape[0]))
    mu = ca.SX.sym(f"mu_{name}", int(c.shape[0]))
    # dL/dw: the bound rows are linear, so their part is written directly.
    smooth = problem.J + ca.dot(lam, problem.h)
    if g_row.size:
        mu_g = mu[bound_var.size :]
        smooth = smooth + ca.dot(mu_g, c_gen)
    grad = ca.gradient(smooth, w)
    if bound_var.size:  # sparse scatter of +-mu onto the bounded entries
        scatter = ca.DM.triplet(
            bound_var.tolist(),
            list(range(bound_var.size)),
            ca.DM(bound_side),
            int(w.shape[0]),
            bound_var.size,
        )
        grad = grad + ca.mtimes(scatter, mu[: bound_var.size])
    return KKTBlock(
        problem=problem,
        lam=lam,
        mu=mu,
        c=c,
        stationarity=grad,
        bound_var=bound_var,
        bound_side=bound_side,
        g_row=g_row,
        g_side=g_side,
    )
