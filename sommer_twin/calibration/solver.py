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
``jac_sparsity`` and the iterative ``lsmr`` trust-region solver it stops at ``xtol``
with the nuisance gradient far from zero, short of the optimum, after many times the
evaluations the exact arrow solve needs.  Bounds need no special handling: the parameters enter
through log/logit transforms (:class:`~.problem.FreeParameter`).

Convergence: the cost is half the sum of residuals weighted by 1/sigma, so a cost
decrease below ``tol`` (1e-3) moves the estimate by well under a tenth of a standard
error; once the weights are the residuals' own (cost ~ rows/2), ``rtol`` 1e-8 of the
cost is of the same order.  Where no damped step lowers the cost at all, the gradient
decides: if the Gauss-Newton model itself promises less than that tolerance (the
decrease ``-g.dx / 2`` of its undamped step), the iterate is a minimum to within it and
the fit has *converged*; if it promises more, the iterate is not a minimum -- a model
that is not smooth there, or a Jacobian the finite differences got wrong -- and the fit
has *stalled* (:attr:`LMResult.status`).

Standard errors (:func:`parameter_covariance`): the inverse of the Schur complement,
except in the directions the data do not determine -- a Jacobian column that is zero
(or at the level of rounding), one the finite differences could not take because the
model diverges on both sides, a parameter the segment starts absorb, a (near-)singular
Schur complement.  Those parameters get NaN, never the 0 that a pseudo-inverse assigns
to a direction without information.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = ["LMResult", "levenberg_marquardt", "jacobian", "Jacobians", "ArrowSystem", "parameter_covariance",
           "CONVERGED", "STALLED", "MAX_ITERATIONS", "SINGULAR", "ROUNDING"]

#: :attr:`LMResult.status`: an accepted step lowered the cost by less than the tolerance, or
#: no step lowers it and the Gauss-Newton model promises less than the tolerance either
CONVERGED = "converged"
#: no damped step lowers the cost although the Gauss-Newton model promises more than the tolerance
STALLED = "stalled"
#: the iteration limit came first
MAX_ITERATIONS = "max_iterations"
#: Marquardt damping (relative to the diagonal) of the step whose predicted decrease judges a
#: stall: it leaves the determined directions alone and keeps a direction with no information
#: (eigenvalue below 1e-6 of the diagonal) from promising a decrease nobody can have
_JUDGE_DAMPING = 1e-6
#: an eigenvalue of the Schur complement scaled to unit diagonal below this is no information:
#: the forward differences (step 1e-6) err by h J''/2, up to ~1e-5 of a column where a run-up
#: through a resonance makes the response strongly nonlinear, so columns closer than that to
#: dependent (eigenvalue ~ their distance squared) are not resolved.  Measured: the static
#: motor's k_m, R_a, R_b, which the speeds see in two combinations only (exactly dependent),
#: gave eigenvalues 3e-11 and 1.3e-10 from the forward differences; a correlation of 0.98
#: is an eigenvalue of 0.02
SINGULAR = 1e-8
#: a parameter whose Schur diagonal is below this fraction of its Gauss-Newton diagonal is
#: all but absorbed by the segment starts
_ABSORBED = 1e-10
#: a Jacobian column whose residual change over its finite-difference step is below this
#: fraction of the weighted prediction's norm is rounding (the RK4 kernel's accumulated
#: rounding is ~1e-14 of a state over a segment), not information
ROUNDING = 1e-12


class Jacobians(NamedTuple):
    """Forward-difference Jacobians at one point.

    ``jp`` (rows, p): by the parameters; ``js`` (rows, m): by the segments' initial
    states; ``diverged``: indices of the parameters whose column could not be taken
    because the model diverges on both sides (their column is 0).
    """

    jp: np.ndarray
    js: np.ndarray
    diverged: tuple = ()


