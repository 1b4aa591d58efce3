"""Where a fit fails and which move would repair it (no refit needed to rank them).

    dx = diagnose(fit_result)        # phases, whiteness, score tests of every move
    print(dx.report());  dx.write(out_dir)   # diagnosis.json, diagnosis_<run>.png

*Where*: per run and per phase of its load program the residual as rms/noise, where a ramp (or a
step) is the phase "ramp/peak" and every hold is split by the fraction phi of its relaxation
still to come (from the fitted curve): early (phi > 0.2), late (0.02 < phi <= 0.2), equilibrium
(phi <= 0.02).  Under force control the phases are loading, early creep, late creep, equilibrium.
Whiteness: pooled runs test on the residual signs and Ljung-Box test (:func:`ngcart.loop.stats.whiteness`).

*Candidates*: every move the model admits (:mod:`ngcart.loop.moves`: add a missing effect, raise the
order of an effect's series, release a fixed shape constant, switch an effect's form), scored
by one score test (:func:`ngcart.loop.stats.score_test`) that projects out what the fitted
parameters absorb, is one-sided where the null sits on a bound, and predicts chi^2 after the
move as chi^2 - LM; ranked by p-value.

*Verdict*: when the best move's p-value is below alpha / (number of moves) (Bonferroni):
"missing-effect" if it adds an effect, "wrong-form" if it changes the form of an effect already
in the model; "incomplete" when any move could not be scored (its sensitivity failed: the
statistic is unknown, not zero, so no effect is named and the residual is not called noise or a
discrepancy); else "discrepancy" when the residual is systematic (whiteness rejected: something
is left that no move explains), unless it is significantly correlated from sample to sample and
no larger than the noise (rms/noise <= CORRELATED_NOISE_RMS: correlated noise, reported with its
lag-1 correlation), else "noise".  The score tests allow for serially correlated noise
(:mod:`ngcart.loop.serial`).  Before a significant move is named, the mesh's own error is
scored as its rival (:mod:`ngcart.loop.meshcheck`: the fitted model on a finer mesh and at a
finer time tolerance): when refining could remove about as much chi^2 as the move, the verdict
is "resolution" (re-run finer before reading effects) and no effect is named; ``refine=False``
skips the check.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ngcart.io.errors import SolverError
from ngcart.loop.forward import solve_ahead
from ngcart.loop.meshcheck import Refinement
from ngcart.loop.moves import fit_records, moves_for, replayed_nulls, replayed_solves, score
from ngcart.loop.phases import EARLY_END, LATE_END, PHASES, phase_labels
from ngcart.loop.serial import lag1
from ngcart.loop.stats import format_p, whiteness

ALPHA = 0.01
#: a residual that is not white but no larger than the noise (rms/noise at most this) and
#: significantly correlated from sample to sample is read as correlated noise, not as a
#: discrepancy: a systematic misfit adds to the noise's variance, correlated noise does not
CORRELATED_NOISE_RMS = 1.1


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
                     "n_points": int(r.size), "phases": phases, "lag1_correlation": lag1(r),
                     "whiteness": {"runs_test_p": w["runs_test"]["p_value"],
                                   "ljung_box_p": w["ljung_box"]["p_value"],
                                   "systematic": w["systematic"]}})
    pooled = whiteness(wres, alpha)
    rhos = [r["lag1_correlation"] for r in runs]
    correlated = bool(pooled["systematic"] and any(rhos) and fit.rms_over_noise <= CORRELATED_NOISE_RMS)
    return {"rms_over_noise": fit.rms_over_noise, "runs": runs, "whiteness": pooled,
            "systematic": pooled["systematic"], "serial_correlation": rhos, "correlated_noise": correlated,
            "phase_rule":
            f"ramp/loading = drive changing; a hold is split by the fraction of its relaxation still "
            f"to come (fitted curve): early > {EARLY_END:g}, late > {LATE_END:g}, equilibrium <= {LATE_END:g}"}


#: diagnosis verdicts: a move is significant (adding an effect / changing an effect's form), or
#: one is but the mesh's error rivals it ("resolution"), or none is; "incomplete": some move
#: could not be scored, so neither a ranking nor the absence of a significant move can be read
VERDICTS = ("missing-effect", "wrong-form", "resolution", "incomplete", "discrepancy", "noise")


@dataclass(eq=False)
class Diagnosis:
    """Result of :func:`diagnose`: ``where``, ranked ``candidates`` (scored moves), ``verdict`` and
    ``effect`` (the effect of the best significant move)."""

    fit: object
    where: dict
    candidates: list
    verdict: str
    effect: str | None
    explanation: str
    alpha: float
    threshold: float
    log: list = field(default_factory=list)
    mesh: object = None        # ngcart.loop.meshcheck.MeshCheck of the best significant move, or None

    @property
    def best(self):
        return self.candidates[0] if self.candidates else None

    @property
    def significant(self) -> list:
        return [c for c in self.candidates if c.p_value < self.threshold]

    def to_dict(self) -> dict:
        f = self.fit
        return {
            "model": {"kinematics": f.kinematics, "effects": list(f.effects),
                      **({"options": f.options} if f.options else {}),
                      "parameters": f.parameters_dict()},
            "noise": {"sigma": f.noise, "unit": f.unit, "source": f.noise_source},
            "rms_over_noise": f.rms_over_noise, "chi2": f.chi2, "aic": f.aic, "n_points": f.n_points,
            "where": self.where,
            "candidates": [c.to_dict() for c in self.candidates],
            "verdict": self.verdict, "effect": self.effect,
            "move": self.best.name if self.verdict in ("missing-effect", "wrong-form") else None,
            "explanation": self.explanation,
            "mesh_check": (self.mesh.to_dict() if self.mesh is not None else
                           {"skipped": "no significant move" if not self.significant else "switched off"}),
            "alpha": self.alpha, "candidate_threshold": self.threshold,
            "method": "score (Lagrange-multiplier) test of every move (add an effect, raise an "
                      "order, release a shape constant, switch a form) at the values that reproduce "
                      "the fit, after projecting out the fitted parameters' sensitivities; one-sided "
                      "where the null is a bound; a non-nested form switch as the blend toward the "
                      "matched new form; sensitivities from the fit's states replayed at the null (platen "
                      "devices; ngcart.loop.moves) or by finite differences on frozen time grids; "
                      "significance threshold alpha / number of moves (Bonferroni)",
            "log": list(self.log),
        }

    def report(self) -> str:
        f = self.fit
        lines = [f"[[Diagnosis]] model {list(f.effects) or 'base'}: rms/noise = {f.rms_over_noise:.3f} "
                 f"(sigma = {f.noise:.3g} {f.unit})"]
        w = self.where["whiteness"]
        lines.append(f"    whiteness: runs test p = {w['runs_test']['p_value']:.3g}, Ljung-Box p = "
                     f"{w['ljung_box']['p_value']:.3g} -> "
                     + ("consistent with correlated noise" if self.where.get("correlated_noise") else
                        "systematic misfit" if w["systematic"] else "consistent with white noise"))
        rhos = self.where.get("serial_correlation", [])
        if any(rhos):
            lines.append(f"    serial correlation (lag 1, per run): {', '.join(f'{r:.2f}' for r in rhos)}; "
                         "the moves' statistics allow for the correlation the residual left by each "
                         "move still has (ngcart.loop.serial)")
        lines.append("[[Where]] rms/noise per run and phase")
        for run in self.where["runs"]:
            ph = ", ".join(f"{k} {v['rms_over_noise']:.2f}" for k, v in run["phases"].items())
            lines.append(f"    {run['name']}: {run['rms_over_noise']:.2f}  ({ph})")
        lines.append(f"[[Moves]] (significant when p < {self.threshold:.2g})")
        for c in self.candidates:
            if not c.scored:
                lines.append(f"    {c.rank}. {c.name:<44} not scored: {c.error}")
                continue
            est = ", ".join(f"{k} ~ {v:.3g}" for k, v in c.estimate.items())
            lines.append(f"    {c.rank}. {c.name:<44} LM = {c.statistic:10.2f}  p = "
                         f"{format_p(c.p_value, c.log10_p):>8}  predicted rms/noise "
                         f"{c.predicted_rms_over_noise:.3f}  ({est})")
        if not self.candidates:
            lines.append("    (the model admits no move)")
        m = self.mesh
        if m is not None and m.computed:
            lines.append(f"[[Mesh check]] refining changes the prediction by {m.rms:.3g} {f.unit} rms; "
                         f"LM_h = {m.potential:.1f}, LM_refine = {m.score:.1f} against LM = "
                         f"{m.best_statistic:.1f} of {m.best} (rule {m.rule}: ratio {m.ratio:.2f}, "
                         f"rival from {m.competitive:g})")
        elif m is not None:
            lines.append(f"[[Mesh check]] not computed: {m.error or m.skipped}")
        lines.append(f"[[Verdict]] {self.verdict}" + (f": {self.best.name}" if self.effect else ""))
        lines.append(f"    {self.explanation}")
        return "\n".join(lines)

    __str__ = report

    def write(self, out, *, figures: bool = True, top: int = 3) -> list:
        from pathlib import Path

        from ngcart.io.results import write_json
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "diagnosis.json", self.to_dict())
        names = ["diagnosis.json"]
        if figures:
            from ngcart.loop.figures import plot_diagnosis
            names += [p.name for p in plot_diagnosis(self, out, top=top)]
        return names


def incomplete_text(unscored, total: int, best, threshold: float) -> str:
    """The explanation of an "incomplete" diagnosis: which moves could not be scored and why."""
    names = ", ".join(c.name for c in unscored)
    text = (f"could not score {len(unscored)} of {total} moves ({names}): {unscored[0].error}. "
            "A move that cannot be scored may be the one that explains the misfit, so no effect "
            "is named and the residual is not called noise or a discrepancy")
    if best is not None:
        text += (f" (the best scored move, {best.name}, has p = {format_p(best.p_value, best.log10_p)}"
                 + (", significant" if best.p_value < threshold else ", not significant") + ")")
    return text + ("; re-run at a finer time tolerance (rtol) or with the moves' effects left out "
                   "of the candidates to read the others")


def diagnose(fit, *, candidates=None, alpha: float = ALPHA, check_null: bool = False,
             log=None, refine: Refinement | bool = True) -> Diagnosis:
    """Diagnose a :class:`ngcart.loop.fitting.FitResult` (see the module doc); ``candidates``: the
    effects that may be added (default: every registered effect); ``refine``: the mesh check of
    a significant move (True; a :class:`ngcart.loop.meshcheck.Refinement` to share its finer
    forward models between diagnoses; False: skipped)."""
    messages = []

    def note(m):
        messages.append(m)
        if log:
            log(m)

    records = fit_records(fit)          # the fit's states, replayed by every score test
    moves = moves_for(fit, candidates)
    ahead = []
    ex = fit.bank.executor if fit.bank is not None else None
    if ex is not None and ex.workers > 1 and not check_null:
        # the moves' perturbed runs as one batch of tasks (the same solves, the workers kept busy)
        ahead = replayed_solves(fit, moves)
        solve_ahead(ahead)
    try:
        records.batch(replayed_nulls(fit, moves))     # every replayed column in one replay
    except SolverError as e:                          # each move then replays alone (and fails alone)
        note(f"the moves' null replay in one batch failed ({e}); replaying them one by one")
    cands = [score(fit, m, check_null=check_null, log=note, records=records) for m in moves]
    for fm, _ in ahead:
        fm.drop_ahead()
    cands.sort(key=lambda c: (not c.scored, c.rank_key, -c.statistic, c.name))
    for i, c in enumerate(cands):
        c.rank = i + 1
        if c.null_mismatch is not None and c.null_mismatch > 1e-3:
            note(f"move {c.name}: its null does not reproduce the model "
                 f"(max difference {c.null_mismatch:.2g} sigma)")
    wh = where(fit, alpha)
    threshold = alpha / max(len(cands), 1)
    best = cands[0] if cands else None
    pooled = wh["whiteness"]
    mesh = None
    unscored = [c for c in cands if not c.scored]
    if unscored:
        text = incomplete_text(unscored, len(cands), best if best is not None and best.scored else None,
                               threshold)
        note(text)
        return Diagnosis(fit, wh, cands, "incomplete", None, text, alpha, threshold, messages)
    if best is not None and best.p_value < threshold and refine:
        mesh = (refine if isinstance(refine, Refinement) else Refinement()).check(fit, best, log=note)
    if mesh is not None and mesh.rival:
        verdict, effect = "resolution", None
        text = mesh.explanation(fit.unit, fit.noise)
    elif best is not None and best.p_value < threshold:
        verdict = "missing-effect" if best.kind == "add" else "wrong-form"
        effect = best.effect
        text = (f"{best.name} is predicted to lower rms/noise from {fit.rms_over_noise:.2f} to "
                f"{best.predicted_rms_over_noise:.2f} (score test p = {format_p(best.p_value, best.log10_p)})")
        if best.predicted_rms_over_noise > 1.5:
            text += ("; even so the misfit would stay well above the noise: another move may be "
                     "needed too, or the misfit is not in the library")
    elif wh["systematic"] and not wh["correlated_noise"]:
        verdict, effect = "discrepancy", None
        text = (f"the misfit is systematic (runs test p = {pooled['runs_test']['p_value']:.2g}, Ljung-Box "
                f"p = {pooled['ljung_box']['p_value']:.2g}) but no move explains it "
                f"(best: {best.name + ', p = ' + format_p(best.p_value, best.log10_p) if best else 'none'});"
                " the residual signature per phase is the lead for a new effect")
    else:
        verdict, effect = "noise", None
        text = (f"nothing significant is left: the residual is consistent with white noise and no "
                f"move reaches p < {threshold:.2g}")
        if wh["correlated_noise"]:
            text = (f"nothing significant is left: the residual is not white but serially correlated "
                    f"(lag-1 correlation {', '.join(f'{r:.2f}' for r in wh['serial_correlation'])} per run) "
                    f"at rms/noise {fit.rms_over_noise:.2f} <= {CORRELATED_NOISE_RMS:g}, as correlated noise "
                    f"would be, and no move reaches p < {threshold:.2g} once the tests allow for that "
                    "correlation")
        if fit.rms_over_noise > 1.3:
            text += (f"; note rms/noise = {fit.rms_over_noise:.2f} > 1: the noise sigma "
                     f"({fit.noise_source}) may be too small")
    return Diagnosis(fit, wh, cands, verdict, effect, text, alpha, threshold, messages, mesh=mesh)
