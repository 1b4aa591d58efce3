"""The loop: diagnose -> take the best identifiable move -> refit, until nothing identifiable is left.

    imp = improve(experiment, model)      # model: ModelSpec or Biphasic (the base model)
    print(imp.report());  imp.write(out)  # improve.json, final_model.toml, figures

Stage 0 fits the given model.  Each further stage refits with the significant moves of the last
diagnosis (:mod:`ngcart.loop.moves`: add an effect, raise an order, release a shape constant, switch a
form) in the order of their p-values, at most ``max_tries``, until one passes the gate and the
next is not competitive (its score statistic below half the passing one's).  Every refit goes
through the identifiability gate (:mod:`ngcart.loop.gate`: likelihood-ratio test, confidence
intervals of the new parameters, correlations, and the leave-one-run-out error of
:mod:`ngcart.loop.crossval`; the model before the move is held to the lower bound its own
residual gives when the move's held-out error lies below it, and its held-out fits are not
run).  Among the moves that pass, the lowest AIC wins — unless a move of *another effect* also
passes within ``AMBIGUOUS_AIC`` and predicts the held-out runs about as well: then the stage is
*ambiguous*, nothing is added, and both are reported with what would separate them.
Once a refit leaves only noise, a contender with more free parameters is not refitted (at the
noise floor it could lower AIC only by fitting noise), nor another form of the same effect
(the answer "this effect" stands; forms that tie at the noise floor are not identifiable).
A contender that cannot tie the best passing move on AIC is not finished: no held-out fits once its refit ends AMBIGUOUS_AIC above it, and with a coarse level no fine fit
once its coarse fit bounds the fine chi^2 above that (:mod:`ngcart.loop.multilevel`, Screening).  A stage whose model holds a scanned nuisance (a relaxation time) and still
misses something is first refitted from the nuisance's other scan values (a *restart*): a
refit that ended in a local basin leaves a misfit a spurious effect would absorb.

The end is one of five honest answers:
  noise        the residual is consistent with the noise; the moves taken are the answer;
  discrepancy  the residual stays systematic and no move passes the gate: where it lives (runs
               and phases), its shape (figure), the best move that failed and why; the model's
               effects and that move's effect are the neighbourhood to look in;
  ambiguous    two moves of different effects explain the data equally well;
  resolution   a move is significant but refining the mesh could remove about as much chi^2
               (:mod:`ngcart.loop.meshcheck`): nothing is added, re-run finer before reading
               effects (``refine=False`` skips that check);
  incomplete   the last diagnosis could not score some move (its sensitivity failed): nothing
               more is added and the residual is not judged; which moves and why.
Acceptance: a move is kept only if its stage, or a later one, brings rms/noise to at most ``far``
(default 2); beyond that last stage the moves absorb part of a misfit they do not explain, are
not accepted, and the verdict is "discrepancy".
"""
from __future__ import annotations

import time

from ngcart.io.errors import SolverError
from ngcart.loop.crossval import held_out_bound, leave_one_run_out
from ngcart.loop.diagnosis import ALPHA, diagnose, where
from ngcart.loop.fitting import fit as _fit
from ngcart.loop.gate import check as gate_check
from ngcart.loop.meshcheck import Refinement
from ngcart.loop.moves import free_after
from ngcart.loop.multilevel import Screened, multilevel_fit, two_level_refit
from ngcart.loop.objective import GAIN_TOL, GRID_SPAN
from ngcart.loop.stages import FAR, VERDICTS, Improvement, Stage, Trial
from ngcart.physics.modelfile import ModelSpec

__all__ = ["improve", "Improvement", "Stage", "Trial", "FAR", "VERDICTS"]

