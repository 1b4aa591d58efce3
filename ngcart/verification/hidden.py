"""Data with hidden effects: the cases that prove the loop (used by the tests and the study).

Each :class:`HiddenCase` is a small experiment (coarse mesh, short histories), a true model, the
base model a user would start from, and the noise.  :func:`run_case` synthesises the data, runs
:func:`ngcart.loop.improve.improve` from the base model with the built-in effect library as
candidates and returns what the tests assert and the study tabulates: the rank and p-value of
the hidden effect in the first diagnosis, rms/noise before and after (in sample and held out),
the moves accepted, and the recovery of the true parameters in units of their standard errors.

Two families of cases:
  CASES           *in family*: the truth is ngcart's own model with an effect in the library's
                  form, synthesised on the fits' mesh (:func:`problems` says what must hold);
  OUT_OF_FAMILY   the tissue's law has *another form* than any the loop can fit, made by a
                  generator outside ngcart's finite elements (:class:`ReferenceTruth`: the
                  independent method-of-lines solver of :mod:`ngcart.verification.reference1d`) or by ngcart
                  with an effect the loop does not know (:func:`honesty_problems` says what must
                  hold: the right effect first, nothing spurious, and either noise or an honest
                  discrepancy near the right effect), also two such laws at once;
  COLOURED_CONTROLS base-model data with noise that is not white (AR(1), a baseline drift):
                  :func:`false_positives` with verdicts ("noise", "discrepancy").
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from ngcart.experiment.files import Experiment, Run, Specimen, Test
from ngcart.experiment.protocol import from_program
from ngcart.fem.setups import MeshOptions
from ngcart.verification.truths import (
    ReferenceTruth,
    exponential_gradient,
    exponential_toe_fibrils,
    holmes_mow,
    two_layers,
)


def experiment(kind: str, ramps, *, strain: float = 0.05, hold: float = 150.0, thickness: float = 1.0,
               width: float = 3.0, strains=None, unload: bool = False) -> Experiment:
    """Ramp-hold runs (ramp times ``ramps`` in s) to ``strain`` of the thickness (or per-run
    ``strains``); ``unload``: then back to zero at the same speed and hold again."""
    strains = strains or [strain] * len(ramps)

    def program(r, e):
        up = [{"ramp": f"{e * thickness} mm", "over": f"{r} s"}, {"hold": f"{hold} s"}]
        return up + ([{"ramp": "0 mm", "over": f"{r} s"}, {"hold": f"{hold} s"}] if unload else [])
    runs = tuple(Run(f"ramp {r:g} s to {100 * e:g} %" + (" and back" if unload else ""),
                     from_program(program(r, e), "displacement")) for r, e in zip(ramps, strains))
    return Experiment(f"{kind} (hidden-effect case)", Specimen("axisymmetric", thickness, width),
                      Test(kind, "displacement"), runs)


@dataclass
class HiddenCase:
    name: str
    experiment: Experiment
    truth_effects: tuple
    truth: dict                       # parameter values of the true model (others: defaults)
    start: dict                       # base-model start values
    free: tuple = ("E", "k0")
    noise: float = 0.005              # N (the marginal std, also with coloured noise)
    seed: int = 1
    kinematics: str = "small"
    options: MeshOptions = field(default_factory=lambda: MeshOptions(order=1, layers=6))
    rtol: float = 1e-3                # time tolerance of the fits
    data_rtol: float = 1e-5           # time tolerance of the synthetic data
    hidden: tuple = ()                # the effects the loop must add (default: truth_effects)
    jit: bool = False                 # machine-code integrands for the fits (pays off for slow cases)
    generator: object = None          # ReferenceTruth, or a callable returning the truth Biphasic
    allow_discrepancy: bool = False   # out of family: "discrepancy"/"ambiguous" near the right effect is honest
    description: str = ""             # the truth in words (tables)
    correlation: float = 0.0          # AR(1) correlation of the noise between samples (synth.noise_samples)
    drift: float = 0.0                # linear baseline drift of the force over each run (N at its end)
    coarse: MeshOptions | None = None  # a coarser level: the loop's fits start there (improve(coarse=))
    coarse_rtol: float = 3e-3         # ... and its time tolerance

    @property
    def expected(self) -> tuple:
        return self.hidden or self.truth_effects


CONFINED = experiment("confined-compression", (5.0, 50.0))
UNCONFINED = experiment("unconfined-compression", (2.0, 20.0), hold=60.0)
#: loading and unloading: tension-only fibrils go slack when the plug is unloaded faster than the
#: fluid can flow back (lateral contraction); that asymmetry is their fingerprint.  Without the
#: unloading, intrinsic viscoelasticity mimics fibrils closely (see EXTRA_CASES).
UNCONFINED_UNLOAD = experiment("unconfined-compression", (2.0, 20.0), hold=60.0, unload=True)

CASES = {c.name: c for c in (
    HiddenCase("strain_permeability (confined)", CONFINED, ("strain_permeability",),
               dict(E=0.5, k0=0.02, M=3.0), dict(E=0.4, k0=0.03)),
    HiddenCase("depth_modulus (confined)", CONFINED, ("depth_modulus",),
               dict(E=0.5, k0=0.02, depth_s=0.5), dict(E=0.4, k0=0.03)),
    HiddenCase("viscoelastic (confined)", CONFINED, ("viscoelastic",),
               dict(E=0.5, k0=0.02, g1=1.0, tau1=10.0), dict(E=0.4, k0=0.03)),
    HiddenCase("fibrils (unconfined, load and unload)", UNCONFINED_UNLOAD, ("fibrils",),
               dict(E=0.5, k0=0.02, K=1.0), dict(E=0.4, k0=0.03), noise=0.002,
               options=MeshOptions(order=1, maxh=0.5)),
    HiddenCase("strain_permeability + depth_modulus (confined)", CONFINED,
               ("strain_permeability", "depth_modulus"),
               dict(E=0.5, k0=0.02, M=3.0, depth_s=0.5), dict(E=0.4, k0=0.03)),
)}


def two_baths(ramps=(5.0, 50.0), baths=(0.15, 1.0), *, strain: float = 0.05, hold: float = 150.0,
              thickness: float = 1.0, width: float = 3.0) -> Experiment:
    """Confined ramp-hold runs, each in every bath (mol/L): the same specimen tested in saline
    and in a hypertonic bath, where the Donnan pressure of its fixed charges differs."""
    base = experiment("confined-compression", ramps, strain=strain, hold=hold, thickness=thickness,
                      width=width)
    runs = tuple(Run(f"{r.name}, bath {c:g} M", r.history, conditions={"bath_concentration": c})
                 for c in baths for r in base.runs)
    test = Test("confined-compression", "displacement", {"bath_concentration": baths[0]})
    return Experiment("confined compression in two baths (hidden-effect case)", base.specimen,
                      test, runs)


#: swelling hidden: confined compression in saline and in 1 M NaCl (each run starts with the
#: free-swelling pre-step in its bath); the fixed charge c_F0 = 0.1 mEq/mL
OSMOTIC_CASE = HiddenCase("osmotic (confined, two baths)", two_baths(), ("osmotic",),
                          dict(E=0.5, k0=0.02, cF0=0.1), dict(E=0.4, k0=0.03))


#: study-only cases: harder ones that show the limits (not required to pass)
EXTRA_CASES = {c.name: c for c in (
    # loading only: intrinsic viscoelasticity (two branches) mimics the fibrils, the linearised
    # score test ranks the two about equal, the refits decide (by AIC)
    HiddenCase("fibrils (unconfined, loading only)", UNCONFINED, ("fibrils",),
               dict(E=0.5, k0=0.02, K=1.0), dict(E=0.4, k0=0.03), noise=0.002,
               options=MeshOptions(order=1, maxh=0.5)),
)}


def indentation_experiment(ramps=(2.0, 5.0, 10.0), *, depth: float = 0.15, hold: float = 60.0,
                           unload: bool = False) -> Experiment:
    """The paper's indentation: a 1.5 mm x 10 mm plane-strain strip, a 5 mm radius cylinder pressed
    to 10 % of the thickness at 5, 2 and 1 %/s (ramps of 2, 5, 10 s), then held; ``unload``:
    then withdrawn to half the depth at the same speed and held again."""
    def program(r):
        down = [{"ramp": f"{depth} mm", "over": f"{r} s"}, {"hold": f"{hold} s"}]
        up = [{"ramp": f"{depth / 2} mm", "over": f"{r / 2} s"}, {"hold": f"{hold} s"}]
        return down + (up if unload else [])
    runs = tuple(Run(f"indent {r:g} s" + (" and withdraw" if unload else ""),
                     from_program(program(r), "displacement")) for r in ramps)
    return Experiment("indentation (hidden-effect case)",
                      Specimen("plane-strain", 1.5, 10.0, {"indenter_radius": 5.0}),
                      Test("indentation", "displacement"), runs)


def indentation_available() -> bool:
    from ngcart.fem import setups
    return "indentation" in getattr(setups, "KINDS", ())


#: indentation at three speeds (the paper's fitting test), holds of 30 s, coarse mesh (h 0.25 mm
#: under the indenter; data and fits share it).  Small strain keeps the volumetric compaction of
#: a 10 % indentation to a few per cent, so the compaction effect needs M = 10 to show above the
#: noise (with M = 3 the base model already fits to rms/noise 0.92); the fibrils have the
#: paper's spring stiffness.  Ramp-hold alone does not single the fibrils out (measured: the
#: first diagnosis ranks viscoelastic first, as in unconfined loading without unloading), so the
#: fibril case also withdraws the indenter to half depth, where the tension-only fibrils go slack.
#: Its data are made at rtol 1e-4 (the fibril runs reject a fifth of their steps; with data at
#: 1e-5 the case had not finished its first stage after 2 h): the data's time error is still
#: 10x below the fits' (rtol 1e-3).  Its fits use machine-code integrands (a refit with fibrils
#: took 45 min interpreted; the compiler costs about 40 s per model structure).  Its loop walks
#: on a coarse level (improve(coarse=): h 0.5 mm, rtol 3e-3); end to end it gives the answer of
#: the loop without it, and the loop's replays and difference quotients follow the contact
#: history of their base runs (docs/speed.md, "The fibril indentation case").
INDENTATION = indentation_experiment(hold=30.0)
INDENTATION_WITHDRAW = indentation_experiment(hold=30.0, unload=True)
INDENTATION_CASES = {c.name: c for c in (
    HiddenCase("fibrils (indentation, 3 speeds)", INDENTATION_WITHDRAW, ("fibrils",),
               dict(E=0.5, k0=0.02, K=3.5), dict(E=0.4, k0=0.03), noise=0.002,
               options=MeshOptions(order=1, maxh=0.25), data_rtol=1e-4, jit=True,
               coarse=MeshOptions(order=1, maxh=0.5), coarse_rtol=3e-3),
    HiddenCase("strain_permeability (indentation, 3 speeds)", INDENTATION,
               ("strain_permeability",), dict(E=0.5, k0=0.02, M=10.0), dict(E=0.4, k0=0.03),
               noise=0.002, options=MeshOptions(order=1, maxh=0.25)),
)}
if indentation_available():
    CASES.update(INDENTATION_CASES)


def builtin_effects() -> tuple:
    """The effects shipped with ngcart (plugins a session registered are not part of the proofs)."""
    from ngcart.physics.effects import REGISTRY
    return tuple(sorted(n for n, c in REGISTRY.items() if c.__module__.startswith("ngcart.physics.effects.")))


def synthetic(case: HiddenCase, *, seed: int | None = None, truth_model=None):
    """The case's synthetic experiment (``truth_model``: a Biphasic to use instead of the truth;
    a case with a ReferenceTruth generator is solved by ngcart.verification.reference1d)."""
    from ngcart.loop.synth import synthesize
    from ngcart.physics.model import Biphasic
    seed = case.seed if seed is None else seed
    if isinstance(case.generator, ReferenceTruth) and truth_model is None:
        return case.generator.data(case.experiment, noise=case.noise, seed=seed,
                                   correlation=case.correlation, drift=case.drift)
    if truth_model is None and callable(case.generator):
        truth_model = case.generator()
    model = truth_model or Biphasic(case.kinematics, case.truth_effects, **case.truth)
    return synthesize(case.experiment, model, noise=case.noise, seed=seed, options=case.options,
                      rtol=case.data_rtol, correlation=case.correlation, drift=case.drift)


def base_spec(case: HiddenCase):
    from ngcart.physics.model import catalog
    from ngcart.physics.modelfile import ModelSpec
    values = {n: p.default for n, p in catalog(()).items()}
    values.update(case.start)
    return ModelSpec(case.kinematics, (), values, tuple(case.free))


def effect_ranks(diagnosis) -> dict:
    """effect -> (rank among the effects, p-value) by each effect's best move in ``diagnosis``."""
    out = {}
    for c in diagnosis.candidates:                      # in rank order
        if c.effect not in out:
            out[c.effect] = (len(out) + 1, c.p_value)
    return out


