"""What a run of the measurement loop leaves behind: its trials, stages and the final answer.

    imp = ngcart.loop.improve.improve(experiment, model)
    print(imp.report());  imp.write(out)      # improve.json, final_model.toml, figures, stage<i>/

A :class:`Trial` is one refit after a scored move with its identifiability gate; a
:class:`Stage` is a fitted model with its diagnosis and the trial that made it; an
:class:`Improvement` holds the stages, the verdict (noise / discrepancy / ambiguous /
resolution / incomplete) and its explanation, the refits not taken, and where a discrepancy lives.
"""
from __future__ import annotations

from dataclasses import dataclass, field

#: the default acceptance bound of rms/noise (see ngcart.loop.improve)
FAR = 2.0
#: verdicts of the loop
VERDICTS = ("noise", "discrepancy", "ambiguous", "resolution", "incomplete")


@dataclass(eq=False)
class Trial:
    """One refit after a move: the scored move, the refit (None if it failed), the gate."""

    candidate: object
    fit: object = None
    gate: object = None
    held_out: object = None
    error: str | None = None
    skipped: str | None = None
    provisional: bool = False           # only the held-out check failed while the misfit is systematic

    @property
    def passed(self) -> bool:
        return self.gate is not None and (self.gate.passed or self.provisional)

    def to_dict(self) -> dict:
        c = self.candidate
        out = {"move": c.move.to_dict(), "score_p_value": c.p_value,
               "predicted_rms_over_noise": c.predicted_rms_over_noise}
        if self.fit is not None:
            out.update(rms_over_noise=self.fit.rms_over_noise, aic=self.fit.aic,
                       parameters={n: self.fit.values[n] for n in self.fit.free})
        if self.gate is not None:
            out["gate"] = self.gate.to_dict()
            out["provisional"] = self.provisional
        if self.error:
            out["error"] = self.error
        if self.skipped:
            out["skipped"] = self.skipped
        return out


@dataclass(eq=False)
class Stage:
    fit: object
    diagnosis: object
    trial: Trial | None = None          # the move that made this stage (None: stage 0)
    held_out: object = None             # leave-one-run-out of this stage's fit
    accepted: bool = True
    tried: list = field(default_factory=list)       # the other refits of the step to this stage

    @property
    def move(self):
        return self.trial.candidate.move if self.trial else None

    @property
    def added(self) -> str | None:
        """The effect the move concerns (a move on an effect already in the model names it too)."""
        return self.move.effect if self.move else None

    @property
    def predicted(self) -> float | None:
        return self.trial.candidate.predicted_rms_over_noise if self.trial else None

    @property
    def effects(self) -> list:
        return list(self.fit.effects)

    def to_dict(self) -> dict:
        f = self.fit
        return {"effects": self.effects, "options": f.options,
                "move": self.move.to_dict() if self.move else None, "added": self.added,
                "accepted": self.accepted, "rms_over_noise": f.rms_over_noise,
                "predicted_rms_over_noise": self.predicted,
                "score_p_value": self.trial.candidate.p_value if self.trial else None,
                "gate": self.trial.gate.to_dict() if self.trial else None,
                "held_out": self.held_out.to_dict() if self.held_out is not None else None,
                "chi2": f.chi2, "aic": f.aic, "bic": f.bic, "n_free": len(f.free),
                "parameters": f.parameters_dict(),
                "verdict": self.diagnosis.verdict, "effect": self.diagnosis.effect,
                "candidates": [{"move": c.name, "kind": c.kind, "effect": c.effect,
                                "p_value": c.p_value if c.scored else None,
                                "predicted_rms_over_noise": c.predicted_rms_over_noise,
                                **({"error": c.error} if not c.scored else {})}
                               for c in self.diagnosis.candidates],
                "refits_not_taken": [t.to_dict() for t in self.tried]}