#: a move whose score statistic is at least this fraction of a passing one's is refitted too
COMPETITIVE = 0.5
#: passing moves of different effects closer than this in AIC (and in held-out chi^2) are not
#: separated by the data (Burnham & Anderson's "substantial support" range)
AMBIGUOUS_AIC = 10.0
#: a move with a scanned nuisance (a relaxation time) is refitted from every scan point whose
#: score statistic is at least this fraction of the best one's, and the lowest chi^2 is kept: the
#: refit's landscape in such a nuisance has several basins
MULTISTART = 0.75
#: a final model at noise in sample whose leave-one-run-out misfit exceeds this (rms/noise) gets
#: a caveat in the explanation: it fits each run but does not predict one run from the others
HELD_OUT_CAVEAT = 1.5


def held_out_caveat(held_out) -> str | None:
    """The caveat of a "noise" verdict whose held-out rms/noise exceeds HELD_OUT_CAVEAT (the worst
    run named), else None: within the runs the laws fit, across them they extrapolate poorly,
    so their forms may differ from the tissue's (docs/discovery.md)."""
    if held_out is None or not held_out.rms_over_noise > HELD_OUT_CAVEAT:
        return None
    runs = getattr(held_out, "runs", None) or []
    worst = max(runs, key=lambda r: r["rms_over_noise"]) if runs else None
    return (f"caveat: each run is fitted to the noise, but a run left out is predicted by the model "
            f"fitted to the others only to rms/noise {held_out.rms_over_noise:.2f}"
            + (f" (worst {worst['name']}: {worst['rms_over_noise']:.2f})" if worst else "")
            + "; the laws' forms may differ from the "
            "tissue's, so read the parameters as describing these runs, not as extrapolating beyond them")


def _refit(cur, cand, refit, hopeless=None) -> Trial:
    """Refit ``cur`` after the scored move ``cand`` (``refit(fit, spec, alternatives, hopeless)``:
    :meth:`_Loop.refit`), from its linearised start values (and from the competitive points of
    its nuisance scan, keeping the lowest chi^2).  A refit screened on the coarse level
    (``hopeless``) makes a skipped trial when every start is screened."""
    move = cand.move
    free = free_after(cur, move)
    best, errors, screened = None, [], []
    for c in [cand] + [a for a in cand.alternatives if a.statistic >= MULTISTART * cand.statistic]:
        starts = c.start_values()
        spec = ModelSpec(cur.kinematics, move.effects, starts[0], free, options=move.options)
        try:
            f = refit(cur, spec, starts[1:], hopeless)
        except Screened as e:
            screened.append(str(e))
            continue
        except SolverError as e:
            errors.append(str(e))
            continue
        if best is None or f.chi2 < best.chi2:
            best = f
    if best is not None:
        return Trial(cand, best)
    if screened and not errors:
        return Trial(cand, skipped=f"{screened[0]}: it cannot tie the best passing move on AIC")
    return Trial(cand, error=(errors or screened)[0])


def _where_summary(dx, limit: int = 4) -> dict:
    """The runs and phases that carry the misfit, worst first."""
    runs = [{"run": r["name"], "rms_over_noise": r["rms_over_noise"], "systematic": r["whiteness"]["systematic"]}
            for r in dx.where["runs"]]
    phases = sorted(({"run": r["name"], "phase": k, "rms_over_noise": v["rms_over_noise"],
                      "mean_over_noise": v["mean_over_noise"]}
                     for r in dx.where["runs"] for k, v in r["phases"].items()),
                    key=lambda d: -d["rms_over_noise"])
    return {"runs": sorted(runs, key=lambda d: -d["rms_over_noise"]), "phases": phases[:limit]}


#: a model holding a scanned nuisance (a relaxation time) that still misses something is refitted
#: from the nuisance's scan values farther than this factor from its fitted value (a restart) ...
RESTART_RATIO = 2.5
#: ... and the restart is kept when it lowers chi^2 by at least this (same structure: Delta AIC)
RESTART_GAIN = 10.0


