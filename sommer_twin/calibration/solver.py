"""Levenberg-Marquardt for multiple shooting: parameters plus per-segment initial states.

The unknowns are p physical parameters (internal, unconstrained values phi) and, for
each of K segments, m initial states.  A segment's states move only that segment's
residuals, so the Gauss-Newton matrix is an arrow::

    [ A    B_1 ... B_K ]        A   = J_p^T J_p             (p x p)
    [ B_1' D_1         ]        B_k = J_p,k^T J_s,k         (p x m)
    [ ...      ...     ]        D_k = J_s,k^T J_s,k         (m x m)
    [ B_K'         D_K ]

and each damped step is solved exactly through the Schur complement
``S = A - sum_k B_k D_k^-1 B_k^T`` (one p x p solve and K small ones).  The Jacobian is
a forward difference of the compiled model: one evaluation per parameter, and one per
*state* for all segments at once (perturbing state q of every segment together gives
every segment's column for q, since no segment sees another's start): p + m + 1 model
evaluations per iteration, whatever K.

Why not ``scipy.optimize.least_squares``: dense, its exact solver needs the full
(rows x (p + K m)) Jacobian (280 MB for 70 s at 500 Hz with 35 segments); with
``jac_sparsity`` and the iterative ``lsmr`` trust-region solver it stopped at
``xtol`` with the nuisance gradient far from zero, k_m and R_m 2 standard errors off
(measured on Section 5), after 158-2,592 evaluations where this solve took 144-207.  The exact arrow solve
converges in 10-15 iterations.  Bounds need no special handling: the parameters enter
through log/logit transforms (:class:`~.problem.FreeParameter`).

Convergence: the cost is half the sum of residuals weighted by 1/sigma, so a cost
decrease below ``tol`` (1e-3) moves the estimate by well under a tenth of a standard
error; once the weights are the residuals' own (cost ~ rows/2), ``rtol`` 1e-8 of the
cost is of the same order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["LMResult", "levenberg_marquardt", "jacobian", "ArrowSystem"]


@dataclass
class LMResult:
    """Where Levenberg-Marquardt stopped (internal parameter values)."""

    phi: np.ndarray
    nuisance: np.ndarray
    residuals: np.ndarray
    cost: float
    iterations: int
    converged: bool
    message: str
    #: (J_p, J_s) of the last iteration (at the iterate before the last, tiny, step)
    jacobians: tuple = None


class ArrowSystem:
    """The Gauss-Newton blocks of the arrow matrix at one point, with damped solves.

    Parameters
    ----------
    jp : ndarray (rows, p)
        Jacobian of the residuals by the parameters.
    js : ndarray (rows, m)
        Jacobian by the initial states; row block ``seg_rows[k]`` belongs to segment k.
    r : ndarray (rows,)
        Residuals.
    seg_rows : list of slice
    """

    def __init__(self, jp, js, r, seg_rows):
        self.seg_rows = seg_rows
        self.p = jp.shape[1]
        self.m = js.shape[1]
        self.A = jp.T @ jp
        self.gp = jp.T @ r
        self.B, self.D, self.gs = [], [], []
        for rows in seg_rows:
            jpk, jsk = jp[rows], js[rows]
            self.B.append(jpk.T @ jsk)
            self.D.append(jsk.T @ jsk)
            self.gs.append(jsk.T @ r[rows])
        self.jp, self.js = jp, js
        self._dinv = None
        self._schur = None

    @property
    def d_inverse(self) -> list:
        """Pseudo-inverses of the D_k (computed once)."""
        if self._dinv is None:
            self._dinv = [np.linalg.pinv(D) if self.m else np.zeros((0, 0)) for D in self.D]
        return self._dinv

    def step(self, mu: float):
        """The Levenberg-Marquardt step (dphi, dS) with Marquardt's diagonal damping ``mu``."""
        A = self.A + mu * np.diag(np.diag(self.A)) + 1e-14 * np.trace(self.A) * np.eye(self.p)
        S = A.copy()
        rhs = -self.gp.copy()
        solves = []
        for B, D, g in zip(self.B, self.D, self.gs):
            Dd = D + mu * np.diag(np.diag(D)) + 1e-12 * (np.trace(D) + 1e-300) * np.eye(self.m)
            X = np.linalg.solve(Dd, np.column_stack([B.T, g])) if self.m else np.zeros((0, self.p + 1))
            solves.append(X)
            S -= B @ X[:, :self.p]
            rhs += B @ X[:, self.p]
        dphi = np.linalg.solve(S, rhs) if self.p else np.zeros(0)
        ds = np.array([-(X[:, self.p] + X[:, :self.p] @ dphi) for X in solves]) if self.m else \
            np.zeros((len(self.B), 0))
        return dphi, ds

    def schur(self) -> np.ndarray:
        """Undamped Schur complement ``A - sum B_k D_k^+ B_k^T`` (the information on the
        parameters once the initial states are estimated too)."""
        if self._schur is None:
            S = self.A.copy()
            for B, Di in zip(self.B, self.d_inverse):
                if self.m:
                    S -= B @ Di @ B.T
            self._schur = S
        return self._schur

    def parameter_shift(self, dr) -> np.ndarray:
        """Linearised change of the parameter estimate when the residuals change by ``dr``."""
        g = self.jp.T @ dr
        for rows, B, Di in zip(self.seg_rows, self.B, self.d_inverse):
            if self.m:
                g -= B @ (Di @ (self.js[rows].T @ dr[rows]))
        return -np.linalg.solve(self.schur(), g)


