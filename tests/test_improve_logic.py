"""The decisions of ngcart.loop.improve with stand-in fits, diagnoses and gates (no solver): which moves
are refitted, which is taken, when a stage is ambiguous, and how the loop ends.

The stand-ins give each move a fixed rms/noise after its refit (so AIC = n (rms/noise)^2 + 2 k is
known exactly) and a fixed gate outcome; the assertions are about the loop's choices.
"""
import math
from dataclasses import dataclass, field

import pytest

import ngcart.loop.improve as improve_mod

pytestmark = pytest.mark.unit

N = 400                      # data points of the stand-in fits


@dataclass(frozen=True, eq=False)
class Move:
    effect: str
    kind: str = "add"
    n_new: int = 1

    @property
    def name(self):
        return f"{self.kind} {self.effect}"

    def to_dict(self):
        return {"kind": self.kind, "effect": self.effect, "name": self.name}


@dataclass(eq=False)
class Cand:
    move: Move
    statistic: float
    p_value: float = 1e-12
    predicted_rms_over_noise: float = 1.0
    scored: bool = True
    error: str | None = None

    @property
    def effect(self):
        return self.move.effect

    @property
    def kind(self):
        return self.move.kind

    @property
    def name(self):
        return self.move.name


@dataclass
class Gate:
    passed: bool
    reasons: list = field(default_factory=list)
    held_out_only: bool = False

    def summary(self):
        return "passed" if self.passed else "; ".join(self.reasons)

    def to_dict(self):
        return {"passed": self.passed, "reasons": self.reasons}


WHERE = {"systematic": True, "runs": [{"name": "r1", "rms_over_noise": 3.0, "whiteness": {"systematic": True},
                                        "phases": {"early relaxation": {"rms_over_noise": 4.0,
                                                                        "mean_over_noise": 1.0}}}]}


@dataclass(eq=False)
class Diag:
    verdict: str
    significant: list = field(default_factory=list)
    systematic: bool = False
    threshold: float = 0.01
    explanation: str = "stand-in diagnosis"
    mesh: object = None
    log: list = field(default_factory=list)

    @property
    def candidates(self):
        return self.significant

    @property
    def best(self):
        return self.significant[0] if self.significant else None

    @property
    def effect(self):
        return self.best.effect if self.verdict in ("missing-effect", "wrong-form") else None

    @property
    def where(self):
        return dict(WHERE, systematic=self.systematic)


class Fit:
    experiment = type("Experiment", (), {"runs": ("run 1", "run 2")})()

    def __init__(self, effects=(), free=("E", "k0"), rms=10.0):
        self.effects, self.free, self.rms_over_noise = tuple(effects), tuple(free), rms
        self.chi2 = N * rms ** 2
        self.aic = self.bic = self.chi2 + 2 * len(free)
        self.options, self.bank = {}, None
        self.values = {n: 1.0 for n in self.free}
        self.noise, self.unit, self.noise_source = 0.005, "N", "stand-in"
        self.params = {}                 # the catalog: no scanned nuisance, so no restart

    def parameters_dict(self):
        return dict(self.values)

    def report(self):
        return f"stand-in fit {self.effects}"


@dataclass
class HeldOut:
    rms_over_noise: float
    chi2: float = 0.0
    bound: bool = False

    def to_dict(self):
        return {"rms_over_noise": self.rms_over_noise}

    def describe(self):
        return (">= " if self.bound else "") + f"{self.rms_over_noise:.3f}"


