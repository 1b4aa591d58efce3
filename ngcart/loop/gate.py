"""The identifiability gate: a move is accepted only when what it adds is identifiable at the refit.

A refit after a move (``after``, from the fit ``before``) passes when

1. **its likelihood-ratio test is significant**: LR = (chi2_before - chi2_after) / s^2 with
   s^2 = max(1, chi2_after / (n - p_after)), the noise scale the remaining misfit implies (the
   quasi-likelihood correction also used for the standard errors), against chi^2 with q degrees
   of freedom, q the number of newly freed parameters; where the tested null sits on a bound the
   reference is the chi-bar-squared mixture 1/2 chi^2_{q-1} + 1/2 chi^2_q (Self & Liang 1987,
   JASA 82:605); a matched form switch has one degree of freedom (the blend's);  p < ``threshold``
   (the diagnosis' alpha / number of moves);
2. **every new parameter is identifiable**: inside its bounds, with a standard error, and its
   confidence interval at level 1 - alpha excludes its null (|value - null| / stderr >= z, z the
   two-sided normal quantile); a parameter without a null (e.g. a relaxation time) must be
   bounded away from zero the same way;
3. **no new parameter is lost on a ridge**: a new parameter whose correlation with another free
   one exceeds 0.99 passes only if it is still determined to 50 % (relative standard error);
   the standard error already carries the correlation, so a ridge the data pin down (e.g. a
   depth gradient against k0 at 0.996 with the gradient found to 12 %) is accepted, a flat one
   (a second relaxation branch trading off against the first) is not;
4. **it predicts runs it has not seen** (two or more runs): the leave-one-run-out rms/noise of
   the model after the move is below the one before; a move that lowers the in-sample misfit
   but not the held-out error absorbs discrepancy.  (While another effect is still missing, a
   right move may not predict yet: a fit on one run distorts its parameters to stand in for the
   missing one.  ``held_out_only`` tells the loop that only this criterion failed; it may then
   take the move provisionally, to be kept only if a later move makes the held-out error fall
   below the one before it: :mod:`ngcart.loop.improve`.)  The figure before may be a lower
   bound (:func:`ngcart.loop.crossval.held_out_bound`): the loop passes one only when the
   move's held-out error lies below it, so the comparison is decided either way.

Serially correlated noise (:mod:`ngcart.loop.serial`): with a significant lag-1 correlation rho in
the refit's residual of a run, the standard errors of the new parameters are taken from the
sandwich C (J^T Omega J) C (AR(1) runs; C = (J^T J)^-1 of the refit's weighted Jacobian), and
LR is divided by the largest variance ratio of the new parameters' block (the largest
generalised eigenvalue of C_hac against C); with white residuals nothing changes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy import stats as st

from ngcart.loop.serial import lag1_runs, sandwich

#: above this |correlation| with another free parameter a new one must be determined to
#: MAX_RELATIVE_STDERR
MAX_CORRELATION = 0.99
MAX_RELATIVE_STDERR = 0.5


@dataclass(eq=False)
class Gate:
    """The gate's statistics for one refit; ``passed`` and the ``reasons`` when it did not."""

    passed: bool
    lr: float
    dof: int
    one_sided: bool
    p_value: float
    threshold: float
    z_required: float
    parameters: dict                      # new parameter -> value, stderr, null, z, max |correlation|
    held_out_before: float | None = None  # leave-one-run-out rms/noise
    held_out_after: float | None = None
    reasons: list = field(default_factory=list)
    held_out_only: bool = False           # the held-out criterion is the only one that failed
    serial_correlation: list = field(default_factory=list)   # lag-1 rho per run of the refit's residual
    inflation: float = 1.0                # LR was divided by this (serial correlation)
    held_out_skipped: str | None = None   # why the held-out check was not run (the loop: no rival)
    held_out_before_bound: bool = False   # held_out_before is a lower bound (crossval.held_out_bound)

    def to_dict(self) -> dict:
        return {"passed": self.passed, "reasons": list(self.reasons), "held_out_only": self.held_out_only,
                "likelihood_ratio": {"statistic": self.lr, "dof": self.dof, "one_sided": self.one_sided,
                                     "p_value": self.p_value, "threshold": self.threshold},
                "z_required": self.z_required, "new_parameters": self.parameters,
                "held_out_rms_over_noise": {"before": self.held_out_before, "after": self.held_out_after,
                                            "before_is_lower_bound": self.held_out_before_bound,
                                            "not_computed": self.held_out_skipped},
                "serial_correlation": {"lag1_per_run": list(self.serial_correlation),
                                       "lr_divided_by": self.inflation}}

    def summary(self) -> str:
        head = (f"LR {self.lr:.1f} on {self.dof} dof, p = {self.p_value:.2g}"
                + "".join(f"; {n} = {d['value']:.4g} +/- "
                          + (f"{d['stderr']:.2g}" if d["stderr"] is not None else "n/a")
                          + (f" (|z| {abs(d['z']):.1f})" if d["z"] is not None else "")
                          for n, d in self.parameters.items()))
        if self.inflation > 1.0:
            head += (f"; serial correlation rho = {', '.join(f'{r:.2f}' for r in self.serial_correlation)}"
                     f" (LR and z^2 divided by up to {self.inflation:.1f})")
        if self.held_out_after is not None:
            head += (f"; held-out rms/noise {'>= ' if self.held_out_before_bound else ''}"
                     f"{self.held_out_before:.3f} -> {self.held_out_after:.3f}")
        elif self.held_out_skipped:
            head += f"; held-out not computed ({self.held_out_skipped})"
        if self.passed:
            return head
        verdict = " -> does not predict the held-out runs: " if self.held_out_only else " -> NOT identifiable: "
        return head + verdict + "; ".join(self.reasons)


