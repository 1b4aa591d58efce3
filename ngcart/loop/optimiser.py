"""The minimisation of a fit's :class:`ngcart.loop.objective.Objective`: the start (the best of
several), the minimisation (scipy's trust-region reflective least squares, a Broyden Jacobian's
optimum checked with the exact one; a tangent-linear fit with the Gauss-Newton stop of
``gain_tol``: :mod:`ngcart.loop.secant`) and the end point (evaluated again, or the best point
evaluated where the solver fails at it)."""
from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares

from ngcart.io.errors import SolverError
from ngcart.loop.objective import Objective, fmt_values
from ngcart.loop.secant import minimise_structured

#: the name of scipy's minimiser in the results
TRF = "scipy.optimize.least_squares (trf)"


def start_point(obj: Objective, values: dict, alternatives, lo, hi):
    """theta of the start: ``values`` or the best of the ``alternatives`` (dicts updating them),
    evaluated last so that the objective's cache and the grids belong to it."""
    space = obj.space
    theta0 = np.clip(space.theta(values), lo, hi)
    r0 = obj.residuals(theta0)
    for alt in alternatives:
        th = np.clip(space.theta(dict(values, **alt)), lo, hi)
        r1 = obj.residuals(th)
        if np.all(np.isfinite(r1)) and (not np.all(np.isfinite(r0)) or r1 @ r1 < r0 @ r0):
            theta0, r0 = th, r1
    if not np.all(np.isfinite(r0)):
        raise SolverError("the solver fails at the starting parameters "
                          f"({fmt_values(space.values(theta0))}): "
                          + (obj.error if obj.error is not None else "non-finite residuals"),
                          fix="give start values closer to the data in the model file, a smaller "
                              "load, or an effect that keeps the state valid (see the message)")
    obj.residuals(theta0)
    obj.note(f"start: {fmt_values(space.values(theta0))}, rms/noise = {math.sqrt(np.mean(r0 ** 2)):.3f}")
    return theta0


def minimise(obj: Objective, theta0, opts: dict, gain_tol: float | None = None):
    """scipy's least_squares on the objective from ``theta0`` (the result's ``method`` names the
    minimiser used, TRF or the secant method's).  A Broyden Jacobian is approximate:
    the optimum is checked with the exact one, and the fit finishes with exact Jacobians if a
    Gauss-Newton step would still lower chi^2 noticeably (more than max(0.1, 10 ftol chi^2)).
    ``gain_tol``: a tangent-linear fit (exact Jacobians at every evaluation) is minimised by
    :func:`ngcart.loop.secant.minimise_structured` instead (Gauss-Newton with the secant
    second-order term where the model misses the data), which stops where the Gauss-Newton gain
    is below it (Objective.converged); the Objective only judges that gain with exact Jacobians."""
    if gain_tol and obj.tangent:
        lo, hi = opts["bounds"]
        return minimise_structured(obj, theta0, lo, hi, gain_tol=gain_tol, ftol=opts["ftol"],
                                   xtol=opts["xtol"], max_nfev=opts.get("max_nfev"))
    sol = _least_squares(obj.residuals, theta0, obj.jacobian, opts)
    if obj.update.approximate:
        r1 = obj.residuals(sol.x)
        J1 = obj.exact_jacobian(sol.x)
        step = np.linalg.lstsq(J1, -r1, rcond=None)[0]
        gain = float(r1 @ r1 - np.sum((r1 + J1 @ step) ** 2))
        if gain > max(0.1, 10 * opts["ftol"] * float(r1 @ r1)):
            obj.note(f"Broyden Jacobian: a Gauss-Newton step with the exact one still gains {gain:.3g} "
                     "in chi2; continuing with exact Jacobians")
            sol = _least_squares(obj.residuals, sol.x, obj.exact_jacobian, opts)
    return sol


def _least_squares(residuals, theta, jac, opts: dict):
    """scipy's trust-region reflective least squares (non-finite residuals shrink its step);
    its result's ``method`` is TRF."""
    with np.errstate(all="ignore"):
        sol = least_squares(residuals, theta, jac=jac, method="trf", x_scale=1.0, gtol=1e-10, **opts)
    sol.method = TRF
    return sol


def end_point(obj: Objective, theta, success: bool, message: str):
    """(theta, r, success, message) at the optimiser's end point, evaluated again (the last
    evaluation may be a rejected trial), or at the best point evaluated if the solver fails there."""
    r = obj.residuals(theta).copy()
    if not np.all(np.isfinite(r)) and obj.best[1] is not None:
        obj.note(f"the solver fails at the optimiser's end point {fmt_values(obj.space.values(theta))}; "
                 "reporting the best point evaluated instead (NOT converged)")
        theta, success = obj.best[1], False
        message = "ended at the best evaluated point: the solver failed at the optimiser's end point"
        r = obj.residuals(theta).copy()
    if not np.all(np.isfinite(r)):
        raise SolverError("the solver fails at the fitted parameters "
                          + fmt_values(obj.space.values(theta)))
    return theta, r, success, message


__all__ = ["TRF", "end_point", "minimise", "start_point"]