class _Loop:
    """The state one run of :func:`improve` shares between its steps (options, log, held-out)."""

    def __init__(self, *, candidates, alpha, max_tries, cross_validate, fit_kw, log, refine=True,
                 coarse=None):
        self.candidates, self.alpha, self.max_tries = candidates, alpha, max_tries
        self.cross_validate, self.fit_kw, self.log = cross_validate, fit_kw, log
        self.coarse = coarse                # a coarser ForwardBank: refits go through it first
        self.refinement = Refinement() if refine else False    # the finer models, shared by the stages
        self.messages = []

    def note(self, m):
        self.messages.append(m)
        if self.log:
            self.log(m)

    def diagnose(self, fit):
        d = diagnose(fit, candidates=self.candidates, alpha=self.alpha, refine=self.refinement)
        if d.mesh is not None:
            self.note(next((m for m in d.log if m.startswith("mesh check")), "mesh check: "
                           + str(d.mesh.error or d.mesh.skipped)))
        return d

    def refit(self, fit, spec, alternatives=(), hopeless=None):
        """``spec`` fitted to ``fit``'s data: directly, or first on the coarse bank
        (:func:`ngcart.loop.multilevel.two_level_refit`, the agreement noted; raises its
        ``Screened`` when the fine chi^2 is bound to exceed ``hopeless``)."""
        if self.coarse is not None:
            try:
                ml = two_level_refit(fit, spec, coarse=self.coarse, alternatives=alternatives,
                                     hopeless=hopeless, **self.fit_kw)
            except SolverError as e:        # the coarse level fails where the fine one may not
                self.note(f"  the coarse refit failed ({e}); refitting on the loop's resolution")
            else:
                self.note(f"  {ml.summary()}")
                return ml.fine
        return fit.refit_spec(spec, alternatives=alternatives, **self.fit_kw)

    def held_out(self, fit):
        stop = {k: self.fit_kw[k] for k in ("gain_tol", "grid_span") if k in self.fit_kw}
        return leave_one_run_out(fit, **stop) if self.cross_validate else None

    def held_out_before(self, cur: Stage, after):
        """The held-out misfit of ``cur``'s fit against which a move's (``after``) is judged: the
        lower bound of :func:`ngcart.loop.crossval.held_out_bound` when ``after`` lies below it
        (the gate's comparison is then decided, the fits not run), else the held-out fits."""
        if cur.held_out is not None and not cur.held_out.bound:
            return cur.held_out
        bound = cur.held_out if cur.held_out is not None else held_out_bound(cur.fit)
        if after is not None and bound is not None and after.rms_over_noise < bound.rms_over_noise:
            return bound
        return self.held_out(cur.fit)

    def gate(self, cur: Stage, t: Trial, floor: float | None = None):
        """The identifiability gate of the refit ``t`` from the stage ``cur`` (module doc).
        ``floor``: the lowest AIC of the moves that passed before it; a refit at least
        AMBIGUOUS_AIC above it can neither win nor tie, and its held-out fits are not run."""
        cdx, cand = cur.diagnosis, t.candidate
        t.gate = gate_check(cur.fit, t.fit, cand, threshold=cdx.threshold, alpha=self.alpha)
        if t.gate.passed and floor is not None and t.fit.aic - floor >= AMBIGUOUS_AIC:
            t.gate.held_out_skipped = (f"AIC {t.fit.aic - floor:+.1f} above the best passing move: "
                                       "it can neither win nor tie")
        elif t.gate.passed and self.cross_validate and len(cur.fit.experiment.runs) > 1:
            t.held_out = self.held_out(t.fit)
            cur.held_out = self.held_out_before(cur, t.held_out)
            t.gate = gate_check(cur.fit, t.fit, cand, threshold=cdx.threshold, alpha=self.alpha,
                                held_before=cur.held_out, held_after=t.held_out)
            # another effect may still be missing: take the move provisionally (see _conclude)
            t.provisional = t.gate.held_out_only and where(t.fit, self.alpha)["systematic"]

    def step(self, cur: Stage) -> tuple[list, dict]:
        """Refit the significant moves of ``cur``'s diagnosis (module doc): (trials, diagnoses of
        passing refits made on the way)."""
        trials, diagnosed, at_noise = [], {}, None
        sig = cur.diagnosis.significant[:self.max_tries]
        for k, cand in enumerate(sig):
            passing = [t for t in trials if t.passed]
            if passing and cand.statistic < COMPETITIVE * max(t.candidate.statistic for t in passing):
                break                       # a move passed and this one is not competitive with it
            free_new = free_after(cur.fit, cand.move)
            skip = None
            if at_noise is not None and len(free_new) > len(at_noise.fit.free):
                skip = (f"{at_noise.candidate.name} already leaves only noise (rms/noise "
                        f"{at_noise.fit.rms_over_noise:.3f}) with fewer free parameters "
                        f"({len(at_noise.fit.free)} < {len(free_new)})")
            elif at_noise is not None and cand.effect == at_noise.candidate.effect:
                skip = (f"{at_noise.candidate.name} already leaves only noise (rms/noise "
                        f"{at_noise.fit.rms_over_noise:.3f}) with the same effect: at the noise floor "
                        "another form of it cannot be told apart")
            if skip:
                trials.append(Trial(cand, skipped=skip))
                self.note(f"  {cand.name}: not refitted: {skip}")
                continue
            self.note(f"refit: {cand.name} (score p = {cand.p_value:.2g}, predicted rms/noise "
                      f"{cand.predicted_rms_over_noise:.3f}, free {', '.join(free_new)})")
            floor = min((u.fit.aic for u in passing), default=None)
            # the chi^2 above which this move could not tie the best passing one (AIC = chi^2 + 2 p)
            hopeless = None if floor is None else floor + AMBIGUOUS_AIC - 2 * len(free_new)
            t = _refit(cur.fit, cand, self.refit, hopeless)
            trials.append(t)
            if t.skipped:
                self.note(f"  {cand.name}: not refitted on the fine level: {t.skipped}")
                continue
            if t.fit is None:
                self.note(f"  {cand.name}: the refit failed ({t.error})")
                continue
            self.gate(cur, t, floor)
            self.note(f"  {cand.name}: rms/noise {t.fit.rms_over_noise:.3f}, AIC {t.fit.aic:.1f}; "
                      f"gate: {t.gate.summary()}" + (" (taken provisionally: the misfit is still "
                                                      "systematic, another move may be missing)"
                                                      if t.provisional else ""))
            if t.passed and at_noise is None and any(c.statistic >= COMPETITIVE * cand.statistic
                                                     for c in sig[k + 1:]):
                # diagnosed now (not only if chosen) to know whether the contenders still matter
                diagnosed[id(t)] = d = self.diagnose(t.fit)
                if d.verdict == "noise":
                    at_noise = t
        return trials, diagnosed

    def stage_of(self, t: Trial, diagnosed: dict, tried: list) -> Stage:
        d = diagnosed.get(id(t)) or self.diagnose(t.fit)
        self.note(f"stage ({t.candidate.move.kind}: {t.candidate.name}): rms/noise = "
                  f"{t.fit.rms_over_noise:.3f} (predicted {t.candidate.predicted_rms_over_noise:.3f}), "
                  f"AIC = {t.fit.aic:.1f}, verdict {d.verdict}" + (f" ({d.best.name})" if d.effect else ""))
        return Stage(t.fit, d, t, held_out=t.held_out, tried=tried)

    def restart(self, st: Stage) -> Stage:
        """Before another move is added to a model with a scanned nuisance (a relaxation time),
        refit the same structure from the nuisance's other scan values: a refit that ended in a
        local basin of the nuisance leaves a misfit that a spurious effect would absorb.  Returns
        the stage at the best basin (re-diagnosed, held-out recomputed) or ``st``."""
        if st.diagnosis.verdict not in ("missing-effect", "wrong-form"):
            return st
        fit, best = st.fit, st.fit
        cat = fit.params
        for name in fit.free:
            cur = fit.values[name]
            for v in getattr(cat.get(name), "scan", ()) or ():
                if cur > 0 and max(v / cur, cur / v) < RESTART_RATIO:
                    continue
                spec = fit.spec()
                spec.parameters[name] = v
                try:
                    f = self.refit(fit, spec)
                except SolverError as e:
                    self.note(f"  restart from {name} = {v:g}: the refit failed ({e})")
                    continue
                self.note(f"  restart from {name} = {v:g}: {name} -> {f.values[name]:.4g}, rms/noise "
                          f"{f.rms_over_noise:.3f} (chi^2 {f.chi2:.1f} against {fit.chi2:.1f})")
                if f.chi2 < best.chi2 - RESTART_GAIN:
                    best = f
        if best is fit:
            return st
        d = self.diagnose(best)
        self.note(f"stage restarted: a better basin (chi^2 {fit.chi2:.1f} -> {best.chi2:.1f}, rms/noise "
                  f"{best.rms_over_noise:.3f}), verdict {d.verdict}" + (f" ({d.best.name})" if d.effect else ""))
        return Stage(best, d, st.trial, held_out=self.held_out(best), tried=st.tried)

    def look_ahead(self, cur: Stage, tied: list, diagnosed: dict):
        """Tied moves of different effects that leave a systematic misfit: one more move on each
        branch.  Returns (the branch's trial, its next trial or None, the stage of the branch) of
        a branch that then beats every other by AMBIGUOUS_AIC, else None."""
        outcomes = []
        for t in tied:
            self.note(f"look-ahead after {t.candidate.name}")
            st = self.stage_of(t, diagnosed, [])
            nxt = None
            if st.diagnosis.verdict in ("missing-effect", "wrong-form"):
                trials, _ = self.step(st)
                ok = sorted((u for u in trials if u.passed), key=lambda u: u.fit.aic)
                nxt = ok[0] if ok else None
            outcomes.append((t, nxt, st, (nxt or t).fit.aic))
        outcomes.sort(key=lambda o: o[3])
        if all(o[3] - outcomes[0][3] >= AMBIGUOUS_AIC for o in outcomes[1:]):
            return outcomes[0]
        return None