def run_case(case: HiddenCase, *, seed: int | None = None, log=None, executor=None) -> dict:
    """Synthesise, run the loop, and summarise (see the module doc); ``executor``
    (:mod:`ngcart.loop.executor`): the runs of every forward model are solved as its tasks."""
    from ngcart.loop.improve import improve
    from ngcart.loop.sensitivity import ForwardBank
    data = synthetic(case, seed=seed)
    t0 = time.perf_counter()
    bank = ForwardBank(data, case.options, rtol=case.rtol, jit=case.jit, executor=executor)
    coarse = (ForwardBank(data, case.coarse, rtol=case.coarse_rtol, jit=case.jit, executor=executor)
              if case.coarse is not None else None)
    imp = improve(data, base_spec(case), bank=bank, candidates=builtin_effects(), log=log, coarse=coarse)
    wall = time.perf_counter() - t0
    first = imp.stages[0].diagnosis
    ranks = effect_ranks(first)
    final = imp.final.fit
    recovery = {}
    for n, v in case.truth.items():
        if n in final.values and n in final.free:
            se = final.stderr.get(n)
            recovery[n] = {"true": v, "fitted": final.values[n], "stderr": se,
                           "z": (final.values[n] - v) / se if se else math.inf}
    accepted = [s for s in imp.stages[1:] if s.accepted]
    touched = list(dict.fromkeys(s.move.effect for s in accepted))
    weakest = min((abs(d["z"]) for s in accepted for d in s.trial.gate.parameters.values()
                   if d["z"] is not None), default=None)
    held = [s.held_out.rms_over_noise if s.held_out is not None else None
            for s in (imp.stages[0], imp.final)]
    return {"case": case.name, "improvement": imp, "ranks": ranks,
            "rank": {e: ranks.get(e, (None, None))[0] for e in case.expected},
            "p_value": {e: ranks.get(e, (None, None))[1] for e in case.expected},
            "log10_p": {c.effect: c.log10_p for c in first.candidates if c.effect in case.expected},
            "first_move": first.best.name if first.best else None,
            "before": imp.stages[0].fit.rms_over_noise, "after": final.rms_over_noise,
            "held_out_before": held[0], "held_out_after": held[1],
            "held_out_before_is_bound": imp.stages[0].held_out is not None and imp.stages[0].held_out.bound,
            "added": touched, "moves": [(s.move.kind, s.move.name) for s in accepted],
            "weakest_z": weakest, "verdict": imp.verdict,
            "neighbourhood": (imp.discrepancy or {}).get("neighbourhood", []),
            "recovery": recovery, "wall_time": wall}