def world(monkeypatch, outcomes, first, held=None, first_verdict="missing-effect", bound=None):
    """outcomes: effect -> (rms/noise after its refit, gate passes?, verdict of the refit's diagnosis);
    first: the base diagnosis' significant candidates in rank order; held: effects (or "base") ->
    held-out rms/noise (then the gate's held-out check is simulated: it fails when the held-out
    error does not fall); bound: the same for the held-out lower bound (none by default)."""
    w = {"refits": [], "diagnosed": []}

    def diagnose(fit, candidates=None, alpha=None, refine=None):
        w["diagnosed"].append(fit.effects)
        w["refine"] = refine
        if not fit.effects:
            return Diag(first_verdict, list(first), systematic=True)
        verdict = outcomes[fit.effects[-1]][2]
        return Diag(verdict, systematic=verdict == "discrepancy")

    def refit(cur, cand, fit_kw, hopeless=None):
        w["refits"].append(cand.effect)
        w.setdefault("hopeless", []).append(hopeless)
        rms = outcomes[cand.effect][0]
        return improve_mod.Trial(cand, Fit(cur.effects + (cand.effect,), cur.free + ("x",) * cand.move.n_new, rms))

    def gate(before, after, cand, held_before=None, held_after=None, **kw):
        ok = outcomes[cand.effect][1]
        reasons = [] if ok else [f"{cand.effect} stand-in parameter not identifiable"]
        if ok and held_before is not None and not held_after.rms_over_noise < held_before.rms_over_noise:
            return Gate(False, ["held-out error does not fall"], held_out_only=True)
        return Gate(ok, reasons)

    def held_out(fit, **stop):
        w.setdefault("held_out", []).append(fit.effects)
        return HeldOut(held[fit.effects[-1] if fit.effects else "base"]) if held else None

    def held_out_bound(fit):
        key = fit.effects[-1] if fit.effects else "base"
        return HeldOut(bound[key], bound=True) if bound and key in bound else None

    monkeypatch.setattr(improve_mod, "leave_one_run_out", held_out)
    monkeypatch.setattr(improve_mod, "held_out_bound", held_out_bound)
    monkeypatch.setattr(improve_mod, "where", lambda fit, alpha=None: {"systematic": fit.rms_over_noise > 1.5})
    monkeypatch.setattr(improve_mod, "diagnose", diagnose)
    monkeypatch.setattr(improve_mod, "_refit", refit)
    monkeypatch.setattr(improve_mod, "gate_check", gate)
    monkeypatch.setattr(improve_mod, "free_after", lambda fit, move: fit.free + ("x",) * move.n_new)
    return w, Fit()


def run(base, **kw):
    return improve_mod.improve(None, fitted=base, cross_validate=False, **kw)


FIBRILS = Cand(Move("fibrils"), 1.63e5)
VISCO = Cand(Move("viscoelastic", n_new=2), 1.48e5)      # one more free parameter than fibrils
DEPTH = Cand(Move("depth_modulus"), 1.5e5)


def test_a_contender_with_more_parameters_is_not_refitted_once_a_refit_leaves_only_noise(monkeypatch):
    w, base = world(monkeypatch, {"fibrils": (0.95, True, "noise"), "viscoelastic": (0.94, True, "noise")},
                    [FIBRILS, VISCO])
    imp = run(base)
    assert w["refits"] == ["fibrils"]
    assert imp.final.fit.effects == ("fibrils",) and imp.verdict == "noise"
    assert w["diagnosed"].count(("fibrils",)) == 1        # the early diagnosis is the stage's
    assert [t.candidate.effect for t in imp.tried if t.skipped] == ["viscoelastic"]
    assert "not refitted add viscoelastic" in imp.report()


def test_a_move_that_fails_the_gate_is_not_taken_and_the_next_one_is(monkeypatch):
    w, base = world(monkeypatch, {"viscoelastic": (0.93, False, "noise"), "fibrils": (0.95, True, "noise")},
                    [Cand(Move("viscoelastic"), 2e5), Cand(Move("fibrils"), 1e3)])
    imp = run(base)
    assert w["refits"] == ["viscoelastic", "fibrils"]
    assert [s.added for s in imp.stages[1:]] == ["fibrils"] and imp.verdict == "noise"
    failed = [t for t in imp.tried if t.candidate.effect == "viscoelastic"]
    assert failed and not failed[0].passed and "not identifiable" in imp.report()


def test_two_passing_moves_of_different_effects_that_the_data_cannot_separate_are_ambiguous(monkeypatch):
    """Same number of parameters and AIC within 10: neither is added; both are named."""
    w, base = world(monkeypatch, {"fibrils": (0.95, True, "noise"), "depth_modulus": (0.96, True, "noise")},
                    [FIBRILS, DEPTH])
    imp = run(base)
    assert w["refits"] == ["fibrils", "depth_modulus"]
    assert imp.verdict == "ambiguous" and len(imp.stages) == 1
    assert {t.candidate.effect for t in imp.competing} == {"fibrils", "depth_modulus"}
    assert "fibrils" in imp.explanation and "depth_modulus" in imp.explanation
    assert [c["move"]["effect"] for c in imp.to_dict()["competing_moves"]] == ["fibrils", "depth_modulus"]


def test_two_forms_of_one_effect_are_not_ambiguous_the_lower_aic_wins(monkeypatch):
    legendre = Cand(Move("depth_modulus", kind="add-legendre"), 1.6e5)
    w, base = world(monkeypatch, {"depth_modulus": (0.95, True, "noise")}, [legendre, DEPTH])
    imp = run(base)
    assert imp.verdict == "noise" and imp.stages[1].added == "depth_modulus"


