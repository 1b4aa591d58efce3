"""The least-squares objective of a fit: weighted residuals of all runs, their Jacobian, a cache.

    obj = Objective(fm, space, fixed, measured, sigma, tangent=False, update=Broyden())
    least_squares(obj.residuals, theta0, jac=obj.jacobian, ...)

Residuals r(theta) = (prediction(values(theta)) - measured) / sigma, runs stacked, in the
parameter space ``theta`` of :class:`ngcart.loop.sensitivity.Space`.  The Jacobian dr/dtheta is
tangent-linear (computed in the same run as the prediction, so a residual evaluation caches it)
or finite differences on frozen grids (:func:`ngcart.loop.sensitivity.fd_jacobian`), which an
*update strategy* may replace between exact ones: :class:`ExactJacobian` recomputes it, and
:class:`Broyden` applies Broyden's rank-one update (Broyden 1965; Dennis & Schnabel 1996,
Sec. 8.1) along the accepted step.  The last evaluated point is cached (scipy evaluates the
start again; the Jacobian reuses its prediction as the base of the difference quotient), and so
is the best (lowest chi^2) point evaluated; the last POINTS evaluated points are kept with their
predictions, Jacobians and time grids, so a point evaluated again (the best of several starts, a
Jacobian at an earlier trial point, the optimiser's end point) is read back, not solved again
(the solver is deterministic: the same numbers).  A fit may be *seeded* with an evaluation done
elsewhere (:class:`Evaluation`: a leave-one-run-out fit starts at the full fit's optimum, whose
prediction and tangent-linear Jacobian of the kept runs are known).

Stopping (``gain_tol``): at an accepted point with an exact Jacobian J the Gauss-Newton step s
predicts the chi^2 drop ||J s||^2 = r^T J (J^T J)^-1 J^T r; below ``gain_tol`` the point lies
within sqrt(gain_tol) standard errors of the linearised optimum in every parameter
(|d theta_i| <= sqrt(gain (J^T J)^-1_ii)) and chi^2 within gain_tol of its minimum, far below what
a likelihood-ratio test or AIC resolves (both gain and tolerance in units of the covariance's
scale max(1, reduced chi^2): with a visible misfit the standard errors and the gate's
quasi-likelihood tests widen by it, and so does the stop): the fit stops there instead of letting the trust
region shrink on the adaptive time steps' noise in chi^2.  Where chi^2 is rough at a larger scale
(the indenter's contact edge crossing nodes: steps of ~0.1 stderr change chi^2 by ~0.1 of the
scale, whatever the model predicts), the gain may never fall below gain_tol; so a point whose
gain is below ROUGH_GAIN_TOL (within sqrt(0.1) = 0.32 stderr) also stops the fit when a step
tried from the last accepted point (the one taken or one rejected) missed its linear
prediction, | ||r(theta0 + s)||^2 - ||r0 + J0 s||^2 |, by more than the gain that remains:
below that, the evaluations do not resolve the optimum (Objective.roughness).  A fit may
set that bound itself (``rough_gain_tol``: the coarse level of a two-level fit, whose optimum
is only a start, ngcart.loop.multilevel).

Time grids (``grid_span``): an evaluation within ``grid_span`` in theta (a relative change of the
values: 0.05 is 5 %) of the point whose adaptive run made the forward model's current grids
replays those grids instead of adapting new ones.  Near an optimum the optimiser's steps are
small, and adaptive grids that differ from point to point put step-control noise into chi^2
(jumps far above the gain of a step, on which the trust region shrinks for many evaluations);
replayed grids make chi^2 smooth there.  On the indenter a replay starts each step from the
contact active set the adaptive run settled on (``follow``, FOLLOW), and a tangent-linear replay
cuts a step that cycles in the active set (ngcart.loop.forward.GRID_CUTBACKS) instead of failing
and adapting the whole run again.  A grid adapted for values within 5 % solves the
point's run with local errors within about 5 % of those the step control would accept at rtol
(the errors scale with the solution's time derivatives).  Far from the optimum every
evaluation adapts, as without it.  A parameter set where the solver fails gives
non-finite residuals (the optimiser then shrinks its step) and is counted and noted.
"""
from __future__ import annotations

import math
import warnings
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from ngcart.io.errors import (
    CheckpointError,
    InputError,
    SolverError,
    UnphysicalStateWarning,
)
from ngcart.loop.sensitivity import fd_jacobian, sensitivities


