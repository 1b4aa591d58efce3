"""A two-level fit: a coarse forward model to near the optimum, then the verified resolution.

    res = multilevel_fit(experiment, model, coarse=ForwardBank(exp, MeshOptions(order=1, layers=6),
                         rtol=1e-3), bank=ForwardBank(exp, MeshOptions(order=2, layers=12), rtol=3e-4))

The coarse fit does the optimiser's long walk with cheap evaluations; the fine fit starts at its
optimum and needs a few evaluations to converge, and every reported figure (values, standard
errors, chi^2, the Jacobian) is the fine fit's.  Agreement check: the coarse optimum must lie
within ``tolerance`` standard errors (of the fine fit) of the fine one in every free parameter;
:class:`Multilevel` holds both fits, the gaps and the verdict.  A large
disagreement means the coarse discretisation is not in the asymptotic range for this data, so
the warm start bought nothing but the fine answer is still the fine fit's own.  The coarse fit
stops at a Gauss-Newton gain of COARSE_GAIN_TOL (within about 1 standard error of its optimum,
where the caller's fits stop at ``gain_tol``: ngcart.loop.objective): its optimum is only the
fine fit's start, and the two levels' optima differ by more than that wherever the check fails.
For the same reason its rough stop (ngcart.loop.objective) acts up to a gain of
COARSE_ROUGH_GAIN_TOL (about 3 standard errors): a coarse level with a loose rtol is rough by
more than the fine one (the fibril indentation case's coarse refit alternated rms/noise
3.252-3.262 for six evaluations, at a gain above 1; its optimum then lay 31 stderr from the
fine one).
:func:`two_level_refit` does the same for a refit of a fitted model (the loop's moves and
restarts: ``improve(coarse=...)``), the start values and alternatives tried on the coarse level.

Screening (``hopeless``): the fine residual at any parameters is the coarse one plus the
discretisation difference d = fine - coarse prediction, so ||r_fine|| >= ||r_coarse|| - ||d||
(triangle inequality) and the fine fit's chi^2 is at least (sqrt(chi^2_coarse) - ||d|| / sigma)^2,
chi^2_coarse the coarse fit's minimum (its end point's chi^2 less the Gauss-Newton gain there),
d measured at the coarse optimum and taken SCREEN_SAFETY times larger for the parameters between
there and the fine optimum (not where the coarse optimum misleads, MISLED: there the two levels
differ too much for the bound to be trusted).  A refit whose bound exceeds ``hopeless`` (the
loop: the chi^2 at which a contender could no longer tie the best passing move on AIC) stops
after the coarse fit (:class:`Screened`): its fine fit could not change the loop's answer.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ngcart.loop.fitting import FitResult, fit


@dataclass(eq=False)
class Multilevel:
    """The fine fit (the answer), the coarse fit, and their agreement."""

    fine: FitResult
    coarse: FitResult
    gap_over_stderr: dict          # free parameter -> |coarse - fine| / stderr(fine) (None at a bound)
    agree: bool
    tolerance: float
    wall_time: float
    checks: int = 0                # fine evaluations before the fine fit (the coarse optimum's)

    def summary(self) -> str:
        worst = max((g for g in self.gap_over_stderr.values() if g is not None), default=0.0)
        return (f"multilevel: coarse fit {self.coarse.nfev} evaluations, fine fit {self.fine.nfev + self.checks}; "
                f"the coarse optimum lies within {worst:.2f} stderr of the fine one ("
                + ("agrees" if self.agree else f"does NOT agree within {self.tolerance:g} stderr") + ")")


#: the coarse fit's stopping gain (module doc; in the covariance's scale, as gain_tol)
COARSE_GAIN_TOL = 1.0
#: ... and the gain below which a rough chi^2 stops it (module doc)
COARSE_ROUGH_GAIN_TOL = 10.0


def coarse_stop(kw: dict) -> dict:
    """The fit keywords ``kw`` for the coarse level: a Gauss-Newton stop of at least
    COARSE_GAIN_TOL, and a rough stop up to COARSE_ROUGH_GAIN_TOL, where ``kw`` asks for a stop."""
    if not kw.get("gain_tol"):
        return dict(kw)
    return dict(kw, gain_tol=max(kw["gain_tol"], COARSE_GAIN_TOL),
                rough_gain_tol=max(kw.get("rough_gain_tol") or 0.0, COARSE_ROUGH_GAIN_TOL))


def multilevel_fit(experiment, model, free=None, *, coarse, bank, tolerance: float = 1.0,
                   coarse_kw: dict | None = None, **kw):
    """Fit on the bank ``coarse``, then on ``bank`` from the coarse optimum: a :class:`Multilevel`."""
    t0 = time.perf_counter()
    c = fit(experiment, model, free, bank=coarse, own_grid=False, **dict(coarse_stop(kw), **(coarse_kw or {})))
    f = c.refit_spec(c.spec(), bank=bank, **kw)      # the same noise (it does not depend on the mesh)
    return _agreement(f, c, tolerance, t0)


#: the coarse optimum misleads when its rms/noise on the fine level exceeds this multiple of the
#: coarse fit's (at least of 1): :func:`two_level_refit` then also tries the refit's own starts
MISLED = 2.0


#: the discretisation difference at the coarse optimum is taken this many times larger for the
#: screening bound (module doc)
SCREEN_SAFETY = 2.0


class Screened(Exception):
    """A refit stopped after its coarse fit: its fine chi^2 cannot fall below the threshold
    (module doc, "Screening").  ``coarse``: the coarse fit; ``bound``: the lower bound of the fine chi^2."""

    def __init__(self, coarse: FitResult, bound: float, hopeless: float, difference: float):
        self.coarse, self.bound, self.hopeless, self.difference = coarse, bound, hopeless, difference
        super().__init__(
            f"screened on the coarse level: its coarse fit ends at rms/noise {coarse.rms_over_noise:.3f} "
            f"(chi^2 {coarse.chi2:.1f}) and the mesh moves the prediction by {difference:.1f} sigma "
            f"(root sum of squares), so the fine chi^2 is at least {bound:.1f}, above {hopeless:.1f}")


def fine_residual(coarse: FitResult, bank) -> np.ndarray:
    """The weighted residual (measured - predicted) / sigma of ``coarse``'s optimum predicted by
    ``bank``'s forward model of its structure (an adaptive run, no sensitivities)."""
    fm = bank.get(coarse.kinematics, coarse.effects, coarse.options)
    pred = fm.predict(dict(coarse.values), adapt=True)
    return np.concatenate([m - p for m, p in zip(coarse.measured, pred)]) / coarse.noise