def test_no_move_passes_and_the_misfit_stays_systematic_ends_in_discrepancy(monkeypatch):
    w, base = world(monkeypatch, {"viscoelastic": (1.8, False, "discrepancy"), "fibrils": (2.5, False, "x")},
                    [Cand(Move("viscoelastic"), 2e5), Cand(Move("fibrils"), 1.5e5)])
    base.rms_over_noise = 3.0
    imp = run(base)
    assert imp.verdict == "discrepancy" and len(imp.stages) == 1
    assert "none passes the identifiability gate" in imp.explanation
    assert "viscoelastic stand-in parameter not identifiable" in imp.explanation
    d = imp.to_dict()["discrepancy"]
    assert d["phases"][0]["phase"] == "early relaxation" and "viscoelastic" in d["neighbourhood"]


def test_an_accepted_move_that_leaves_the_misfit_far_above_the_noise_is_not_kept(monkeypatch):
    w, base = world(monkeypatch, {"fibrils": (3.5, True, "discrepancy")}, [FIBRILS])
    imp = run(base, max_stages=1)
    assert imp.verdict == "discrepancy" and not imp.stages[1].accepted and imp.final is imp.stages[0]


def test_a_right_move_that_does_not_predict_yet_is_kept_when_the_next_move_makes_it_predict(monkeypatch):
    """Two effects missing: the first one's refit does not predict the held-out run (its parameter
    stands in for the missing one) but leaves a systematic misfit: taken provisionally, and kept
    because the model after the second move predicts better than the base."""
    perm, depth = Cand(Move("strain_permeability"), 1e5), Cand(Move("depth_modulus"), 1e3)

    def second(fit, candidates=None, alpha=None):
        return Diag("missing-effect", [depth], systematic=True) if fit.effects == ("strain_permeability",) \
            else Diag("noise")
    w, base = world(monkeypatch, {"strain_permeability": (2.9, True, "x"), "depth_modulus": (0.9, True, "noise")},
                    [perm], held={"base": 14.0, "strain_permeability": 34.0, "depth_modulus": 0.9})
    first_dx = improve_mod.diagnose
    monkeypatch.setattr(improve_mod, "diagnose", lambda fit, **kw: first_dx(fit) if not fit.effects else second(fit))
    imp = improve_mod.improve(None, fitted=base)
    assert [s.added for s in imp.stages[1:]] == ["strain_permeability", "depth_modulus"]
    assert imp.stages[1].trial.provisional and not imp.stages[2].trial.provisional
    assert all(s.accepted for s in imp.stages) and imp.verdict == "noise"
    assert "taken provisionally" in imp.report()


def test_a_provisional_move_that_never_comes_to_predict_is_dropped(monkeypatch):
    w, base = world(monkeypatch, {"strain_permeability": (1.8, True, "discrepancy")},
                    [Cand(Move("strain_permeability"), 1e5)], held={"base": 14.0, "strain_permeability": 34.0})
    imp = improve_mod.improve(None, fitted=base)
    assert imp.stages[1].trial.provisional and not imp.stages[1].accepted
    assert imp.verdict == "discrepancy" and "does not predict the held-out runs" in imp.explanation


def test_a_tie_that_leaves_a_systematic_misfit_is_resolved_one_move_ahead(monkeypatch):
    """depth_modulus and viscoelastic tie at rms/noise 1.2 (systematic); after depth_modulus a
    raise of its order reaches the noise, after viscoelastic nothing passes: the depth branch is
    taken, both of its moves."""
    depth, visco = Cand(Move("depth_modulus"), 1e3), Cand(Move("viscoelastic"), 9e2)
    order = Cand(Move("depth_modulus", kind="raise-order"), 50.0)
    outcomes = {"depth_modulus": (1.8, True, "x"), "viscoelastic": (1.8, True, "x")}
    w, base = world(monkeypatch, outcomes, [depth, visco])
    first_dx = improve_mod.diagnose

    def dx(fit, **kw):
        if not fit.effects:
            return first_dx(fit)
        if fit.effects == ("depth_modulus",):
            return Diag("wrong-form", [order], systematic=True)
        if fit.effects == ("viscoelastic",):
            return Diag("discrepancy", [], systematic=True)
        return Diag("noise")

    def refit(cur, cand, fit_kw, hopeless=None):
        w["refits"].append((cur.effects, cand.effect))
        rms = 0.95 if cand.kind == "raise-order" else (1.80 if cand.effect == "depth_modulus" else 1.81)
        return improve_mod.Trial(cand, Fit(cur.effects + (cand.effect,), cur.free + ("x",), rms))
    monkeypatch.setattr(improve_mod, "diagnose", dx)
    monkeypatch.setattr(improve_mod, "_refit", refit)
    imp = run(base)
    assert [s.move.kind for s in imp.stages[1:]] == ["add", "raise-order"]
    assert imp.stages[1].added == "depth_modulus" and imp.verdict == "noise"