def fmt_values(values: dict) -> str:
    """``E=0.5, k0=0.02``: parameter values as the fit's messages print them."""
    return ", ".join(f"{k}={v:.5g}" for k, v in values.items())


#: evaluated points an objective keeps (module doc)
POINTS = 6
#: the loop's stopping gain: chi^2 within 0.01 of its minimum, every parameter within 0.1 (unscaled)
#: standard errors of the linearised optimum (module doc) ...
GAIN_TOL = 0.01
#: ... or, where chi^2 is rough, within sqrt(0.1) standard errors (module doc) ...
ROUGH_GAIN_TOL = 0.1
#: ... and the span in theta (relative change of the values) within which its fits replay a grid
GRID_SPAN = 0.05
#: a replayed grid starts each step from the contact active set its adaptive run settled on
FOLLOW = True


@dataclass(eq=False)
class Evaluation:
    """One evaluation of a forward model, to seed a fit (module doc): ``values`` (all
    parameters), per run the ``prediction`` and the ``jacobian`` d prediction / d value of the
    parameters ``names`` (columns), and the adaptive time ``grids`` of the runs."""

    values: dict
    names: tuple
    prediction: list
    jacobian: list
    grids: list


def gauss_newton_gain(J, r, free) -> float:
    """The chi^2 drop ||J s||^2 predicted by the Gauss-Newton step s = -J^+ r over the columns
    ``free`` (a boolean mask: the parameters not held at a bound)."""
    if not np.any(free):
        return 0.0
    Jf = J[:, free]
    step = np.linalg.lstsq(Jf, -r, rcond=None)[0]
    return float(np.sum((Jf @ step) ** 2))


class ExactJacobian:
    """Jacobian strategy: recompute at every call.  Keeps the last Jacobian and the point
    (theta, r) it belongs to: the fallback when a recomputation fails, the base of an update."""

    #: the Jacobians it proposes are approximations (the fit then checks its optimum)
    approximate = False

    def __init__(self):
        self.jac = None
        self.point = None          # (theta, r) of ``jac``
        self.updates = 0           # Jacobians proposed instead of computed

    def remember(self, theta, r, J) -> None:
        self.jac, self.point = J, (theta.copy(), r)

    def propose(self, theta, r):
        """A Jacobian at ``theta`` (residual ``r``) without computing one, or None (compute it)."""
        return None  # noqa: RET501  (the strategy's answer, overridden by Broyden)


class Broyden(ExactJacobian):
    """Broyden's rank-one update J+ = J + (r - r_prev - J s) s^T / (s^T s) of the last Jacobian
    along the step s = theta - theta_prev (secant condition J+ s = r - r_prev)."""

    approximate = True

    def propose(self, theta, r):
        if self.point is None or self.jac is None:
            return None
        th_prev, r_prev = self.point
        step = theta - th_prev
        if not step @ step > 0:
            return None
        J = self.jac + np.outer(r - r_prev - self.jac @ step, step) / (step @ step)
        self.remember(theta, r, J)
        self.updates += 1
        return J


