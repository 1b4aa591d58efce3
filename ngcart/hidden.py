"""Data with hidden effects: the cases that prove the loop (used by the tests and the study).

Each :class:`HiddenCase` is a small experiment (coarse mesh, short histories), a true model with
one or more effects, the base model a user would start from, and the noise.  :func:`run_case`
synthesises the data (true model, tight time tolerance), runs :func:`ngcart.improve.improve` from
the base model with the built-in effect library as candidates and returns what the tests assert and the study tabulates: the rank and p-value of
the hidden effect in the first diagnosis, rms/noise before and after, the effects added, and the
recovery of the true parameters in units of their standard errors.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from .experiment import Experiment, Run, Specimen, Test
from .protocol import from_program
from .setups import MeshOptions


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
    noise: float = 0.005              # N
    seed: int = 1
    kinematics: str = "small"
    options: MeshOptions = field(default_factory=lambda: MeshOptions(order=1, layers=6))
    rtol: float = 1e-3                # time tolerance of the fits
    data_rtol: float = 1e-5           # time tolerance of the synthetic data
    hidden: tuple = ()                # the effects the loop must add (default: truth_effects)
    jit: bool = False                 # machine-code integrands for the fits (pays off for slow cases)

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
    from . import setups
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
#: took 45 min interpreted; the compiler costs about 40 s per model structure).
INDENTATION = indentation_experiment(hold=30.0)
INDENTATION_WITHDRAW = indentation_experiment(hold=30.0, unload=True)
INDENTATION_CASES = {c.name: c for c in (
    HiddenCase("fibrils (indentation, 3 speeds)", INDENTATION_WITHDRAW, ("fibrils",),
               dict(E=0.5, k0=0.02, K=3.5), dict(E=0.4, k0=0.03), noise=0.002,
               options=MeshOptions(order=1, maxh=0.25), data_rtol=1e-4, jit=True),
    HiddenCase("strain_permeability (indentation, 3 speeds)", INDENTATION,
               ("strain_permeability",), dict(E=0.5, k0=0.02, M=10.0), dict(E=0.4, k0=0.03),
               noise=0.002, options=MeshOptions(order=1, maxh=0.25)),
)}
if indentation_available():
    CASES.update(INDENTATION_CASES)


def builtin_effects() -> tuple:
    """The effects shipped with ngcart (plugins a session registered are not part of the proofs)."""
    from .effects import REGISTRY
    return tuple(sorted(n for n, c in REGISTRY.items() if c.__module__.startswith("ngcart.effects.")))


def synthetic(case: HiddenCase, *, seed: int | None = None, truth_model=None):
    """The case's synthetic experiment (``truth_model``: a Biphasic to use instead of the truth)."""
    from .model import Biphasic
    from .synth import synthesize
    model = truth_model or Biphasic(case.kinematics, case.truth_effects, **case.truth)
    return synthesize(case.experiment, model, noise=case.noise, seed=case.seed if seed is None else seed,
                      options=case.options, rtol=case.data_rtol)


def base_spec(case: HiddenCase):
    from .model import catalog
    from .modelfile import ModelSpec
    values = {n: p.default for n, p in catalog(()).items()}
    values.update(case.start)
    return ModelSpec(case.kinematics, (), values, tuple(case.free))


def run_case(case: HiddenCase, *, seed: int | None = None, log=None) -> dict:
    """Synthesise, run the loop, and summarise (see the module doc)."""
    from .improve import improve
    from .sensitivity import ForwardBank
    data = synthetic(case, seed=seed)
    t0 = time.perf_counter()
    bank = ForwardBank(data, case.options, rtol=case.rtol, jit=case.jit)
    imp = improve(data, base_spec(case), bank=bank, candidates=builtin_effects(), log=log)
    wall = time.perf_counter() - t0
    first = imp.stages[0].diagnosis
    ranks = {c.effect: (c.rank, c.p_value) for c in first.candidates}
    final = imp.final.fit
    recovery = {}
    for n, v in case.truth.items():
        if n in final.values and n in final.free:
            se = final.stderr.get(n)
            recovery[n] = {"true": v, "fitted": final.values[n], "stderr": se,
                           "z": (final.values[n] - v) / se if se else math.inf}
    return {"case": case.name, "improvement": imp, "ranks": ranks,
            "rank": {e: ranks.get(e, (None, None))[0] for e in case.expected},
            "p_value": {e: ranks.get(e, (None, None))[1] for e in case.expected},
            "log10_p": {c.effect: c.log10_p for c in first.candidates if c.effect in case.expected},
            "before": imp.stages[0].fit.rms_over_noise, "after": final.rms_over_noise,
            "added": [s.added for s in imp.stages[1:] if s.accepted], "verdict": imp.verdict,
            "recovery": recovery, "wall_time": wall}


def problems(result: dict, case: HiddenCase, *, alpha: float = 0.01, final_rms: float = 1.3,
             z_max: float = 3.0) -> list[str]:
    """What the hidden-effect proof requires, as a list of failures (empty: the case passes).

    The first diagnosis ranks the hidden effects on top (the best one first) with p < alpha, the
    loop adds all of them (and nothing else), ends at rms/noise <= final_rms with verdict
    "noise", and every fitted true parameter lies within z_max standard errors of the truth.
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
        out.append(f"added {result['added']}, expected {list(expected)}")
    if not result["after"] <= final_rms:
        out.append(f"final rms/noise {result['after']:.3f} > {final_rms}")
    if result["verdict"] != "noise":
        out.append(f"verdict {result['verdict']!r}, expected 'noise'")
    for n, rec in result["recovery"].items():
        if not abs(rec["z"]) <= z_max:
            out.append(f"{n} = {rec['fitted']:.4g} +/- {rec['stderr']} is {rec['z']:.1f} stderr from the truth "
                       f"{rec['true']:.4g}")
    return out