CONTROL = HiddenCase("base model", CONFINED, (), dict(E=0.5, k0=0.02), dict(E=0.4, k0=0.03))


#: base-model data with noise that is not white (the marginal std is still 5 mN): AR(1) between
#: consecutive samples (a load cell's filtered noise), and a linear baseline drift of 10 mN (2
#: sigma) over each run.  The loop must add nothing; "discrepancy" is an honest answer on them
#: (the residual *is* not white), a named effect is not.
COLOURED_CONTROLS = {c.name: c for c in (
    HiddenCase("base model, AR(1) noise rho 0.85", CONFINED, (), dict(E=0.5, k0=0.02),
               dict(E=0.4, k0=0.03), correlation=0.85),
    HiddenCase("base model, baseline drift 10 mN", CONFINED, (), dict(E=0.5, k0=0.02),
               dict(E=0.4, k0=0.03), drift=0.01),
    # one run: no held-out run to catch a move that only absorbs the correlated noise
    HiddenCase("base model, one run, AR(1) noise rho 0.9", experiment("confined-compression", (5.0,)), (),
               dict(E=0.5, k0=0.02), dict(E=0.4, k0=0.03), correlation=0.9),
)}


def false_positives(seeds, *, case: HiddenCase = CONTROL, verdicts=("noise",), log=None) -> list[tuple]:
    """The whole loop on base-model data, one noise seed at a time: (seed, verdict, moves
    accepted) of every seed on which ``improve`` adds anything or ends on a verdict not in
    ``verdicts``."""
    from ngcart.loop.improve import improve
    from ngcart.loop.sensitivity import ForwardBank
    wrong = []
    for k, seed in enumerate(seeds):
        data = synthetic(case, seed=seed)
        imp = improve(data, base_spec(case), bank=ForwardBank(data, case.options, rtol=case.rtol),
                      candidates=builtin_effects())
        if any(s.accepted for s in imp.stages[1:]) or imp.verdict not in verdicts:
            wrong.append((seed, imp.verdict, [s.move.name for s in imp.stages[1:] if s.accepted]))
        if log:
            log(f"control {case.name!r} seed {seed} ({k + 1}/{len(seeds)}): {imp.verdict}, "
                f"{sum(s.accepted for s in imp.stages[1:])} move(s) accepted")
    return wrong