def test_a_relaxation_time_in_a_local_basin_is_restarted_before_another_effect_is_added(monkeypatch):
    """The refit after viscoelastic ends at tau1 = 7.5 s with a misfit that depth_modulus would
    absorb; refitted from the scan values not within RESTART_RATIO (1, 3, 30, 100, 300 s) the
    same structure reaches a basin 60 in chi^2 lower that leaves only noise: the loop takes that
    stage and adds nothing else."""
    w, base = world(monkeypatch, {"viscoelastic": (1.08, True, "missing-effect"),
                                  "depth_modulus": (0.95, True, "noise")}, [VISCO])
    Scan = type("Param", (), {"scan": (1.0, 3.0, 10.0, 30.0, 100.0, 300.0)})
    starts = []

    class Basin(Fit):
        def refit_spec(self, spec, **kw):
            starts.append(spec.parameters["tau1"])
            good = spec.parameters["tau1"] == 30.0
            f = Basin(self.effects, self.free, math.sqrt((self.chi2 - 60.0) / N) if good else 1.08)
            f.values["tau1"] = 30.0 if good else 7.5
            f.basin = "good" if good else "local"
            return f

        def spec(self):
            return type("Spec", (), {"parameters": dict(self.values)})()

    refit = improve_mod._refit

    def visco_refit(cur, cand, fit_kw, hopeless=None):
        t = refit(cur, cand, fit_kw)
        f = Basin(t.fit.effects, t.fit.free + ("tau1",), t.fit.rms_over_noise)
        f.values["tau1"], f.params, f.basin = 7.5, {"tau1": Scan()}, "local"
        return improve_mod.Trial(cand, f)

    diag = improve_mod.diagnose

    def diagnose(fit, candidates=None, alpha=None, refine=None):
        if getattr(fit, "basin", None) == "good":
            return Diag("noise")
        d = diag(fit, candidates, alpha)
        return Diag("missing-effect", [DEPTH], systematic=True) if fit.effects else d

    monkeypatch.setattr(improve_mod, "_refit", visco_refit)
    monkeypatch.setattr(improve_mod, "diagnose", diagnose)
    imp = run(base)
    assert sorted(starts) == [1.0, 3.0, 30.0, 100.0, 300.0]   # 10 s is within 2.5x of 7.5 s
    assert [s.added for s in imp.stages[1:]] == ["viscoelastic"] and imp.verdict == "noise"
    assert imp.final.fit.values["tau1"] == 30.0
    assert w["refits"] == ["viscoelastic"]                  # depth_modulus was never refitted


def test_a_noise_verdict_that_does_not_predict_across_runs_carries_a_caveat():
    """held_out_caveat: none while the held-out rms/noise is at most HELD_OUT_CAVEAT (1.5); above
    it the worst run and both figures are named (the combined out-of-family cases end at noise in
    sample but 2.7-2.9 held out: docs/hidden_effects.md)."""
    from ngcart.loop.crossval import HeldOut

    def held(*rms):
        return HeldOut([{"name": f"run {i}", "n_points": 100, "chi2": 100 * r * r, "rms_over_noise": r}
                        for i, r in enumerate(rms)])
    assert improve_mod.held_out_caveat(None) is None
    assert improve_mod.held_out_caveat(held(0.95, 1.1)) is None
    assert improve_mod.held_out_caveat(held(1.2, 1.7)) is None          # pooled 1.48 <= 1.5
    text = improve_mod.held_out_caveat(held(1.0, 3.5))
    assert text is not None and "run 1: 3.50" in text and "2.57" in text


def test_a_move_the_mesh_error_rivals_stops_the_loop_without_a_refit(monkeypatch):
    """The base diagnosis says "resolution" (ngcart.loop.meshcheck: the mesh's own error could
    explain the best move): nothing is refitted, the loop ends with that verdict and its text;
    refine=False reaches diagnose as False (the check switched off)."""
    w, base = world(monkeypatch, {"fibrils": (0.95, True, "noise")}, [FIBRILS],
                    first_verdict="resolution")
    imp = run(base)
    assert w["refits"] == [] and len(imp.stages) == 1
    assert imp.verdict == "resolution" and imp.explanation == "stand-in diagnosis"
    assert imp.verdict in improve_mod.VERDICTS
    assert w["refine"] is not False
    run(base, refine=False)
    assert w["refine"] is False


