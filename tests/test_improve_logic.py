"""The decisions of ngcart.improve with stand-in fits and diagnoses (no solver): which contenders
are refitted once a refit already leaves only noise.

The stand-ins give each effect a fixed rms/noise after refitting, so AIC = n (rms/noise)^2 + 2 k
is known exactly and the assertions are about the loop's choices, not about numbers.
"""
from dataclasses import dataclass, field

import ngcart.improve as improve_mod

N = 400                      # data points of the stand-in fits


@dataclass(eq=False)
class Cand:
    effect: str
    statistic: float
    parameters: tuple
    nuisance: tuple = ()
    predicted_rms_over_noise: float = 1.0
    p_value: float = 1e-12

    @property
    def null(self):
        return {n: 0.0 for n in self.parameters}

    @property
    def estimate(self):
        return {n: 1.0 for n in self.parameters}

    @property
    def adjusted(self):
        return dict(self.estimate)


@dataclass(eq=False)
class Diag:
    verdict: str
    significant: list = field(default_factory=list)
    effect: str | None = None
    explanation: str = "stand-in diagnosis"


class Fit:
    def __init__(self, world, effects=(), free=("E", "k0"), rms=10.0):
        self.world, self.effects, self.free, self.rms_over_noise = world, tuple(effects), tuple(free), rms
        self.aic = N * rms ** 2 + 2 * len(free)

    def refit(self, add, start, free, alternatives, **kw):
        self.world["refits"].append(add)
        return Fit(self.world, self.effects + (add,), free, self.world["rms"][add])

    def report(self):
        return f"stand-in fit {self.effects}"


def world(monkeypatch, rms, verdicts, candidates):
    """rms: effect -> rms/noise of its refit; verdicts: effect -> diagnosis verdict of that refit."""
    w = {"refits": [], "diagnosed": [], "rms": rms}

    def diagnose(fit, candidates=None, alpha=None):
        w["diagnosed"].append(fit.effects)
        if not fit.effects:
            return Diag("missing-effect", list(cands), cands[0].effect)
        return Diag(verdicts[fit.effects[-1]])
    cands = candidates
    monkeypatch.setattr(improve_mod, "diagnose", diagnose)
    return w, Fit(w)


FIBRILS = Cand("fibrils", 1.63e5, ("K",))
VISCO = Cand("viscoelastic", 1.48e5, ("g1", "g2"), nuisance=("tau1", "tau2"))     # 4 more parameters


def test_a_contender_with_more_parameters_is_not_refitted_once_a_refit_leaves_only_noise(monkeypatch):
    w, base = world(monkeypatch, {"fibrils": 0.95, "viscoelastic": 0.94},
                    {"fibrils": "noise", "viscoelastic": "noise"}, [FIBRILS, VISCO])
    imp = improve_mod.improve(None, fitted=base)
    assert w["refits"] == ["fibrils"]
    assert imp.final.fit.effects == ("fibrils",) and imp.verdict == "noise"
    assert w["diagnosed"].count(("fibrils",)) == 1        # the early diagnosis is the stage's
    assert [t["effect"] for t in imp.tried if "skipped" in t] == ["viscoelastic"]
    assert "not refitted + viscoelastic" in imp.report()


def test_contenders_are_refitted_while_the_misfit_is_above_the_noise(monkeypatch):
    w, base = world(monkeypatch, {"fibrils": 1.6, "viscoelastic": 0.94},
                    {"fibrils": "missing-effect", "viscoelastic": "noise"}, [FIBRILS, VISCO])
    imp = improve_mod.improve(None, fitted=base, max_stages=1)
    assert w["refits"][:2] == ["fibrils", "viscoelastic"]
    assert imp.stages[1].added == "viscoelastic"            # the lower AIC wins


def test_a_contender_with_as_many_parameters_is_still_refitted(monkeypatch):
    """No more parameters: the refit can tie or win at the noise floor (the ambiguity report)."""
    other = Cand("depth_modulus", 1.5e5, ("depth_s",))
    w, base = world(monkeypatch, {"fibrils": 0.95, "depth_modulus": 0.96},
                    {"fibrils": "noise", "depth_modulus": "noise"}, [FIBRILS, other])
    imp = improve_mod.improve(None, fitted=base)
    assert w["refits"] == ["fibrils", "depth_modulus"]
    assert imp.final.fit.effects == ("fibrils",)
    assert [a["effect"] for a in imp.stages[1].ambiguous] == ["depth_modulus"]
