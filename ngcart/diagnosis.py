"""Where a fit fails and which registered effect is missing (no refit needed to rank them).

    dx = diagnose(fit_result)        # phases, whiteness, score tests of every missing effect
    print(dx.report());  dx.write(out_dir)   # diagnosis.json, diagnosis_<run>.png

*Where*: per run and per phase of its load program the residual as rms/noise, where a ramp (or a
step) is the phase "ramp/peak" and every hold is split by the fraction phi of its relaxation
still to come (from the fitted curve): early (phi > 0.2), late (0.02 < phi <= 0.2), equilibrium
(phi <= 0.02).  Under force control the phases are loading, early creep, late creep, equilibrium.
Whiteness: pooled runs test on the residual signs and Ljung-Box test (:func:`ngcart.stats.whiteness`).

*Candidates*: for each registered effect the model lacks, the sensitivity J_psi of the prediction
to the effect's switch parameters psi (those with a ``null``) at their null, the other effect
parameters at their defaults, computed by finite differences on the fit's frozen time grids with
a forward model of that structure (built once, kept in the fit's ForwardBank).  The score test
(:func:`ngcart.stats.score_test`) projects out what the fitted parameters absorb, is one-sided
where the null sits on a bound, and predicts chi^2 after adding the effect as chi^2 - LM.

*Verdict*: "missing-effect" when the best candidate's p-value is below alpha / (number of
candidates) (Bonferroni), else "unexplained" when the residual is systematic (whiteness
rejected), else "noise".
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .effects import REGISTRY
from .errors import SolverError
from .model import catalog
from .sensitivity import Space, fd_jacobian
from .stats import project_out, score_test, whiteness

PHASES = {"displacement": ("ramp/peak", "early relaxation", "late relaxation", "equilibrium"),
          "force": ("loading", "early creep", "late creep", "equilibrium")}
#: fraction of a hold's relaxation still to come that ends the early / late phase
EARLY_END, LATE_END = 0.2, 0.02
ALPHA = 0.01


def phase_labels(history, times, prediction) -> np.ndarray:
    """Phase index (0 ramp, 1 early, 2 late, 3 equilibrium) of each sample time."""
    times, prediction = np.asarray(times, float), np.asarray(prediction, float)
    labels = np.zeros(times.size, int)
    bps = history.breakpoints
    peak = history.peak or 1.0
    for a, b in zip(bps[:-1], bps[1:]):
        sel = (times > a) & (times <= b)
        if not np.any(sel):
            continue
        if abs(history(b) - history(a)) > 1e-9 * peak:
            labels[sel] = 0
            continue
        before = np.flatnonzero(times <= a)
        fa = prediction[before[-1]] if before.size else prediction[sel][0]
        f = prediction[sel]
        fb = f[-1]
        span = abs(fa - fb)
        if span <= 1e-12 * max(np.max(np.abs(prediction)), 1e-300):
            labels[sel] = 3
            continue
        phi = np.minimum.accumulate(np.abs(f - fb) / span)
        labels[sel] = np.where(phi > EARLY_END, 1, np.where(phi > LATE_END, 2, 3))
    return labels


def where(fit, alpha: float = ALPHA) -> dict:
    """Residual rms/noise per run and per phase, and the whiteness tests."""
    names = PHASES[fit.experiment.test.control]
    runs, wres = [], []
    for run, t, m, p in zip(fit.experiment.runs, fit.times, fit.measured, fit.prediction):
        r = (m - p) / fit.noise
        wres.append(r)
        lab = phase_labels(run.history, t, p)
        phases = {}
        for k, name in enumerate(names):
            sel = lab == k
            if np.any(sel):
                phases[name] = {"rms_over_noise": float(np.sqrt(np.mean(r[sel] ** 2))),
                                "mean_over_noise": float(np.mean(r[sel])),
                                "n_points": int(sel.sum()),
                                "t_start": float(t[sel][0]), "t_end": float(t[sel][-1])}
        w = whiteness([r], alpha)
        runs.append({"name": run.name, "rms_over_noise": float(np.sqrt(np.mean(r ** 2))),
                     "n_points": int(r.size), "phases": phases,
                     "whiteness": {"runs_test_p": w["runs_test"]["p_value"],
                                   "ljung_box_p": w["ljung_box"]["p_value"],
                                   "systematic": w["systematic"]}})
    pooled = whiteness(wres, alpha)
    return {"rms_over_noise": fit.rms_over_noise, "runs": runs, "whiteness": pooled,
            "systematic": pooled["systematic"], "phase_rule":
            f"ramp/loading = drive changing; a hold is split by the fraction of its relaxation still "
            f"to come (fitted curve): early > {EARLY_END:g}, late > {LATE_END:g}, equilibrium <= {LATE_END:g}"}


def _log_chi2_sf(x: float, k: int) -> float:
    """ln P(chi^2_k > x), also far in the tail (where scipy's logsf underflows to -inf)."""
    from scipy import special, stats as st
    v = float(st.chi2.logsf(x, k))
    if math.isfinite(v):
        return v
    if k == 1:
        return math.log(2) + float(special.log_ndtr(-math.sqrt(x)))
    s, y = k / 2, x / 2                  # Gamma(s, y) ~ y^(s-1) e^-y (1 + (s-1)/y)
    return (s - 1) * math.log(y) - y - math.lgamma(s) + math.log1p((s - 1) / y)


def log10_p(statistic: float, sides) -> float:
    """log10 p of a score statistic (see ngcart.stats.score_test), accurate in the far tail."""
    k = len(sides)
    if statistic <= 0:
        return 0.0
    if not any(sides):
        return _log_chi2_sf(statistic, k) / math.log(10)
    terms = [_log_chi2_sf(statistic, k)] + ([_log_chi2_sf(statistic, k - 1)] if k > 1 else [])
    return float((np.logaddexp.reduce(terms) + math.log(0.5)) / math.log(10))


def format_p(p: float, lg: float | None = None) -> str:
    if p > 0 or lg is None:
        return f"{p:.2g}"
    return f"1e{lg:.0f}"


@dataclass(eq=False)
class Candidate:
    """A registered effect the model lacks, scored at its null (see module doc)."""

    effect: str
    parameters: tuple            # the tested switch parameters
    null: dict
    sides: tuple                 # +1 null on lower bound, -1 upper, 0 interior
    statistic: float
    p_value: float
    predicted_chi2: float
    predicted_rms_over_noise: float
    estimate: dict               # linearised value of the switch parameters after adding the effect
    nuisance: dict               # other parameters of the effect, held at their defaults
    signature: list              # per run: the projected, best feasible signature (observable units)
    signature_free: list         # per run: projected signature with the unconstrained coefficient
    null_mismatch: float | None  # max |prediction at null - fitted prediction| / sigma (check_null)
    adjusted: dict = field(default_factory=dict)   # fitted parameters re-adjusted (linearised)
    rank: int = 0
    error: str | None = None

    @property
    def feasible(self) -> bool:
        return self.statistic > 0

    @property
    def log10_p(self) -> float:
        """log10 of the p-value, also where the p-value itself underflows to 0."""
        return log10_p(self.statistic, self.sides)

    def to_dict(self) -> dict:
        side = {1: "one-sided (>= null)", -1: "one-sided (<= null)", 0: "two-sided"}
        return {"effect": self.effect, "rank": self.rank, "statistic": self.statistic,
                "p_value": self.p_value, "log10_p_value": self.log10_p, "predicted_rms_over_noise": self.predicted_rms_over_noise,
                "predicted_chi2": self.predicted_chi2, "parameters": list(self.parameters),
                "null": self.null, "test": ", ".join(side[s] for s in self.sides),
                "linearised_estimate": self.estimate, "readjusted_fit_parameters": self.adjusted,
                "nuisance_at_default": self.nuisance,
                "null_mismatch_over_noise": self.null_mismatch, "error": self.error}


def score_candidate(fit, effect: str, *, check_null: bool = False, log=None) -> Candidate:
    """Score test of ``effect`` at its null against the fitted model ``fit``."""
    effects = tuple(fit.effects) + (effect,)
    params = catalog(effects)
    new = [n for n in params if n not in fit.values]
    switch = tuple(n for n in new if params[n].null is not None)
    nuisance = {n: params[n].default for n in new if params[n].null is None}
    null = {n: params[n].null for n in switch}
    sides = tuple(1 if params[n].null <= params[n].bounds[0] else
                  -1 if params[n].null >= params[n].bounds[1] else 0 for n in switch)
    runs = [len(t) for t in fit.times]
    n = sum(runs)
    empty = [np.zeros(k) for k in runs]

    def failed(msg):
        return Candidate(effect, switch, null, sides, 0.0, 1.0, fit.chi2, fit.rms_over_noise, dict(null),
                         nuisance, empty, empty, None, error=msg)

    if not switch:
        return failed("the effect has no parameter with a null value: it cannot be tested")
    fm = fit.bank.get(fit.kinematics, effects)
    fm.grids = [None if g is None else g.copy() for g in fit.grids]
    values = dict(fit.values, **null, **nuisance)
    space = Space(switch, params, values, linear=True)
    try:
        # the null reproduces the fitted model, so the fit's prediction (same grids) is the base of
        # the difference quotient; check_null replays the null to verify that (one more run)
        base = fm.predict(values, adapt=False) if check_null else fit.prediction
        _, jac = fd_jacobian(fm, values, space, base=base, log=log)
    except SolverError as e:
        if log:
            log(f"candidate {effect}: {e}")
        return failed(f"solver failed: {e}")
    mismatch = (float(np.max(np.abs(np.concatenate(base) - np.concatenate(fit.prediction)))) / fit.noise
                if check_null else None)
    Jpsi = np.vstack(jac) / fit.noise
    inner = [j for j, name in enumerate(fit.free) if not fit.at_bound.get(name)]
    J = fit.jacobian[:, inner]
    r = fit.weighted_residual
    st = score_test(J, Jpsi, r, sides)
    Jp = project_out(J, Jpsi)
    coef_free = np.linalg.lstsq(Jp, project_out(J, r[:, None])[:, 0], rcond=None)[0]
    split = np.cumsum(runs)[:-1]
    sig = np.split(st.signature * fit.noise, split)
    sig_free = np.split(Jp @ coef_free * fit.noise, split)
    dv = space.dvalue_dtheta(values)
    estimate = {name: null[name] + float(d * dv[j]) for j, (name, d) in enumerate(zip(switch, st.delta))}
    # the fitted parameters' linearised response to adding the effect: d theta = J+ (r - Jpsi delta)
    dtheta = np.zeros(len(fit.free))
    if inner:
        dtheta[inner] = np.linalg.lstsq(J, r - Jpsi @ st.delta, rcond=None)[0]
    theta = fit.space.theta(fit.values) + dtheta
    lo, hi = fit.space.bounds()
    adjusted = fit.space.values(np.clip(theta, lo, hi))
    chi2_after = max(fit.chi2 - st.statistic, 0.0)
    return Candidate(effect, switch, null, sides, st.statistic, st.p_value, chi2_after,
                     math.sqrt(chi2_after / n), estimate, nuisance, sig, sig_free, mismatch,
                     adjusted=adjusted)


@dataclass(eq=False)
class Diagnosis:
    """Result of :func:`diagnose`: ``where``, ranked ``candidates``, ``verdict`` and ``effect``."""

    fit: object
    where: dict
    candidates: list
    verdict: str
    effect: str | None
    explanation: str
    alpha: float
    threshold: float
    log: list = field(default_factory=list)

    @property
    def best(self) -> Candidate | None:
        return self.candidates[0] if self.candidates else None

    @property
    def significant(self) -> list:
        return [c for c in self.candidates if c.p_value < self.threshold]

    def to_dict(self) -> dict:
        f = self.fit
        return {
            "model": {"kinematics": f.kinematics, "effects": list(f.effects),
                      "parameters": f.parameters_dict()},
            "noise": {"sigma": f.noise, "unit": f.unit, "source": f.noise_source},
            "rms_over_noise": f.rms_over_noise, "chi2": f.chi2, "aic": f.aic, "n_points": f.n_points,
            "where": self.where,
            "candidates": [c.to_dict() for c in self.candidates],
            "verdict": self.verdict, "effect": self.effect, "explanation": self.explanation,
            "alpha": self.alpha, "candidate_threshold": self.threshold,
            "method": "score (Lagrange-multiplier) test at each effect's null after projecting out "
                      "the fitted parameters' sensitivities; one-sided where the null is a bound; "
                      "sensitivities by finite differences on frozen time grids; significance "
                      "threshold alpha / number of candidates (Bonferroni)",
            "log": list(self.log),
        }

    def report(self) -> str:
        f = self.fit
        lines = [f"[[Diagnosis]] model {list(f.effects) or 'base'}: rms/noise = {f.rms_over_noise:.3f} "
                 f"(sigma = {f.noise:.3g} {f.unit})"]
        w = self.where["whiteness"]
        lines.append(f"    whiteness: runs test p = {w['runs_test']['p_value']:.3g}, Ljung-Box p = "
                     f"{w['ljung_box']['p_value']:.3g} -> "
                     + ("systematic misfit" if w["systematic"] else "consistent with white noise"))
        lines.append("[[Where]] rms/noise per run and phase")
        for run in self.where["runs"]:
            ph = ", ".join(f"{k} {v['rms_over_noise']:.2f}" for k, v in run["phases"].items())
            lines.append(f"    {run['name']}: {run['rms_over_noise']:.2f}  ({ph})")
        lines.append(f"[[Candidates]] (significant when p < {self.threshold:.2g})")
        for c in self.candidates:
            est = ", ".join(f"{k} ~ {v:.3g}" for k, v in c.estimate.items())
            lines.append(f"    {c.rank}. {c.effect:<22} LM = {c.statistic:10.2f}  p = {format_p(c.p_value, c.log10_p):>8}  "
                         f"predicted rms/noise {c.predicted_rms_over_noise:.3f}  ({est})"
                         + (f"  [{c.error}]" if c.error else ""))
        if not self.candidates:
            lines.append("    (no registered effect is missing from the model)")
        lines.append(f"[[Verdict]] {self.verdict}" + (f": {self.effect}" if self.effect else ""))
        lines.append(f"    {self.explanation}")
        return "\n".join(lines)

    __str__ = report

    def write(self, out, *, figures: bool = True, top: int = 3) -> list:
        from pathlib import Path

        from .results import write_json
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "diagnosis.json", self.to_dict())
        names = ["diagnosis.json"]
        if figures:
            from .figures import plot_diagnosis
            names += [p.name for p in plot_diagnosis(self, out, top=top)]
        return names