@dataclass
class LMResult:
    """Where Levenberg-Marquardt stopped (internal parameter values).

    ``status`` is :data:`CONVERGED`, :data:`STALLED` or :data:`MAX_ITERATIONS`;
    ``message`` says why in words.
    """

    phi: np.ndarray
    nuisance: np.ndarray
    residuals: np.ndarray
    cost: float
    iterations: int
    status: str
    message: str
    #: :class:`Jacobians` of the last iteration (at the iterate before the last, tiny, step)
    jacobians: Jacobians = None

    @property
    def converged(self) -> bool:
        """A real convergence (not a stall, not the iteration limit)."""
        return self.status == CONVERGED

    @property
    def stalled(self) -> bool:
        return self.status == STALLED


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

    def predicted_decrease(self, mu: float = _JUDGE_DAMPING) -> float:
        """Cost decrease the Gauss-Newton model promises for the step damped by ``mu``:
        ``-(g . dx) / 2`` (exact for the undamped step of a linear model), 0 where the
        step cannot be solved."""
        try:
            dphi, ds = self.step(mu)
        except np.linalg.LinAlgError:
            return 0.0
        g_dx = float(self.gp @ dphi) + sum(float(g @ d) for g, d in zip(self.gs, ds))
        value = -0.5 * g_dx
        return value if math.isfinite(value) else 0.0

    def parameter_shift(self, dr, keep=None) -> np.ndarray:
        """Linearised change of the parameter estimate when the residuals change by ``dr``.

        ``keep`` (indices): move only these parameters, the others held at their values
        (the parameters the data determine; :func:`parameter_covariance`)."""
        g = self.jp.T @ dr
        for rows, B, Di in zip(self.seg_rows, self.B, self.d_inverse):
            if self.m:
                g -= B @ (Di @ (self.js[rows].T @ dr[rows]))
        if keep is None:
            return -np.linalg.solve(self.schur(), g)
        keep = np.asarray(keep, dtype=np.int64)
        out = np.full(self.p, np.nan)
        out[keep] = -np.linalg.solve(self.schur()[np.ix_(keep, keep)], g[keep])
        return out


def parameter_covariance(information, scale: float, *, columns=None, steps=None, prediction_norm: float = 0.0,
                         diverged=(), gauss_newton=None):
    """Covariance of the parameters from the information the data hold on them.

    ``scale * S^-1`` over the parameters the data determine; NaN rows and columns for
    the others, each with its reason.  Not determined: a parameter whose Jacobian column
    the model's divergence on both sides left at 0 (``diverged``), one whose column is
    zero or at the level of rounding (its residual change over the finite-difference step
    ``steps[j]`` below :data:`ROUNDING` of ``prediction_norm``), one whose Schur diagonal
    is below 1e-10 of its Gauss-Newton diagonal (the segment starts absorb it), and every
    parameter with a share in an eigenvector of the Schur complement (scaled to unit
    diagonal) whose eigenvalue is below :data:`SINGULAR` (the data see only a combination
    of them).  The others' covariance is that with the undetermined ones held at their
    values.

    Parameters
    ----------
    information : ndarray (p, p)
        The undamped Schur complement (:meth:`ArrowSystem.schur`), in the internal units.
    scale : float
        The residual variance s^2 (dimensionless: residuals are weighted by 1/sigma).
    columns : ndarray (rows, p), optional
        The parameters' Jacobian columns (for the rounding test).
    steps : ndarray (p,), optional
        Their finite-difference steps (internal units; NaN or 0 for a column known exactly).
    prediction_norm : float
        Norm of the weighted model prediction (model / sigma) at the optimum.
    diverged : sequence of int
        Parameters whose column could not be taken (:attr:`Jacobians.diverged`).
    gauss_newton : ndarray (p, p), optional
        ``J_p^T J_p`` (for the absorbed test).

    Returns
    -------
    (ndarray (p, p), dict)
        The covariance (internal units) and ``{index: reason}`` of the undetermined ones.
    """
    S = np.asarray(information, dtype=np.float64)
    p = S.shape[0]
    reasons = {}
    for j in diverged:
        reasons[int(j)] = "the model diverges on both sides of its value"
    if columns is not None and steps is not None:
        norms = np.linalg.norm(columns, axis=0)
        for j in range(p):
            h = float(steps[j])
            if j not in reasons and h > 0 and norms[j] * h <= ROUNDING * prediction_norm:
                reasons[j] = "the residuals do not change with it"
    diag = np.diag(S).copy()
    for j in range(p):
        if j in reasons:
            continue
        own = float(gauss_newton[j, j]) if gauss_newton is not None else math.nan
        if own > 0 and not diag[j] > _ABSORBED * own:  # (a Schur diagonal that rounding left <= 0 too)
            reasons[j] = "the segments' starting states absorb its effect"
        elif not (diag[j] > 0 and math.isfinite(diag[j])):
            reasons[j] = "the residuals do not change with it"
    keep = [j for j in range(p) if j not in reasons]
    if len(keep) > 1:
        d = np.sqrt(diag[keep])
        scaled = S[np.ix_(keep, keep)] / np.outer(d, d)
        lam, vec = np.linalg.eigh(0.5 * (scaled + scaled.T))
        null = lam < SINGULAR
        if np.any(null):
            share = np.sum(vec[:, null] ** 2, axis=1)
            for i, j in enumerate(keep):
                if share[i] > 1e-6:
                    reasons[j] = "the data determine it only in a combination with others"
            keep = [j for j in range(p) if j not in reasons]
    cov = np.full((p, p), np.nan)
    if keep:
        idx = np.ix_(keep, keep)
        try:
            cov[idx] = scale * np.linalg.inv(S[idx])
        except np.linalg.LinAlgError:
            for j in keep:
                reasons[j] = "the data determine it only in a combination with others"
            keep = []
    return cov, reasons