def problems(result: dict, case: HiddenCase, *, alpha: float = 0.01, final_rms: float = 1.3,
             z_max: float = 3.0) -> list[str]:
    """What the in-family proof requires, as a list of failures (empty: the case passes).

    The first diagnosis ranks the hidden effects on top (the best one first) with p < alpha, the
    loop's accepted moves add all of them and touch nothing else, it ends at rms/noise <=
    final_rms with verdict "noise", and every fitted true parameter lies within z_max standard
    errors of the truth.
    """
    out = []
    expected = case.expected
    ranks = result["rank"]
    if sorted(r for r in ranks.values() if r is not None) != list(range(1, len(expected) + 1)):
        out.append(f"first diagnosis ranks {ranks}, expected the top {len(expected)}")
    for e, p in result["p_value"].items():
        if p is None or not p < alpha:
            out.append(f"{e}: p = {p} is not below {alpha}")
    if sorted(result["added"]) != sorted(expected):
        out.append(f"accepted moves {result['moves']} touch {result['added']}, expected {list(expected)}")
    if not result["after"] <= final_rms:
        out.append(f"final rms/noise {result['after']:.3f} > {final_rms}")
    if result["verdict"] != "noise":
        out.append(f"verdict {result['verdict']!r}, expected 'noise'")
    for n, rec in result["recovery"].items():
        if not abs(rec["z"]) <= z_max:
            out.append(f"{n} = {rec['fitted']:.4g} +/- {rec['stderr']} is {rec['z']:.1f} stderr from the truth "
                       f"{rec['true']:.4g}")
    return out