def _misled(r_at: np.ndarray, coarse: FitResult) -> bool:
    """The coarse optimum misleads (MISLED): its rms/noise on the fine level ``r_at``."""
    return math.sqrt(float(np.mean(r_at ** 2))) > MISLED * max(coarse.rms_over_noise, 1.0)


def fine_chi2_bound(coarse: FitResult, r_at: np.ndarray) -> tuple[float, float]:
    """(lower bound of the fine fit's chi^2, ||d|| / sigma) from the coarse fit ``coarse`` and the
    weighted residual ``r_at`` of its optimum on the fine level (module doc, "Screening")."""
    d = float(np.linalg.norm(r_at - coarse.weighted_residual))
    least = max(0.0, coarse.chi2 - (coarse.gain or 0.0))     # the coarse minimum, linearised
    return max(0.0, math.sqrt(least) - SCREEN_SAFETY * d) ** 2, d


def two_level_refit(fitted: FitResult, spec, *, coarse, alternatives=(), tolerance: float = 1.0,
                    hopeless: float | None = None, **kw) -> Multilevel:
    """Refit ``spec`` to ``fitted``'s data with its noise: on the bank ``coarse`` from the spec's
    values (and ``alternatives``, the best start kept), then on ``fitted``'s bank from the coarse
    optimum (and from the starts too where the coarse optimum misleads, MISLED).  A
    :class:`Multilevel` whose fine fit is the refit; raises :class:`Screened` when the fine chi^2
    is bound to exceed ``hopeless`` (module doc)."""
    t0 = time.perf_counter()
    c = fitted.refit_spec(spec, alternatives=alternatives, bank=coarse, own_grid=False, **coarse_stop(kw))
    if hopeless is not None:
        # the screen needs only the fine prediction at the coarse optimum: solved without
        # sensitivities first (a screened refit never needs them)
        r_at = fine_residual(c, fitted.bank)
        if not _misled(r_at, c):
            bound, d = fine_chi2_bound(c, r_at)
            if bound > hopeless:
                raise Screened(c, bound, hopeless, d)
    # the coarse optimum on the fine level (its evaluation seeds the fine fit): where its misfit
    # is far above the coarse fit's, the coarse level does not represent the fine one and the
    # refit's own start values are tried on the fine level too
    at = c.refit_spec(c.spec(), bank=fitted.bank, optimize=False,
                      **{k: v for k, v in kw.items() if k != "log"})
    misled = _misled(at.weighted_residual, c)
    starts = [dict(spec.parameters)] + [dict(spec.parameters, **a) for a in alternatives] if misled else []
    f = c.refit_spec(c.spec(), bank=fitted.bank, seed=at.evaluation(), alternatives=starts, **kw)
    ml = _agreement(f, c, tolerance, t0)
    ml.checks = at.nfev
    return ml


def _agreement(f: FitResult, c: FitResult, tolerance: float, t0: float) -> Multilevel:
    """The :class:`Multilevel` of the fine fit ``f`` and the coarse fit ``c``."""
    gaps = {}
    for n in f.free:
        sd = f.stderr.get(n)
        gaps[n] = None if not sd else abs(c.values[n] - f.values[n]) / sd
    agree = all(g is None or g <= tolerance for g in gaps.values())
    return Multilevel(f, c, gaps, agree, tolerance, time.perf_counter() - t0)


__all__ = ["Multilevel", "Screened", "coarse_stop", "fine_chi2_bound", "fine_residual", "multilevel_fit",
           "two_level_refit"]