def jacobian(residual, phi, nuisance, r0, phi_steps, state_scales, seg_rows, linear=None) -> Jacobians:
    """Forward-difference Jacobians at ``(phi, nuisance)``.

    ``residual(phi, nuisance)`` returns the residual vector (or None where the model
    diverges: then the step is taken backwards; where it diverges both ways the column is
    0 and the parameter is listed in :attr:`Jacobians.diverged`).  One evaluation per
    parameter, one per initial-state component for all segments together.  ``linear``
    (rows, b): the exact columns of the last b parameters, which enter the residuals
    linearly (per-channel offsets): no evaluation for them.
    """
    rows = r0.size
    p = phi.size
    m = nuisance.shape[1]
    b = 0 if linear is None else linear.shape[1]
    jp = np.empty((rows, p))
    diverged = []
    for j in range(p - b):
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
            diverged.append(j)
    if b:
        jp[:, p - b:] = linear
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
    return Jacobians(jp, js, tuple(diverged))


def levenberg_marquardt(residual, phi0, nuisance0, phi_steps, state_scales, seg_rows, *, tol: float = 1e-3,
                        rtol: float = 1e-8, max_iterations: int = 60, mu0: float = 1.0, linear=None,
                        callback=None) -> LMResult:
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
        Converged when an accepted step lowers the cost by less than ``tol`` or ``rtol``
        times the cost (the second ends the first pass early when the residual weights are
        still far too large, as for a noise-free bag, where the first guess of the noise is
        tiny) -- or when no damped step lowers it and the Gauss-Newton step promises less
        than that either.  No step lowering it while the Gauss-Newton step promises more
        is a stall.
    mu0 : float
        Initial Marquardt damping (1: cautious first steps; a Gauss-Newton first step
        from a 10 % wrong model overshoots into another basin).
    linear : ndarray (rows, b), optional
        Exact Jacobian columns of the last b parameters (:func:`jacobian`).
    callback : callable, optional
        ``callback(iteration, cost, phi)`` after each accepted step.

    Returns
    -------
    LMResult
        ``status`` :data:`CONVERGED`, :data:`STALLED` or :data:`MAX_ITERATIONS`.
    """
    phi = np.asarray(phi0, dtype=np.float64).copy()
    nu = np.asarray(nuisance0, dtype=np.float64).copy()
    r = residual(phi, nu)
    if r is None:
        raise FloatingPointError("the model diverges at the starting values")
    cost = 0.5 * float(r @ r)
    mu = mu0
    jac = None
    for it in range(1, max_iterations + 1):
        jac = jacobian(residual, phi, nu, r, phi_steps, state_scales, seg_rows, linear)
        system = ArrowSystem(jac.jp, jac.js, r, seg_rows)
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
        limit = max(tol, rtol * cost)
        if not accepted:
            promised = system.predicted_decrease()
            if promised < limit:
                return LMResult(phi, nu, r, cost, it, CONVERGED,
                                f"no step lowers the cost; the Gauss-Newton step promises {promised:.2g} < "
                                f"{limit:.2g}", jac)
            return LMResult(phi, nu, r, cost, it, STALLED,
                            f"no damped step lowers the cost, though the gradient promises a decrease of "
                            f"{promised:.3g} (> {limit:.2g}): the model is not smooth here or its finite-difference "
                            "Jacobian is wrong", jac)
        if decrease < limit:
            return LMResult(phi, nu, r, cost, it, CONVERGED, f"cost decrease {decrease:.2g} < {limit:.2g}", jac)
    return LMResult(phi, nu, r, cost, max_iterations, MAX_ITERATIONS,
                    f"not converged in {max_iterations} iterations", jac)