def improve(experiment, model=None, *, fitted=None, free=None, options=None, bank=None,
            candidates=None, alpha: float = ALPHA, far: float = FAR, max_stages: int = 4,
            max_tries: int = 3, cross_validate: bool = True, fit_kw: dict | None = None,
            log=None, refine: bool = True, coarse=None) -> Improvement:
    """Run the loop (see the module doc); ``fitted`` skips the first fit; ``candidates``: the
    effects that may be added (default: every registered effect); ``cross_validate``: the
    gate's leave-one-run-out check (with two or more runs); ``refine``: the diagnoses' mesh
    check of a significant move (:mod:`ngcart.loop.meshcheck`); ``coarse``: a ForwardBank of a
    coarser resolution (needs ``bank``): the first fit, every refit and restart walk to near
    their optimum there and finish on ``bank`` (:mod:`ngcart.loop.multilevel`; every statistic
    is the fine fit's)."""
    t0 = time.perf_counter()
    fit_kw = dict(fit_kw or {})
    fit_kw.setdefault("log", log)        # the fits report their evaluations to the caller's log
    fit_kw.setdefault("gain_tol", GAIN_TOL)       # stop within 0.1 stderr of each optimum
    fit_kw.setdefault("grid_span", GRID_SPAN)     # replay grids near an optimum
    loop = _Loop(candidates=candidates, alpha=alpha, max_tries=max_tries,
                 cross_validate=cross_validate, fit_kw=fit_kw, log=log, refine=refine, coarse=coarse)
    if fitted is None and coarse is not None:
        try:
            ml = multilevel_fit(experiment, model, free, coarse=coarse, bank=bank, **fit_kw)
        except SolverError as e:
            loop.note(f"the coarse fit failed ({e}); fitting on the loop's resolution")
        else:
            loop.note(ml.summary())
            fitted = ml.fine
    first = fitted or _fit(experiment, model, free, options=options, bank=bank, **fit_kw)
    dx = loop.diagnose(first)
    stages = [Stage(first, dx)]
    loop.note(f"stage 0 ({', '.join(first.effects) or 'base'}): rms/noise = {first.rms_over_noise:.3f}, "
              f"AIC = {first.aic:.1f}, verdict {dx.verdict}" + (f" ({dx.best.name})" if dx.effect else ""))
    tried, competing, stop, failed_best = [], [], None, None
    while stop is None:
        cur = stages[-1]
        if cur.diagnosis.verdict not in ("missing-effect", "wrong-form"):
            stop = cur.diagnosis.verdict
            break
        if len(stages) > max_stages:
            stop = "max-stages"
            break
        trials, diagnosed = loop.step(cur)
        passing = sorted((t for t in trials if t.passed), key=lambda t: t.fit.aic)
        if not passing:
            tried += trials
            failed_best = next((t for t in trials if t.fit is not None), trials[0] if trials else None)
            stop = "no-move-passes"
            break
        best = passing[0]
        rivals = [t for t in passing[1:] if t.candidate.effect != best.candidate.effect
                  and t.fit.aic - best.fit.aic < AMBIGUOUS_AIC and not _held_out_separates(best, t)]
        if rivals and where(best.fit, alpha)["systematic"]:
            ahead = loop.look_ahead(cur, [best] + rivals, diagnosed)
            if ahead is not None:           # one branch pulls ahead one move later: take both moves
                first_t, nxt, st = ahead[:3]
                tried += [t for t in trials if t is not first_t]
                st.tried = [t for t in trials if t is not first_t]
                stages.append(st)
                if nxt is not None and len(stages) <= max_stages:
                    stages.append(loop.stage_of(nxt, {}, []))
                continue
        if rivals:
            competing = [best] + rivals
            tried += trials
            stop = "ambiguous"
            break
        others = [t for t in trials if t is not best]
        tried += others
        stages.append(loop.restart(loop.stage_of(best, diagnosed, others)))
    verdict, text, where_ = _conclude(stages, stop, far, failed_best, competing, max_stages)
    final = next(s for s in reversed(stages) if s.accepted)
    if cross_validate:                   # the held-out error before and after, for the report
        for s in {id(stages[0]): stages[0], id(final): final}.values():
            if s.held_out is None or (s is final and s.held_out.bound):
                s.held_out = loop.held_out(s.fit)
        caveat = held_out_caveat(final.held_out) if verdict == "noise" else None
        if caveat:
            text = f"{text}; {caveat}"
            loop.note(caveat)
    loop.note(f"final: {list(final.fit.effects) or 'base'}, rms/noise = {final.fit.rms_over_noise:.3f}, "
              f"verdict {verdict}")
    return Improvement(stages, final, verdict, text, tried, far, time.perf_counter() - t0, loop.messages,
                       discrepancy=where_, competing=competing)