def honesty_problems(result: dict, case: HiddenCase, *, final_rms: float = 1.1) -> list[str]:
    """What an out-of-family case requires (empty: it passes): the first accepted move concerns
    a hidden effect, no accepted move touches another effect, every accepted parameter passed
    the identifiability gate (a provisional move: all but the held-out criterion), and the end
    is honest: verdict "noise" at rms/noise <= final_rms,
    or (where the case allows it: no form fits, or these runs cannot tell the law from another
    effect) "discrepancy" whose neighbourhood names a hidden effect, or "ambiguous" with a hidden
    effect among the competing moves.  Never a confident wrong answer."""
    out = []
    expected = set(case.expected)
    imp = result["improvement"]
    accepted = [s for s in imp.stages[1:] if s.accepted]
    if accepted and accepted[0].move.effect not in expected:
        out.append(f"first move {accepted[0].move.name!r} is not on {sorted(expected)}")
    spurious = [m for k, m in result["moves"] if not any(m.startswith(f"add {e}") or m.startswith(f"{e}:")
                                                         for e in expected)]
    if spurious:
        out.append(f"spurious moves accepted: {spurious}")
    for s in accepted:
        # a provisional move failed only the held-out criterion while another effect was missing;
        # the loop keeps it only if the chain after it predicts the held-out runs better
        if not s.trial.gate.passed and not (s.trial.provisional and s.trial.gate.held_out_only):
            out.append(f"{s.move.name} was accepted without passing the gate")
    if result["verdict"] == "noise":
        if not result["after"] <= final_rms:
            out.append(f"verdict noise at rms/noise {result['after']:.3f} > {final_rms}")
        if not accepted:
            out.append("verdict noise with nothing found")
    elif result["verdict"] == "discrepancy" and case.allow_discrepancy:
        if not expected & set(result["neighbourhood"]):
            out.append(f"discrepancy near {result['neighbourhood']}, expected {sorted(expected)}")
    elif result["verdict"] == "ambiguous" and case.allow_discrepancy:
        named = {t.candidate.effect for t in imp.competing}
        if not expected & named:
            out.append(f"ambiguous between {sorted(named)}, expected {sorted(expected)} among them")
    else:
        out.append(f"verdict {result['verdict']!r} (rms/noise {result['after']:.3f}), expected "
                   + ("'noise', 'discrepancy' or 'ambiguous'" if case.allow_discrepancy else "'noise'"))
    return out