def diagnose(fit, *, candidates=None, alpha: float = ALPHA, check_null: bool = False,
             log=None) -> Diagnosis:
    """Diagnose a :class:`ngcart.fitting.FitResult` (see the module doc)."""
    messages = []

    def note(m):
        messages.append(m)
        if log:
            log(m)

    names = [e for e in (candidates if candidates is not None else sorted(REGISTRY))
             if e not in fit.effects]
    cands = [score_candidate(fit, e, check_null=check_null, log=note) for e in names]
    cands.sort(key=lambda c: (-c.statistic, c.p_value, c.effect))
    for i, c in enumerate(cands):
        c.rank = i + 1
        if c.null_mismatch is not None and c.null_mismatch > 1e-3:
            note(f"candidate {c.effect}: its null does not reproduce the model "
                 f"(max difference {c.null_mismatch:.2g} sigma)")
    wh = where(fit, alpha)
    threshold = alpha / max(len(cands), 1)
    best = cands[0] if cands else None
    pooled = wh["whiteness"]
    if best is not None and best.p_value < threshold:
        verdict, effect = "missing-effect", best.effect
        text = (f"adding {best.effect} is predicted to lower rms/noise from {fit.rms_over_noise:.2f} to "
                f"{best.predicted_rms_over_noise:.2f} (score test p = {format_p(best.p_value, best.log10_p)})")
        if best.predicted_rms_over_noise > 1.5:
            text += ("; even so the misfit would stay well above the noise: another effect may be "
                     "missing too, or the misfit is not in the library")
    elif wh["systematic"]:
        verdict, effect = "unexplained", None
        text = (f"the misfit is systematic (runs test p = {pooled['runs_test']['p_value']:.2g}, Ljung-Box "
                f"p = {pooled['ljung_box']['p_value']:.2g}) but no registered effect explains it "
                f"(best: {best.effect + ', p = %.2g' % best.p_value if best else 'none'}); the residual "
                "signature per phase is the lead for a new effect")
    else:
        verdict, effect = "noise", None
        text = (f"nothing significant is left: the residual is consistent with white noise and no "
                f"candidate reaches p < {threshold:.2g}")
        if fit.rms_over_noise > 1.3:
            text += (f"; note rms/noise = {fit.rms_over_noise:.2f} > 1: the noise sigma "
                     f"({fit.noise_source}) may be too small")
    return Diagnosis(fit, wh, cands, verdict, effect, text, alpha, threshold, messages)

