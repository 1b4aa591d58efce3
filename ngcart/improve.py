"""The loop: diagnose -> add the best effect -> refit, until nothing significant is left.

    imp = improve(experiment, model)      # model: ModelSpec or Biphasic (the base model)
    print(imp.report());  imp.write(out)  # improve.json, final_model.toml, figures

Stage 0 fits the given model.  Each further stage refits with the best significant candidate of
the last diagnosis and with every other significant one whose predicted chi^2 drop is at least
half the best's (the score test ranks by a linearisation; close contenders are decided by the
refit), going down the ranking while none lowers AIC (at most ``max_tries`` refits; an added
effect starts at the score test's linearised estimate).  Once a refit leaves only noise (its
diagnosis says "noise"), a contender with more free parameters is not refitted: at the noise
floor it could lower AIC only by fitting noise (k superfluous parameters lower chi^2 by about k,
less than the 2k AIC charges), and such refits are the slowest (measured: fibrils hidden in
indentation reach rms/noise 0.91; the viscoelastic contender's refit ran at ~8 min per
evaluation and was stopped unfinished).
The lowest AIC wins; alternatives within 10 in AIC are reported as not separated by the data.
The loop stops when the verdict is "noise" or "unexplained", when no candidate lowers AIC, or
after ``max_stages``.

Acceptance: an added effect is kept only if its stage, or a later one, brings rms/noise to at
most ``far`` (default 2): a library effect that absorbs part of a misfit but leaves it far above
the noise is a wrong mechanism mimicking the right one, and keeping it would blur the residual
signature the user needs.  The final model is the last stage that passes; if that is not the
last stage, the verdict is "unexplained".
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass, field

from .diagnosis import ALPHA, diagnose
from .errors import SolverError
from .fitting import fit as _fit

FAR = 2.0
#: a candidate whose predicted chi^2 drop is at least this fraction of the best one's is refitted too
COMPETITIVE = 0.5
#: alternatives closer than this in AIC are reported as not separated by the data (Burnham & Anderson)
AMBIGUOUS_AIC = 10.0


@dataclass(eq=False)
class Stage:
    fit: object
    diagnosis: object
    added: str | None = None
    predicted: float | None = None     # rms/noise predicted by the previous diagnosis
    p_value: float | None = None
    accepted: bool = True
    alternatives: list = field(default_factory=list)   # other refits that also lowered AIC

    @property
    def ambiguous(self) -> list:
        """Alternatives within AMBIGUOUS_AIC of the chosen effect: the data do not separate them."""
        return [a for a in self.alternatives if a["delta_aic"] < AMBIGUOUS_AIC]

    @property
    def effects(self) -> list:
        return list(self.fit.effects)

    def to_dict(self) -> dict:
        f = self.fit
        return {"effects": self.effects, "added": self.added, "accepted": self.accepted,
                "rms_over_noise": f.rms_over_noise, "predicted_rms_over_noise": self.predicted,
                "p_value": self.p_value, "chi2": f.chi2, "aic": f.aic, "bic": f.bic,
                "n_free": len(f.free), "parameters": f.parameters_dict(),
                "alternatives": self.alternatives, "ambiguous_with": [a["effect"] for a in self.ambiguous],
                "verdict": self.diagnosis.verdict, "effect": self.diagnosis.effect,
                "candidates": [{"effect": c.effect, "p_value": c.p_value,
                                "predicted_rms_over_noise": c.predicted_rms_over_noise}
                               for c in self.diagnosis.candidates]}


@dataclass(eq=False)
class Improvement:
    stages: list
    final: Stage
    verdict: str
    explanation: str
    tried: list = field(default_factory=list)      # refits that did not lower AIC, failed or were skipped
    far: float = FAR
    wall_time: float = 0.0
    log: list = field(default_factory=list)

    @property
    def history(self) -> list:
        return [s.to_dict() for s in self.stages]

    def to_dict(self) -> dict:
        f = self.final.fit
        return {"history": self.history, "verdict": self.verdict, "explanation": self.explanation,
                "final": {"effects": list(f.effects), "rms_over_noise": f.rms_over_noise, "aic": f.aic,
                          "parameters": f.parameters_dict()},
                "not_improving": self.tried, "acceptance_rms_over_noise": self.far,
                "noise": {"sigma": f.noise, "unit": f.unit, "source": f.noise_source},
                "wall_time_s": self.wall_time, "log": list(self.log)}

    def report(self) -> str:
        lines = ["[[Improve]] stage by stage"]
        for i, s in enumerate(self.stages):
            pred = f" (predicted {s.predicted:.2f})" if s.predicted is not None else ""
            lines.append(f"    {i}. {'+ ' + s.added if s.added else 'base':<24} rms/noise = "
                         f"{s.fit.rms_over_noise:7.3f}{pred}  AIC = {s.fit.aic:10.1f}  "
                         f"verdict {s.diagnosis.verdict}" + ("" if s.accepted else "  [not accepted]")
                         + (f"  [about as good: {', '.join(a['effect'] for a in s.ambiguous)}]"
                            if s.ambiguous else ""))
        for t in self.tried:
            if "skipped" in t:
                lines.append(f"    not refitted + {t['effect']}: {t['skipped']} with fewer parameters")
                continue
            lines.append(f"    tried + {t['effect']}: " + (f"AIC {t['aic']:.1f} not lower" if t["aic"] is not None
                                                          else f"refit failed ({t['error']})") + " -> not added")
        lines.append(f"[[Final]] effects {list(self.final.fit.effects) or 'none'}: verdict {self.verdict}")
        lines.append(f"    {self.explanation}")
        lines.append(self.final.fit.report())
        return "\n".join(lines)

    __str__ = report

    def write(self, out, *, figures: bool = True) -> list:
        from pathlib import Path

        from .model import catalog
        from .modelfile import write_model
        from .results import write_json
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "improve.json", self.to_dict())
        write_model(self.final.fit.spec(), out / "final_model.toml", catalog)
        names = ["improve.json", "final_model.toml"]
        if figures:
            from .figures import plot_stages
            names += [p.name for p in plot_stages(self, out)]
        for i, s in enumerate(self.stages):        # each stage's fit and diagnosis, with figures
            s.fit.write(out / f"stage{i}", figures=figures)
            s.diagnosis.write(out / f"stage{i}", figures=figures)
            names.append(f"stage{i}/")
        return names


def free_for(fit, cand) -> tuple:
    """Free parameters after adding ``cand``: the fit's, plus the switch parameters the score test
    moved off their null (all of them if none moved), plus the effect's other non-fixed
    parameters; with several switch parameters a numbered one (tau2) goes with its switch (g2)."""
    from .model import catalog
    params = catalog(tuple(fit.effects) + (cand.effect,))
    active = [n for n in cand.parameters if cand.estimate[n] != cand.null[n]] or list(cand.parameters)
    others = [n for n in cand.nuisance if not params[n].fixed]

    def tag(n):
        m = re.search(r"(\d+)$", n)
        return m.group(1) if m else None
    if len(cand.parameters) > 1:
        tags = {tag(a) for a in active}
        others = [n for n in others if tag(n) is None or tag(n) in tags]
    return tuple(fit.free) + tuple(active) + tuple(others)


def improve(experiment, model=None, *, fitted=None, free=None, options=None, bank=None,
            candidates=None, alpha: float = ALPHA, far: float = FAR, max_stages: int = 4,
            max_tries: int = 2, fit_kw: dict | None = None, log=None) -> Improvement:
    """Run the loop (see the module doc); ``fitted`` skips the first fit."""
    t0 = time.perf_counter()
    messages = []
    fit_kw = dict(fit_kw or {})
    fit_kw.setdefault("log", log)        # the fits report their evaluations to the caller's log

    def note(m):
        messages.append(m)
        if log:
            log(m)

    first = fitted or _fit(experiment, model, free, options=options, bank=bank, **fit_kw)
    dx = diagnose(first, candidates=candidates, alpha=alpha)
    stages = [Stage(first, dx)]
    note(f"stage 0 ({', '.join(first.effects) or 'base'}): rms/noise = {first.rms_over_noise:.3f}, "
         f"AIC = {first.aic:.1f}, verdict {dx.verdict}" + (f" ({dx.effect})" if dx.effect else ""))
    tried, stop = [], None
    while stop is None:
        cur = stages[-1]
        if cur.diagnosis.verdict != "missing-effect":
            stop = cur.diagnosis.verdict
            break
        if len(stages) > max_stages:
            stop = "max-stages"
            break
        sig = cur.diagnosis.significant[:max_tries]
        # refit the best candidate, and those whose predicted chi^2 drop is competitive with it
        contenders = [c for c in sig if c.statistic >= COMPETITIVE * sig[0].statistic] if sig else []
        results, diagnosed, at_noise = [], {}, None
        for i, cand in enumerate(sig):
            if cand not in contenders and any(f.aic < cur.fit.aic for _, f in results):
                break                       # a contender already improved: no need to go on
            free_new = free_for(cur.fit, cand)
            if at_noise is not None and len(free_new) > len(at_noise[1].free):
                tried.append({"stage": len(stages), "effect": cand.effect, "aic": None,
                              "rms_over_noise": None, "skipped": f"+ {at_noise[0].effect} leaves noise"})
                note(f"  + {cand.effect}: not refitted: + {at_noise[0].effect} already leaves only "
                     f"noise (rms/noise {at_noise[1].rms_over_noise:.3f}) with fewer free parameters "
                     f"({len(at_noise[1].free)} < {len(free_new)})")
                continue
            note(f"refit with + {cand.effect} (predicted rms/noise {cand.predicted_rms_over_noise:.3f}, "
                 f"start {', '.join(f'{k}={v:.3g}' for k, v in cand.estimate.items())}, free {', '.join(free_new)})")
            # start points: the linearised estimate (with and without the fitted parameters'
            # re-adjustment), and a tenth of the way from the null (where the solver surely runs)
            timid = {k: cand.null[k] + 0.1 * (v - cand.null[k]) for k, v in cand.estimate.items()}
            try:
                f2 = cur.fit.refit(add=cand.effect, start=dict(cand.estimate), free=free_new,
                                   alternatives=[cand.adjusted, timid], **fit_kw)
            except SolverError as e:
                tried.append({"stage": len(stages), "effect": cand.effect, "aic": None,
                              "rms_over_noise": None, "error": str(e)})
                note(f"  + {cand.effect}: the refit failed ({e}): not added")
                continue
            results.append((cand, f2))
            if f2.aic >= cur.fit.aic:
                tried.append({"stage": len(stages), "effect": cand.effect, "aic": f2.aic,
                              "rms_over_noise": f2.rms_over_noise})
                note(f"  + {cand.effect}: AIC {f2.aic:.1f} is not below {cur.fit.aic:.1f}: not added")
            elif at_noise is None and any(c in contenders for c in sig[i + 1:]):
                # diagnosed now (not only if chosen) to know whether the contenders still matter
                diagnosed[cand.effect] = d = diagnose(f2, candidates=candidates, alpha=alpha)
                if d.verdict == "noise":
                    at_noise = (cand, f2)
        improving = sorted(((c, f) for c, f in results if f.aic < cur.fit.aic), key=lambda cf: cf[1].aic)
        if not improving:
            stop = "no-improvement"
            break
        new = improving[0]
        others = [{"effect": c.effect, "aic": f.aic, "delta_aic": f.aic - new[1].aic,
                   "rms_over_noise": f.rms_over_noise} for c, f in improving[1:]]
        for o in others:
            note(f"  + {o['effect']} also lowers AIC (rms/noise {o['rms_over_noise']:.3f}, "
                 f"AIC {o['aic']:.1f}, {o['delta_aic']:+.1f} vs the chosen one)")
        cand, f2 = new
        d2 = diagnosed.get(cand.effect) or diagnose(f2, candidates=candidates, alpha=alpha)
        stages.append(Stage(f2, d2, cand.effect, cand.predicted_rms_over_noise, cand.p_value,
                            alternatives=others))
        note(f"stage {len(stages) - 1} (+ {cand.effect}): rms/noise = {f2.rms_over_noise:.3f} "
             f"(predicted {cand.predicted_rms_over_noise:.3f}), AIC = {f2.aic:.1f}, verdict {d2.verdict}"
             + (f" ({d2.effect})" if d2.effect else ""))
    # acceptance: the last stage at or below `far`, else the first stage
    ok = [i for i, s in enumerate(stages) if s.fit.rms_over_noise <= far]
    keep = ok[-1] if ok else 0
    for i, s in enumerate(stages):
        s.accepted = i <= keep
    final = stages[keep]
    last = stages[-1]
    if keep < len(stages) - 1:
        rejected = [s.added for s in stages[keep + 1:]]
        verdict = "unexplained"
        text = (f"library effects {', '.join(rejected)} absorb part of the misfit but leave rms/noise at "
                f"{last.fit.rms_over_noise:.2f} (> {far:g}): not accepted. The remaining misfit of the "
                f"{'base model' if keep == 0 else 'model ' + str(list(final.fit.effects))} is systematic "
                f"(rms/noise {final.fit.rms_over_noise:.2f}); its residual signature per phase is the "
                "lead for a new effect")
    elif stop == "noise":
        verdict, text = "noise", final.diagnosis.explanation
    elif stop == "unexplained":
        verdict, text = "unexplained", final.diagnosis.explanation
    elif stop == "no-improvement":
        verdict = "unexplained"
        text = ("the score test names an effect, but refitting with it does not lower AIC; the "
                "misfit is not explained by the library (rms/noise "
                f"{final.fit.rms_over_noise:.2f})")
    else:
        verdict = final.diagnosis.verdict
        text = f"stopped after {max_stages} added effects; " + final.diagnosis.explanation
    for i, s in enumerate(stages[: keep + 1]):
        if s.ambiguous:
            alt = ", ".join(f"{a['effect']} (AIC {a['delta_aic']:+.1f})" for a in s.ambiguous)
            text += (f". Caution: at stage {i}, {alt} explains the data about as well as {s.added}; "
                     "these data do not separate them (a run that does, e.g. other speeds, strains or "
                     "test kinds, would)")
    note(f"final: {list(final.fit.effects) or 'base'}, rms/noise = {final.fit.rms_over_noise:.3f}, "
         f"verdict {verdict}")
    return Improvement(stages, final, verdict, text, tried, far, time.perf_counter() - t0, messages)