@dataclass(eq=False)
class Improvement:
    stages: list
    final: Stage
    verdict: str
    explanation: str
    tried: list = field(default_factory=list)      # every refit that was not taken (Trial)
    far: float = FAR
    wall_time: float = 0.0
    log: list = field(default_factory=list)
    discrepancy: dict | None = None                # where the misfit lives (verdict "discrepancy")
    competing: list = field(default_factory=list)  # the moves a stage could not tell apart

    @property
    def history(self) -> list:
        return [s.to_dict() for s in self.stages]

    @property
    def moves(self) -> list:
        """The accepted moves, in order."""
        return [s.move for s in self.stages[1:] if s.accepted]

    def to_dict(self) -> dict:
        f = self.final.fit
        return {"history": self.history, "verdict": self.verdict, "explanation": self.explanation,
                "final": {"effects": list(f.effects), "options": f.options,
                          "rms_over_noise": f.rms_over_noise, "aic": f.aic,
                          "held_out_rms_over_noise": (self.final.held_out.rms_over_noise
                                                      if self.final.held_out is not None else None),
                          "parameters": f.parameters_dict()},
                "moves_accepted": [m.to_dict() for m in self.moves],
                "discrepancy": self.discrepancy, "competing_moves": [t.to_dict() for t in self.competing],
                "not_taken": [t.to_dict() for t in self.tried], "acceptance_rms_over_noise": self.far,
                "noise": {"sigma": f.noise, "unit": f.unit, "source": f.noise_source},
                "wall_time_s": self.wall_time, "log": list(self.log),
                **({"resolution": f.bank.resolution} if f.bank is not None and f.bank.resolution
                   else {})}

    def report(self) -> str:
        lines = ["[[Improve]] stage by stage"]
        for i, s in enumerate(self.stages):
            pred = f" (predicted {s.predicted:.2f})" if s.predicted is not None else ""
            held = f"  held-out {s.held_out.describe()}" if s.held_out is not None else ""
            what = f"{s.move.kind}: {s.move.name}" if s.move else "base"
            lines.append(f"    {i}. {what:<52} rms/noise = {s.fit.rms_over_noise:7.3f}{pred}{held}  "
                         f"AIC = {s.fit.aic:10.1f}" + ("" if s.accepted else "  [not accepted]"))
            if s.trial is not None:
                lines.append(f"         gate: {s.trial.gate.summary()}"
                             + ("  [taken provisionally: the misfit was still systematic]"
                                if s.trial.provisional else ""))
        for t in self.tried:
            name = t.candidate.name
            if t.skipped:
                lines.append(f"    not refitted {name}: {t.skipped}")
            elif t.error:
                lines.append(f"    tried {name}: refit failed ({t.error})")
            elif t.gate is not None:
                lines.append(f"    tried {name}: rms/noise {t.fit.rms_over_noise:.3f}, "
                             + ("passed the gate but not chosen" if t.passed else "gate: " + t.gate.summary()))
        lines.append(f"[[Final]] effects {list(self.final.fit.effects) or 'none'}"
                     + (f" {self.final.fit.options}" if self.final.fit.options else "")
                     + f": verdict {self.verdict}")
        lines.append(f"    {self.explanation}")
        lines.append(self.final.fit.report())
        return "\n".join(lines)

    __str__ = report

    def write(self, out, *, figures: bool = True) -> list:
        from ngcart.loop.fitting import write_record
        out = write_record(out, "improve.json", self.to_dict(), "final_model.toml", self.final.fit.spec())
        names = ["improve.json", "final_model.toml"]
        if figures:
            from ngcart.loop.figures import plot_discrepancy, plot_stages
            names += [p.name for p in plot_stages(self, out)]
            if self.verdict == "discrepancy":
                names += [p.name for p in plot_discrepancy(self, out)]
        for i, s in enumerate(self.stages):        # each stage's fit and diagnosis, with figures
            s.fit.write(out / f"stage{i}", figures=figures)
            s.diagnosis.write(out / f"stage{i}", figures=figures)
            names.append(f"stage{i}/")
        return names