def lr_p_value(lr: float, dof: int, one_sided: bool) -> float:
    """P(LR > lr) under chi^2_dof, or the chi-bar-squared mixture when the null is on a bound."""
    if lr <= 0:
        return 1.0
    if not one_sided:
        return float(st.chi2.sf(lr, dof))
    return 0.5 * (float(st.chi2.sf(lr, dof - 1)) if dof > 1 else 0.0) + 0.5 * float(st.chi2.sf(lr, dof))


def new_parameters(before, after) -> tuple:
    """Free parameters of ``after`` that ``before`` did not fit."""
    return tuple(n for n in after.free if n not in before.free)


def check(before, after, candidate, *, threshold: float, alpha: float, held_before=None,
          held_after=None) -> Gate:
    """Apply the gate (module doc) to the refit ``after`` of the scored move ``candidate``."""
    move = candidate.move
    new = new_parameters(before, after)
    n, p = after.n_points, len(after.free)
    s2 = max(1.0, after.chi2 / max(n - p, 1))
    rhos, z_scale, infl = serial_factors(after, new)
    lr = max(before.chi2 - after.chi2, 0.0) / s2 / infl
    dof = 1 if move.blend else max(len(new), 1)
    one_sided = (not move.blend) and any(move.sides)
    pv = lr_p_value(lr, dof, one_sided)
    z_req = float(st.norm.isf(alpha / 2))
    reasons = []
    if not pv < threshold:
        reasons.append(f"the likelihood-ratio test is not significant (p = {pv:.2g} >= {threshold:.2g})")
    params = {}
    cat = after.params
    order = list(after.free)
    for name in new:
        v, se = after.values[name], after.stderr.get(name)
        null = move.null.get(name, cat[name].null) if not move.blend else cat[name].null
        ref = null if null is not None else 0.0
        if se:
            se = se * z_scale.get(name, 1.0)
        z = (v - ref) / se if se else None
        i = order.index(name)
        row = np.abs(np.asarray(after.correlation, float)[i])
        row = np.where(np.isfinite(row) & (np.arange(len(order)) != i), row, -1.0)
        j = int(np.argmax(row)) if len(order) > 1 else i
        rmax, partner = (float(row[j]), order[j]) if len(order) > 1 and row[j] >= 0 else (0.0, None)
        params[name] = {"value": v, "stderr": se, "null": null, "z": z, "max_correlation": rmax,
                        "with": partner, "at_bound": bool(after.at_bound.get(name))}
        if after.at_bound.get(name):
            reasons.append(f"{name} = {v:.4g} is at a bound of its range")
        elif se is None or not math.isfinite(se):
            reasons.append(f"{name} has no standard error (no influence on the prediction)")
        elif abs(z) < z_req:
            what = f"its null {null:g}" if null is not None else "zero"
            reasons.append(f"{name} = {v:.4g} +/- {se:.2g}: the confidence interval includes {what} "
                           f"(|z| = {abs(z):.2f} < {z_req:.2f})")
        rel = se / abs(v) if se and v else math.inf
        params[name]["relative_stderr"] = rel
        if rmax > MAX_CORRELATION and not rel <= MAX_RELATIVE_STDERR:
            reasons.append(f"{name} is near-collinear with {partner} (|correlation| {rmax:.4f} > "
                           f"{MAX_CORRELATION}) and poorly determined (relative stderr {rel:.2g} > "
                           f"{MAX_RELATIVE_STDERR:g})")
    hb = held_before.rms_over_noise if held_before is not None else None
    ha = held_after.rms_over_noise if held_after is not None else None
    others = bool(reasons)
    if hb is not None and ha is not None and not ha < hb:
        reasons.append(f"the held-out error does not fall (leave-one-run-out rms/noise {hb:.3f} -> "
                       f"{ha:.3f}): the move absorbs misfit but does not predict the runs it was not "
                       "fitted to")
    return Gate(not reasons, lr, dof, one_sided, pv, threshold, z_req, params, hb, ha, reasons,
                held_out_only=bool(reasons) and not others, serial_correlation=rhos, inflation=infl,
                held_out_before_bound=held_before is not None and held_before.bound)


def serial_factors(fit, new) -> tuple[list, dict, float]:
    """(rho per run of ``fit``'s residual, stderr factor per new parameter, LR divisor) under
    AR(1) runs (module doc); (zeros, {}, 1) when every run's residual is white."""
    runs = [len(t) for t in fit.times]
    rhos = lag1_runs(np.split(fit.weighted_residual, np.cumsum(runs)[:-1]))
    inner = [j for j, nm in enumerate(fit.free) if not fit.at_bound.get(nm) and fit.stderr.get(nm)]
    idx = [inner.index(fit.free.index(nm)) for nm in new if fit.free.index(nm) in inner]
    if not any(rhos) or not idx:
        return rhos, {}, 1.0
    C, Ch = sandwich(np.asarray(fit.jacobian, float)[:, inner], rhos, runs)
    scale = {fit.free[inner[i]]: math.sqrt(max(1.0, Ch[i, i] / C[i, i])) for i in idx if C[i, i] > 0}
    ev = sla.eigh(Ch[np.ix_(idx, idx)], C[np.ix_(idx, idx)], eigvals_only=True)
    return rhos, scale, max(1.0, float(np.max(ev)))