def _held_out_separates(a: Trial, b: Trial) -> bool:
    """True when the held-out misfit tells the two refits apart (chi^2 differs by AMBIGUOUS_AIC)."""
    if a.held_out is None or b.held_out is None:
        return False
    return abs(a.held_out.chi2 - b.held_out.chi2) >= AMBIGUOUS_AIC


def _conclude(stages, stop, far, failed_best, competing, max_stages):
    """(verdict, explanation, where the misfit lives or None)."""
    ok = [i for i, s in enumerate(stages) if s.fit.rms_over_noise <= far]
    keep = ok[-1] if ok else 0
    # a provisional move (it did not predict the held-out runs yet) is kept only if the chain
    # after it ends below the held-out error of the stage before it
    unpredicted = None
    for j in range(1, keep + 1):
        if stages[j].trial.provisional:
            anchor, last = stages[j - 1].held_out, stages[keep].held_out
            if anchor is None or last is None or not last.rms_over_noise < anchor.rms_over_noise:
                unpredicted = [s.move.name for s in stages[j:keep + 1]]
                keep = j - 1
            break
    for i, s in enumerate(stages):
        s.accepted = i <= keep
    final, last = stages[keep], stages[-1]
    dx = final.diagnosis
    systematic = bool(dx.where["systematic"]) and not dx.where.get("correlated_noise")
    model_text = "the base model" if not final.fit.effects else f"the model {list(final.fit.effects)}"
    where_ = None

    def discrepancy(reason):
        nonlocal where_
        where_ = _where_summary(dx)
        where_["model"] = list(final.fit.effects)
        lead = []
        if failed_best is not None:
            where_["best_failed_move"] = failed_best.to_dict()
            lead.append(failed_best.candidate.effect)
        elif dx.best is not None:
            where_["best_move"] = {"name": dx.best.name, "p_value": dx.best.p_value}
            lead.append(dx.best.effect)
        where_["neighbourhood"] = sorted(set(lead) | {s.added for s in stages[1:] if s.added})
        worst = ", ".join(f"{p['run']} / {p['phase']} ({p['rms_over_noise']:.2f})" for p in where_["phases"][:3])
        return (f"{reason}. The misfit of {model_text} (rms/noise {final.fit.rms_over_noise:.2f}) is "
                f"systematic and lives mostly in {worst}; look near "
                f"{', '.join(where_['neighbourhood']) or 'the base model'} (its residual signature per "
                "phase is the lead for a new effect or form)")

    if unpredicted:
        return "discrepancy", discrepancy(
            f"the moves {', '.join(unpredicted)} lower the in-sample misfit but the model after them "
            "does not predict the held-out runs better than before them: not accepted"), where_
    if keep < len(stages) - 1:
        rejected = [s.move.name for s in stages[keep + 1:]]
        return "discrepancy", discrepancy(
            f"the moves {', '.join(rejected)} absorb part of the misfit but leave rms/noise at "
            f"{last.fit.rms_over_noise:.2f} (> {far:g}): not accepted"), where_
    if stop == "noise":
        return "noise", dx.explanation, None
    if stop == "incomplete":
        return "incomplete", dx.explanation + (
            f" (the moves taken before it: {', '.join(s.move.name for s in stages[1:])})"
            if len(stages) > 1 else ""), None
    if stop == "resolution":
        return "resolution", dx.explanation + (
            f" (the moves taken before it: {', '.join(s.move.name for s in stages[1:])})"
            if len(stages) > 1 else ""), None
    if stop == "discrepancy":
        return "discrepancy", discrepancy("no move is significant"), where_
    if stop == "ambiguous":
        a, *others = competing
        alt = "; ".join(f"{t.candidate.name} (rms/noise {t.fit.rms_over_noise:.3f}, AIC "
                        f"{t.fit.aic - a.fit.aic:+.1f}" + (f", held-out {t.held_out.rms_over_noise:.3f}"
                                                           if t.held_out is not None else "") + ")"
                        for t in others)
        return "ambiguous", (
            f"{a.candidate.name} (rms/noise {a.fit.rms_over_noise:.3f}"
            + (f", held-out {a.held_out.rms_over_noise:.3f}" if a.held_out is not None else "")
            + f") and {alt} explain these data about as well, and both pass the gate: the data do not "
            "tell the effects apart, so neither is added. A run that separates them would (other speeds, "
            "amplitudes, an unloading phase or another test kind)"), None
    if stop == "no-move-passes":
        why = ""
        if failed_best is not None:
            why = (f"the best move, {failed_best.candidate.name}, "
                   + (f"failed to refit ({failed_best.error})" if failed_best.error else
                      "is not identifiable: " + "; ".join(failed_best.gate.reasons)))
        if systematic:
            return "discrepancy", discrepancy(
                "moves are significant in the score test, but none passes the identifiability gate"
                + (f" ({why})" if why else "")), where_
        return "noise", ("the residual is consistent with white noise; a score-significant move did not "
                         "pass the identifiability gate" + (f" ({why})" if why else "")), None
    verdict = "discrepancy" if systematic else "noise"
    text = f"stopped after {max_stages} moves; " + dx.explanation
    return verdict, (discrepancy(text) if verdict == "discrepancy" else text), where_