def jacobian(residual, phi, nuisance, r0, phi_steps, state_scales, seg_rows):
    """Forward-difference Jacobians ``(J_p, J_s)`` at ``(phi, nuisance)``.

    ``residual(phi, nuisance)`` returns the residual vector (or None where the model
    diverges: then the step is taken backwards).  One evaluation per parameter, one per
    initial-state component for all segments together.
    """
    rows = r0.size
    p = phi.size
    m = nuisance.shape[1]
    jp = np.empty((rows, p))
    for j in range(p):
        for sign in (1.0, -1.0):
            h = sign * phi_steps[j]
            ph = phi.copy()
            ph[j] += h
            r = residual(ph, nuisance)
            if r is not None:
                jp[:, j] = (r - r0) / h
                break
        else:
            jp[:, j] = 0.0
    js = np.empty((rows, m))
    for q in range(m):
        for sign in (1.0, -1.0):
            h = sign * 1e-6 * np.maximum(np.abs(nuisance[:, q]), state_scales[q])
            nu = nuisance.copy()
            nu[:, q] += h
            r = residual(phi, nu)
            if r is not None:
                d = r - r0
                for k, sl in enumerate(seg_rows):
                    js[sl, q] = d[sl] / h[k]
                break
        else:
            js[:, q] = 0.0
    return jp, js


def levenberg_marquardt(residual, phi0, nuisance0, phi_steps, state_scales, seg_rows, *, tol: float = 1e-3,
                        rtol: float = 1e-8, max_iterations: int = 60, mu0: float = 1.0, callback=None) -> LMResult:
    """Minimise ``0.5 |residual(phi, nuisance)|^2`` over parameters and initial states.

    Parameters
    ----------
    residual : callable
        ``residual(phi, nuisance) -> ndarray or None`` (None: the model diverged).
    phi0 : ndarray (p,)
        Internal parameter values to start from.
    nuisance0 : ndarray (K, m)
        Initial states of the segments to start from.
    phi_steps : ndarray (p,)
        Forward-difference steps of the parameters.
    state_scales : ndarray (m,)
        Typical size of each state (relative steps below it become absolute).
    seg_rows : list of slice
        Residual rows of each segment.
    tol, rtol : float
        Stop when an accepted step lowers the cost by less than ``tol`` or ``rtol`` times
        the cost (the second ends the first pass early when the residual weights are still
        far too large, as for a noise-free bag, where the first guess of the noise is tiny).
    mu0 : float
        Initial Marquardt damping (1: cautious first steps; a Gauss-Newton first step
        from a 10 % wrong model overshoots into another basin).
    callback : callable, optional
        ``callback(iteration, cost, phi)`` after each accepted step.

    Returns
    -------
    LMResult
    """
    phi = np.asarray(phi0, dtype=np.float64).copy()
    nu = np.asarray(nuisance0, dtype=np.float64).copy()
    r = residual(phi, nu)
    if r is None:
        raise FloatingPointError("the model diverges at the starting values")
    cost = 0.5 * float(r @ r)
    mu = mu0
    for it in range(1, max_iterations + 1):
        jp, js = jacobian(residual, phi, nu, r, phi_steps, state_scales, seg_rows)
        system = ArrowSystem(jp, js, r, seg_rows)
        accepted = False
        while mu < 1e12:
            try:
                dphi, dnu = system.step(mu)
            except np.linalg.LinAlgError:
                mu *= 10.0
                continue
            if not (np.all(np.isfinite(dphi)) and np.all(np.isfinite(dnu))):
                mu *= 10.0
                continue
            r1 = residual(phi + dphi, nu + dnu)
            c1 = 0.5 * float(r1 @ r1) if r1 is not None else math.inf
            if c1 < cost:
                decrease = cost - c1
                phi, nu, r, cost = phi + dphi, nu + dnu, r1, c1
                mu = max(mu / 5.0, 1e-9)
                accepted = True
                break
            mu *= 10.0
        if callback is not None:
            callback(it, cost, phi)
        if not accepted:
            return LMResult(phi, nu, r, cost, it, True, "no damped step lowers the cost further", (jp, js))
        if decrease < max(tol, rtol * cost):
            return LMResult(phi, nu, r, cost, it, True, f"cost decrease {decrease:.2g} < {max(tol, rtol * cost):.2g}",
                            (jp, js))
    return LMResult(phi, nu, r, cost, max_iterations, False, f"not converged in {max_iterations} iterations",
                    (jp, js))