class Objective:
    """Weighted residuals and Jacobian of the forward model ``fm`` against ``measured`` (module doc).

    space: the free parameters' :class:`ngcart.loop.sensitivity.Space`; fixed: the other values;
    sigma: the noise of the observable; tangent: tangent-linear Jacobians (else finite
    differences); update: the Jacobian strategy (default :class:`ExactJacobian`); note:
    callable(str) for messages a fit keeps; log: callable(str) for the line per evaluation;
    grid_span, follow (None: FOLLOW): see the module doc."""

    def __init__(self, fm, space, fixed: dict, measured, sigma: float, *, tangent: bool,
                 update: ExactJacobian | None = None, note=None, log=None, grid_span: float | None = None,
                 follow: bool | None = None, rough_gain_tol: float | None = None):
        self.fm, self.space, self.fixed = fm, space, dict(fixed)
        self.sigma, self.tangent = sigma, tangent
        self.update = update if update is not None else ExactJacobian()
        self.y = np.concatenate(measured)
        self.n = self.y.size
        self._note, self._log = note, log
        self.nfev = self.njev = self.failures = self.unphysical_count = 0
        self.theta = None            # the cached point (None after a failure)
        self.prediction = None       # per run, at ``theta``
        self.r = None                # weighted residual at ``theta``
        self._jac = {}               # theta bytes -> Jacobian (the last exact one)
        self.best = (math.inf, None)      # (chi2, theta) of the best point evaluated
        self.error = None            # the last solver failure, one line
        self.unphysical = None       # the validity warning of the last evaluation, or None
        self._points = OrderedDict()   # theta bytes -> (prediction, r, Jacobian, grids, grid origin, unphysical)
        self.reused = 0              # evaluations read back from the kept points
        self.gain = None             # the last Gauss-Newton gain computed (converged)
        self.roughness = None        # the last step's miss of its linear prediction (converged)
        self.stop_reason = None      # why converged() last said True
        self._accepted = None        # (theta, r, J) of the last point converged() was asked about
        self._trials = []            # (theta, r) of the points solved since then
        self.grid_span = grid_span   # module doc (None: every evaluation adapts its grids)
        self.grid_at = None          # theta of the adaptive run that made fm.grids
        self.replayed = 0            # evaluations that replayed a grid
        self.replay_failures = 0     # replays the solver failed on (then adapted)
        self.follow = FOLLOW if follow is None else follow   # replays follow the settled active sets
        self.rough_gain_tol = rough_gain_tol   # the rough stop's gain (None: ROUGH_GAIN_TOL)

    # -- what a fit reads -----------------------------------------------------------------------
    def values(self, theta) -> dict:
        """All parameter values at ``theta`` (the fixed ones and the free ones)."""
        return dict(self.fixed, **self.space.values(theta))

    @property
    def broyden_updates(self) -> int:
        return self.update.updates

    def summary(self) -> str:
        """``7 evaluations, 3 exact and 6 Broyden Jacobians, 0 solver failures``."""
        return (f"{self.nfev} evaluations, {self.njev - self.broyden_updates} exact and "
                f"{self.broyden_updates} Broyden Jacobians, {self.failures} solver failures"
                + (f", {self.reused} read back" if self.reused else "")
                + (f", {self.replayed} on replayed grids" if self.replayed else "")
                + (f", {self.replay_failures} replays failed and adapted" if self.replay_failures else ""))

    def note(self, msg: str) -> None:
        if self._note:
            self._note(msg)

    # -- residuals and Jacobian (scipy's fun and jac) -------------------------------------------
    def residuals(self, theta):
        """r(theta); non-finite where the solver fails."""
        if self.theta is not None and np.array_equal(self.theta, theta):
            return self.r              # e.g. scipy's first call at the start we evaluated
        if theta.tobytes() in self._points:
            self._restore(theta)
            return self.r.copy()
        self.nfev += 1
        adapt = not self._near_grid(theta)
        try:
            try:
                pred = self._solve(theta, adapt)
            except CheckpointError:
                raise
            except (SolverError, InputError):
                if adapt:
                    raise
                adapt = True              # a replayed grid has no step control: adapt instead
                self.replay_failures += 1
                pred = self._solve(theta, adapt)
        except CheckpointError:
            raise
        except (SolverError, InputError) as e:
            self.failures += 1
            self.theta, self.error, self.grid_at = None, " ".join(str(e).split()), None
            self.note(f"solver failed at {fmt_values(self.space.values(theta))}: {e} -> stepping back "
                      "(non-finite residual, the optimiser shrinks its step)")
            return np.full(self.n, np.nan)
        self._take(theta, pred, adapt)
        self._trials.append((theta.copy(), self.r.copy()))
        if self._log:                      # progress only (not kept in FitResult.log)
            self._log(f"evaluation {self.nfev}: {fmt_values(self.space.values(theta))}, "
                      f"rms/noise = {math.sqrt(np.mean(self.r ** 2)):.3f}")
        return self.r.copy()

    def _take(self, theta, pred, adapted: bool) -> None:
        """Make the solve ``pred`` at ``theta`` the current point: residual, best point, kept
        points, and the grids' origin (an adaptive solve) or the replay count."""
        self.theta, self.prediction = theta.copy(), pred
        if adapted:
            self.grid_at = theta.copy()
        else:
            self.replayed += 1
        self.r = (np.concatenate(pred) - self.y) / self.sigma
        chi2_now = float(self.r @ self.r)
        if np.isfinite(chi2_now) and chi2_now < self.best[0]:
            self.best = (chi2_now, theta.copy())
        self._keep(theta, self._jac.get(theta.tobytes()) if self.tangent else None)

    def _solve(self, theta, adapt: bool) -> list:
        """The prediction per run at ``theta`` (and, tangent-linear, the Jacobian it caches),
        with the validity warnings noted once per fit."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UnphysicalStateWarning)
            if self.tangent:          # prediction and Jacobian in one run
                pred, jac, _ = sensitivities(self.fm, self.values(theta), self.space,
                                             method="tangent", adapt=adapt, follow=self.follow)
                self._jac = {theta.tobytes(): np.vstack(jac) / self.sigma}
            else:
                pred = self.fm.predict(self.values(theta), adapt=adapt, follow=self.follow)
        unphysical = [str(w.message) for w in caught
                      if issubclass(w.category, UnphysicalStateWarning)]
        for w in caught:
            if not issubclass(w.category, UnphysicalStateWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        if unphysical and not self.unphysical_count:
            self.note(f"at {fmt_values(self.space.values(theta))} the solution leaves the model's "
                      f"validity: {unphysical[0]} (reported once per fit; see the warning if the "
                      "optimum does too)")
        self.unphysical_count += bool(unphysical)
        self.unphysical = unphysical[0] if unphysical else None
        return pred

    # -- kept points and grids ---------------------------------------------------------------------
    def _near_grid(self, theta) -> bool:
        """True when ``theta`` lies within grid_span of the point that made the current grids."""
        return (self.grid_span is not None and self.grid_at is not None
                and all(g is not None for g in self.fm.grids)
                and float(np.max(np.abs(theta - self.grid_at))) <= self.grid_span)

    def _keep(self, theta, J) -> None:
        """Keep the point just evaluated (module doc)."""
        grids = [None if g is None else np.array(g, copy=True) for g in self.fm.grids]
        self._points[theta.tobytes()] = (self.prediction, self.r, J, grids, self.grid_at, self.unphysical)
        self._points.move_to_end(theta.tobytes())
        while len(self._points) > POINTS:
            self._points.popitem(last=False)

    def _restore(self, theta) -> None:
        """Make the kept point ``theta`` the current one (its grids the forward model's)."""
        key = theta.tobytes()
        pred, r, J, grids, self.grid_at, unphysical = self._points[key]
        self._points.move_to_end(key)
        self.reused += 1
        self.theta, self.prediction, self.r, self.unphysical = theta.copy(), pred, r, unphysical
        if J is not None:
            self._jac = {key: J}
        self.fm.grids = [None if g is None else g.copy() for g in grids]

    def own_grid(self, theta) -> bool:
        """Solve the evaluated point ``theta`` again on grids adapted at it, where its grids were
        adapted elsewhere (a replay) and carry contact active sets (an active-set device): the
        sensitivities computed after a fit -- difference quotients that follow the grids' sets,
        ngcart.loop.moves -- then start from the point's own contact history (and a replay's cut
        steps, GRID_CUTBACKS, are not in its prediction).  Returns whether it solved again."""
        key = theta.tobytes()
        if key not in self._points:
            self.residuals(theta)
        if self._points[key][4] is not None and np.array_equal(self._points[key][4], theta):
            return False
        self._restore(theta)
        if not any(s is not None for s in self.fm.settled_sets(self.fm.grids)):
            return False
        try:
            pred = self._solve(theta, True)
        except CheckpointError:
            raise
        except (SolverError, InputError) as e:
            self.note(f"the fit's end point adapted on its own grids failed ({e}); keeping its replay")
            self._restore(theta)
            return False
        self.nfev += 1
        before = math.sqrt(np.mean(self.r ** 2))
        self._take(theta, pred, True)
        self.note(f"the end point, solved on replayed grids, solved again on grids adapted at it: "
                  f"rms/noise {before:.4f} -> {math.sqrt(np.mean(self.r ** 2)):.4f}")
        return True

    def seed(self, ev: Evaluation, theta) -> bool:
        """Keep the evaluation ``ev`` as the point ``theta`` (whose values are ``ev.values`` to
        round-off); only when it has every free parameter's Jacobian column and these runs.
        Returns whether it was kept."""
        if not set(self.space.names) <= set(ev.names) or len(ev.prediction) != len(self.fm.grids):
            return False
        cols = [ev.names.index(n) for n in self.space.names]
        dv = self.space.dvalue_dtheta(self.values(theta))
        J = np.vstack([j[:, cols] for j in ev.jacobian]) * dv / self.sigma if self.tangent else None
        pred = [np.asarray(p, float) for p in ev.prediction]
        r = (np.concatenate(pred) - self.y) / self.sigma
        if r.size != self.n:
            return False
        grids = [None if g is None else np.array(g, copy=True) for g in ev.grids]
        self._points[theta.tobytes()] = (pred, r, J, grids, np.array(theta, float), None)
        return True

    def converged(self, theta, lo, hi, gain_tol: float) -> bool:
        """True when the Gauss-Newton step at ``theta`` (an evaluated point with its exact
        Jacobian) predicts a chi^2 drop below ``gain_tol``, or below ROUGH_GAIN_TOL where chi^2
        is rougher than that gain (module doc); parameters at a bound are held there.  Called
        at the optimiser's accepted points, in order.  Only with tangent-linear Jacobians
        (exact at every evaluation)."""
        key = theta.tobytes()
        if not self.tangent or key not in self._points or self._points[key][2] is None:
            return False
        _, r, J = self._points[key][:3]
        span = np.maximum(np.abs(hi - lo), 1.0)
        free = ~((theta <= lo + 1e-10 * span) | (theta >= hi - 1e-10 * span))
        self.gain = gauss_newton_gain(J, r, free)
        # in units of the covariance's scale max(1, reduced chi^2) (ngcart.loop.covariance): the
        # standard errors a misfit widens are the ones the stop is "0.1 stderr" of
        scale = max(1.0, float(r @ r) / max(1, r.size - int(np.sum(free))))
        last, self._accepted = self._accepted, (np.array(theta, float), r, J)
        trials, self._trials = self._trials, []
        if self.gain < gain_tol * scale:
            self.stop_reason = (f"the Gauss-Newton step predicts a chi^2 drop of {self.gain:.2g} "
                                f"< {gain_tol:g} x {scale:.3g} (the covariance's scale)")
            return True
        rough_tol = ROUGH_GAIN_TOL if self.rough_gain_tol is None else self.rough_gain_tol
        if last is None or self.gain >= max(gain_tol, rough_tol) * scale:
            return False
        # the steps tried from the last accepted point (the one taken, those rejected): their
        # chi^2 drops against the linear model's there
        th0, r0, J0 = last
        self.roughness = max((abs(float(np.sum((r0 + J0 @ (th - th0)) ** 2) - rt @ rt))
                              for th, rt in trials + [(theta, r)] if np.all(np.isfinite(rt))), default=0.0)
        if self.roughness <= self.gain:
            return False
        self.stop_reason = (f"chi^2 is rough: the steps tried missed their linear prediction by up to "
                            f"{self.roughness:.2g}, more than the Gauss-Newton step's {self.gain:.2g} "
                            f"(< {rough_tol:g} x {scale:.3g}, the covariance's scale)")
        return True

    def jacobian(self, theta, *_):
        """dr/dtheta at ``theta``: cached, proposed by the update strategy, or computed."""
        return self._jacobian(theta, exact=False)

    def exact_jacobian(self, theta, *_):
        """dr/dtheta at ``theta``, never an update strategy's approximation."""
        return self._jacobian(theta, exact=True)

    def _jacobian(self, theta, exact: bool):
        self.njev += 1
        key = theta.tobytes()
        if key not in self._jac and self.tangent:
            self.theta = None
            self.residuals(theta)
        if key in self._jac:
            self.update.remember(theta, self.residuals(theta), self._jac[key])
            return self._jac[key]
        r_now = self.residuals(theta)
        if not exact:
            J = self.update.propose(theta, r_now)
            if J is not None:
                return J
        base = self.prediction if self.theta is not None and np.array_equal(self.theta, theta) else None
        try:
            _, jac = fd_jacobian(self.fm, self.values(theta), self.space, base=base, log=self.note)
        except SolverError as e:
            if self.update.jac is None:
                raise
            self.note(f"{e}; reusing the previous Jacobian")
            return self.update.jac
        J = np.vstack(jac) / self.sigma
        self._jac = {key: J}
        if key in self._points:
            self._points[key] = self._points[key][:2] + (J,) + self._points[key][3:]
        self.update.remember(theta, r_now, J)
        return J


__all__ = ["GAIN_TOL", "GRID_SPAN", "ROUGH_GAIN_TOL", "Broyden", "Evaluation", "ExactJacobian", "Objective", "fmt_values", "gauss_newton_gain"]
