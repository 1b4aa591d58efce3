"""A trust-region least-squares minimiser with a structured secant term, for fits whose every
evaluation brings its exact Jacobian (tangent-linear).

chi^2(theta) = r^T r has the Hessian 2 (J^T J + S), S = sum_i r_i grad^2 r_i.  Gauss-Newton drops
S, which is right where the residuals are small and wrong where the model misses the data by
many sigma -- the loop's base fits, whose model lacks the effect the data hold: there the
Gauss-Newton step overshoots along the parameters' valley, and a trust region alternates
accepted and rejected trial points (each a forward solve).  Here S is built from the Jacobians
of successive accepted points by the secant update of Dennis, Gay and Welsch (NL2SOL: ACM TOMS 7,
348-368, 1981): with s = theta+ - theta, y = J+^T r+ - J^T r, y# = (J+ - J)^T r+ (sized down by
min(1, |s^T y#| / |s^T S s|) first),

    S+ = S + (w y^T + y w^T) / (y^T s) - (w^T s) y y^T / (y^T s)^2,   w = y# - S s,

and, as NL2SOL does, each step uses the model (Gauss-Newton or augmented) that predicted the
last step's chi^2 change better.  The step solves the trust-region subproblem exactly (a few
parameters: an eigen-decomposition) on the parameters not held at a bound, and is clipped into
the bounds; the radius is updated as in scipy's trf (x 0.25 below a ratio of 0.25, x 2 above 0.75
at the boundary).  A trial point the solver fails at (non-finite residuals) shrinks the radius.
Stops: ``Objective.converged`` at every accepted point (the Gauss-Newton gain and the rough
stop), scipy's ftol and xtol tests, ``max_nfev``.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

#: the method's name in the results
METHOD = "structured secant trust region (Dennis-Gay-Welsch; ngcart.loop.secant)"
#: trust-region ratios: shrink below, expand above (at the boundary), as scipy's trf
SHRINK_BELOW, EXPAND_ABOVE = 0.25, 0.75


def trust_region_step(g, H, radius: float) -> np.ndarray:
    """argmin 2 g.s + s.H.s subject to |s| <= radius (H symmetric, possibly indefinite)."""
    lam, Q = np.linalg.eigh(H)
    a = Q.T @ g
    scale = max(float(np.max(np.abs(lam))), 1e-300)

    def step(mu):
        return -Q @ (a / (lam + mu))

    if lam[0] > 1e-12 * scale:
        s = step(0.0)
        if np.linalg.norm(s) <= radius:
            return s
    lo = max(0.0, -lam[0]) + 1e-12 * scale
    if np.linalg.norm(step(lo)) <= radius:        # the hard case: along the lowest eigenvector
        s = step(lo)
        q = Q[:, 0]
        tau = np.sqrt(max(radius ** 2 - s @ s, 0.0))
        return s + tau * q if (s + tau * q) @ g <= (s - tau * q) @ g else s - tau * q
    hi = lo + np.linalg.norm(g) / radius + scale
    for _ in range(200):                           # |s(mu)| falls monotonically in mu
        mid = 0.5 * (lo + hi)
        if np.linalg.norm(step(mid)) > radius:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return step(hi)


def secant_update(S, s, J0, r0, J1, r1) -> np.ndarray:
    """The Dennis-Gay-Welsch update of S from the accepted step s (module doc)."""
    y = J1.T @ r1 - J0.T @ r0
    ys = float(y @ s)
    if ys <= 1e-12 * np.linalg.norm(y) * np.linalg.norm(s):
        return S
    ysharp = (J1 - J0).T @ r1
    sSs = float(s @ S @ s)
    if sSs != 0.0:
        S = S * min(1.0, abs(float(s @ ysharp)) / abs(sSs))
    w = ysharp - S @ s
    return S + (np.outer(w, y) + np.outer(y, w)) / ys - float(w @ s) * np.outer(y, y) / ys ** 2


def minimise_structured(obj, theta0, lo, hi, *, gain_tol: float, ftol: float, xtol: float,
                        max_nfev: int | None = None):
    """Minimise ``obj``'s chi^2 from ``theta0`` within [lo, hi] (module doc); a result with the
    fields of scipy's: x, success, status, message, active_mask, nfev."""
    theta = np.clip(np.asarray(theta0, float), lo, hi)
    n = theta.size
    width = hi - lo
    span = np.where(np.isfinite(width), np.maximum(np.abs(width), 1.0), 1.0)
    r = obj.residuals(theta).copy()
    J = obj.exact_jacobian(theta)
    chi2 = float(r @ r)
    S = np.zeros((n, n))
    augmented = False
    radius = float(np.linalg.norm(theta)) or 1.0
    nfev = 1
    max_nfev = max_nfev or 100 * n

    def result(status, message, success=True):
        at_lo, at_hi = theta <= lo + 1e-10 * span, theta >= hi - 1e-10 * span
        return SimpleNamespace(x=theta.copy(), success=success, status=status, message=message,
                               active_mask=np.where(at_lo, -1, np.where(at_hi, 1, 0)), nfev=nfev,
                               method=METHOD)

    if obj.converged(theta, lo, hi, gain_tol):
        return result(4, obj.stop_reason)
    while nfev < max_nfev:
        g = J.T @ r
        # held at a bound: the parameters there whose descent leaves the box
        held = ((theta <= lo + 1e-10 * span) & (g > 0)) | ((theta >= hi - 1e-10 * span) & (g < 0))
        free = ~held
        if not free.any():
            return result(1, "every parameter is held at a bound its descent points out of")
        H = J.T @ J + (S if augmented else 0.0)
        s = np.zeros(n)
        s[free] = trust_region_step(g[free], H[np.ix_(free, free)], radius)
        trial = np.clip(theta + s, lo, hi)
        s = trial - theta
        step_norm = float(np.linalg.norm(s))
        if step_norm <= xtol * (xtol + float(np.linalg.norm(theta))):
            return result(2, "xtol termination condition is satisfied")
        r1 = obj.residuals(trial).copy()
        nfev += 1
        if not np.all(np.isfinite(r1)):
            radius = 0.25 * step_norm
            continue
        chi2_1 = float(r1 @ r1)
        actual = chi2 - chi2_1
        gn = -(2 * g @ s + s @ (J.T @ J) @ s)
        aug = gn - s @ S @ s
        predicted = aug if augmented else gn
        ratio = actual / predicted if predicted > 0 else -np.inf
        if ratio < SHRINK_BELOW:
            radius = 0.25 * step_norm
        elif ratio > EXPAND_ABOVE and step_norm > 0.95 * radius:
            radius *= 2.0
        # the next step's model: the one that predicted this step's change better
        augmented = bool(np.any(S)) and abs(aug - actual) < abs(gn - actual)
        if actual <= 0:
            continue
        J1 = obj.exact_jacobian(trial)
        S = secant_update(S, s, J, r, J1, r1)
        theta, r, J, chi2_old, chi2 = trial, r1, J1, chi2, chi2_1
        if obj.converged(theta, lo, hi, gain_tol):
            return result(4, obj.stop_reason)
        if actual < ftol * chi2_old and ratio > SHRINK_BELOW:
            return result(2, "ftol termination condition is satisfied")
    return result(0, f"the maximum number of evaluations ({max_nfev}) is exceeded", success=False)


__all__ = ["minimise_structured", "secant_update", "trust_region_step"]