def test_a_contender_far_above_the_best_passing_move_on_aic_gets_no_held_out_fits(monkeypatch):
    """depth_modulus passes in sample but its AIC is far (> AMBIGUOUS_AIC) above fibrils': it can
    neither win nor tie, so its leave-one-run-out fits are not run, and the report says why; its
    refit was told the chi^2 above which it cannot tie (the coarse level's screen)."""
    w, base = world(monkeypatch, {"fibrils": (0.95, True, "x"), "depth_modulus": (3.0, True, "noise")},
                    [FIBRILS, DEPTH], held={"base": 14.0, "fibrils": 0.96, "depth_modulus": 2.0})
    monkeypatch.setattr(improve_mod, "diagnose", lambda fit, **kw: Diag("missing-effect", [FIBRILS, DEPTH],
                                                                        systematic=True)
                        if not fit.effects else Diag("noise"))
    imp = improve_mod.improve(None, fitted=base)
    assert w["refits"] == ["fibrils", "depth_modulus"]
    fib_aic = N * 0.95 ** 2 + 2 * 3
    assert w["hopeless"] == [None, pytest.approx(fib_aic + improve_mod.AMBIGUOUS_AIC - 2 * 3)]
    assert ("depth_modulus",) not in w["held_out"] and ("fibrils",) in w["held_out"]
    depth = next(t for t in imp.tried if t.candidate.effect == "depth_modulus")
    assert depth.held_out is None and "can neither win nor tie" in depth.gate.held_out_skipped
    assert imp.verdict == "noise" and imp.final.fit.effects == ("fibrils",)


def test_a_refit_screened_on_the_coarse_level_is_a_skipped_trial(monkeypatch):
    """_refit: when every start's refit is screened (multilevel.Screened), the trial is skipped
    with the screen's reason; a start that is not screened is refitted as usual."""
    from types import SimpleNamespace
    from ngcart.loop.multilevel import Screened
    coarse = SimpleNamespace(rms_over_noise=7.8, chi2=29000.0)
    cand = SimpleNamespace(move=SimpleNamespace(effects=("depth_modulus",), options={}), alternatives=[],
                           statistic=1.0, start_values=lambda: [{"E": 0.5}])
    cur = SimpleNamespace(kinematics="small")
    calls = []

    def screened(fit, spec, alternatives, hopeless):
        calls.append(hopeless)
        raise Screened(coarse, 17000.0, hopeless, 20.0)
    monkeypatch.setattr(improve_mod, "free_after", lambda fit, move: ("E", "k0", "c1"))
    t = improve_mod._refit(cur, cand, screened, 412.0)
    assert calls == [412.0] and t.fit is None and t.error is None
    assert "screened on the coarse level" in t.skipped and "17000.0" in t.skipped
    ok = improve_mod._refit(cur, cand, lambda fit, spec, alts, hopeless: SimpleNamespace(chi2=1.0), 412.0)
    assert ok.fit.chi2 == 1.0 and ok.skipped is None


@pytest.mark.parametrize("bound, fitted", [(12.0, False), (0.5, True)])
def test_the_held_out_fits_of_the_model_before_a_move_are_skipped_when_a_bound_decides(monkeypatch, bound,
                                                                                      fitted):
    """The gate needs the base model's held-out misfit only to see that the move's (0.96) is lower:
    with a lower bound of 12 (crossval.held_out_bound) the base's held-out fits are not run, the
    gate compares against the bound and the report keeps it as a bound; with a bound of 0.5 it
    does not decide, and the base's held-out fits are run (14.0)."""
    w, base = world(monkeypatch, {"fibrils": (0.95, True, "noise")}, [FIBRILS],
                    held={"base": 14.0, "fibrils": 0.96}, bound={"base": bound})
    imp = improve_mod.improve(None, fitted=base)
    assert imp.verdict == "noise" and imp.final.fit.effects == ("fibrils",)
    assert (() in w["held_out"]) is fitted and ("fibrils",) in w["held_out"]
    before = imp.stages[0].held_out
    assert before.bound is not fitted and before.rms_over_noise == (14.0 if fitted else bound)
    assert imp.final.held_out.rms_over_noise == 0.96 and not imp.final.held_out.bound