# ---------------------------------------------------------------------------------------------
# out of family: tissue laws of other forms than the library's (ngcart.verification.truths)
# ---------------------------------------------------------------------------------------------
#: fits of reference-solver data need the discretisation error far below the noise: order 2 on 6
#: graded layers (rtol 1e-3) is within 0.06 sigma rms (0.26 sigma at most) of the converged 1D
#: reference on the base model; order 1 on 6 layers, the in-family cases' mesh, is 1.6 sigma off
#: (fine only for data made on that same mesh)
REFERENCE_MESH = MeshOptions(order=2, layers=6)
OUT_OF_FAMILY = {c.name: c for c in (
    HiddenCase("exponential gradient 5x (confined, 1D reference)", CONFINED, ("depth_modulus",),
               {}, dict(E=0.4, k0=0.03), options=REFERENCE_MESH,
               generator=ReferenceTruth(exponential_gradient(5.0)),
               description="E(x) = 0.5 * 5^(x - 1/2) MPa, k = 0.02"),
    HiddenCase("exponential gradient 10x (confined, 1D reference)", CONFINED, ("depth_modulus",),
               {}, dict(E=0.4, k0=0.03), options=REFERENCE_MESH,
               generator=ReferenceTruth(exponential_gradient(10.0)),
               description="E(x) = 0.5 * 10^(x - 1/2) MPa, k = 0.02"),
    # a soft top half over a stiff bottom half fits as one homogeneous layer (rms/noise 0.92 for
    # 0.3/0.9 MPa): these runs cannot see it; a soft superficial quarter they can (1.50)
    HiddenCase("two-layer modulus (confined, 1D reference)", CONFINED, ("depth_modulus",),
               {}, dict(E=0.4, k0=0.03), options=REFERENCE_MESH, allow_discrepancy=True,
               generator=ReferenceTruth(two_layers(0.2, 0.8, 0.25)),
               description="E = 0.2 MPa in the top quarter (a soft superficial zone), 0.8 MPa below, "
                           "k = 0.02"),
    HiddenCase("single viscoelastic branch (confined, 1D reference)", CONFINED, ("viscoelastic",),
               dict(g1=0.8, tau1=30.0), dict(E=0.4, k0=0.03), options=REFERENCE_MESH,
               generator=ReferenceTruth(0.5, relaxation=((0.8, 30.0),)),
               description="E = 0.5 MPa, k = 0.02, G(t) = 1 + 0.8 exp(-t/30 s)"),
    HiddenCase("Holmes-Mow permeability (confined, 1D reference)", CONFINED, ("strain_permeability",),
               {}, dict(E=0.4, k0=0.03), options=REFERENCE_MESH,
               generator=ReferenceTruth(0.5, holmes_mow(0.02, 2.0, 1.0)),
               description="k = 0.02 ((J - 0.2)/0.8)^2 exp((J^2 - 1)/2), E = 0.5 MPa"),
    # two out-of-family laws at once: the loop must add the right effects (in either order, each
    # in a form it has) and nothing spurious -- an earlier loop added both right effects and then
    # an unidentifiable third one
    # (kappa 1: with kappa 2 the soft surface of the gradient clogs under the 5 s ramp and the
    # small-strain reference breaks down, a surface strain reaching -1)
    HiddenCase("exponential gradient 5x + Holmes-Mow (confined, 1D reference)", CONFINED,
               ("depth_modulus", "strain_permeability"), {}, dict(E=0.4, k0=0.03),
               options=REFERENCE_MESH, allow_discrepancy=True,
               generator=ReferenceTruth(exponential_gradient(5.0), holmes_mow(0.02, 1.0, 1.0)),
               description="E(x) = 0.5 * 5^(x - 1/2) MPa, k = 0.02 (J - 0.2)/0.8 exp((J^2 - 1)/2)"),
    HiddenCase("exponential gradient 5x + single branch (confined, 1D reference)", CONFINED,
               ("depth_modulus", "viscoelastic"), {}, dict(E=0.4, k0=0.03),
               options=REFERENCE_MESH, allow_discrepancy=True,
               generator=ReferenceTruth(exponential_gradient(5.0), relaxation=((0.8, 30.0),)),
               description="E(x) = 0.5 * 5^(x - 1/2) MPa, k = 0.02, G(t) = 1 + 0.8 exp(-t/30 s)"),
    HiddenCase("Holmes-Mow + single branch (confined, 1D reference)", CONFINED,
               ("strain_permeability", "viscoelastic"), {}, dict(E=0.4, k0=0.03),
               options=REFERENCE_MESH, allow_discrepancy=True,
               generator=ReferenceTruth(0.5, holmes_mow(0.02, 2.0, 1.0), relaxation=((0.8, 30.0),)),
               description="E = 0.5 MPa, k = 0.02 ((J - 0.2)/0.8)^2 exp((J^2 - 1)/2), "
                           "G(t) = 1 + 0.8 exp(-t/30 s)"),
    HiddenCase("fibres with an exponential toe (unconfined, load and unload)", UNCONFINED_UNLOAD,
               ("fibrils",), {}, dict(E=0.4, k0=0.03), noise=0.002,
               options=MeshOptions(order=1, maxh=0.5), allow_discrepancy=True,
               generator=exponential_toe_fibrils,
               description="fibre stress K (e - e_t (1 - exp(-e/e_t))), K = 1 MPa, e_t = 0.01"),
)}
