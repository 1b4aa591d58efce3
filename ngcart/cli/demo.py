"""The built-in example: confined-compression data with a hidden effect, and the loop that finds it.

``ngcart demo --out DIR`` (or :func:`run_demo`) writes into ``DIR/example``

  program.toml      the specimen, the test and the runs' load programs (three ramp speeds)
  truth_model.toml  the hidden truth: the base model plus strain-dependent permeability
                    k = k0 exp(M tr eps) (paper Eq. 3), M = 3
  experiment.toml   + one CSV per run: synthetic measurements of the truth with noise 0.005 N
  model.toml        the base model a user would start from (E, k0 free, no effects)

and runs ``improve`` into ``DIR/results`` (improve.json, final_model.toml, improve_error.png,
improve_fits.png, stage0/, stage1/ with fit and diagnosis files), printing the error per stage.
Copy ``DIR/example``, replace the CSVs by your own data and edit the files to use it for real.
"""
from __future__ import annotations

import textwrap
import time
from pathlib import Path

#: the demo's specimen and test: a 1 mm x 3 mm plug in confined compression
PLUG = """\
[specimen]
geometry = "axisymmetric"
thickness = "1 mm"
width = "3 mm"

[test]
kind = "confined-compression"
control = "displacement"
"""

PROGRAM = 'name = "plug A, confined compression"\n\n' + PLUG

RUN = """
[[runs]]
name = "ramp {over}"
program = [{{ ramp = "0.05 mm", over = "{over}" }}, {{ hold = "150 s" }}]
"""

TRUTH = """\
# The hidden truth of the demo (the loop does not read this file).
[model]
kinematics = "small"
effects = ["strain_permeability"]

[parameters]
E = "0.5 MPa"
k0 = "0.02 mm^4/(N s)"
M = 3.0
"""

BASE = """\
# The model a user starts from: the base biphasic model, E and k0 to be fitted.
[model]
kinematics = "small"
effects = []

[parameters]
E = "0.4 MPa"
nu = 0.125
k0 = "0.03 mm^4/(N s)"

[fit]
free = ["E", "k0"]
"""

NOISE = 0.005           # N
SEED = 7


def write_example(folder, *, quick: bool = False, log=print) -> Path:
    """Write the example files (and the synthetic data) into ``folder``; returns experiment.toml."""
    from ngcart.experiment.files import load_experiment
    from ngcart.loop.synth import synthesize, write_synthetic
    from ngcart.physics.effects import catalog
    from ngcart.physics.modelfile import load_model
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    speeds = ("5 s", "50 s") if quick else ("5 s", "25 s", "100 s")
    program = PROGRAM + "".join(RUN.format(over=s) for s in speeds)
    (folder / "program.toml").write_text(program)
    (folder / "truth_model.toml").write_text(TRUTH)
    (folder / "model.toml").write_text(BASE)
    experiment = load_experiment(folder / "program.toml")
    truth = load_model(folder / "truth_model.toml", catalog)
    t0 = time.perf_counter()
    syn = synthesize(experiment, truth, noise=NOISE, seed=SEED, options=mesh(quick), rtol=1e-5,
                     name="plug A, confined compression (synthetic: hidden strain_permeability)")
    path = write_synthetic(syn, folder)
    if log:
        log(f"wrote the example to {folder} ({len(syn.runs)} runs, noise {NOISE} N, "
            f"{time.perf_counter() - t0:.1f} s)")
    return path


def mesh(quick: bool):
    from ngcart.fem.setups import MeshOptions
    return MeshOptions(order=1, layers=6) if quick else MeshOptions(order=2, layers=10)


def run_demo(out, *, quick: bool = False, log=print):
    """Write the example into ``out/example`` and run the loop into ``out/results``."""
    from ngcart.experiment.files import load_experiment
    from ngcart.loop.improve import improve
    from ngcart.loop.sensitivity import ForwardBank
    from ngcart.physics.effects import catalog
    from ngcart.physics.modelfile import load_model
    out = Path(out)
    path = write_example(out / "example", quick=quick, log=log)
    experiment = load_experiment(path)
    base = load_model(out / "example" / "model.toml", catalog)
    bank = ForwardBank(experiment, mesh(quick), rtol=1e-3 if quick else 3e-4)
    imp = improve(experiment, base, bank=bank, log=(lambda m: log(f"  {m}")) if log else None)
    names = imp.write(out / "results")
    if log:
        truth = load_model(out / "example" / "truth_model.toml", catalog)
        log("")
        log("error at each stage (rms / noise; held out: each run predicted from the others):")
        for i, s in enumerate(imp.stages):
            pred = f"   predicted {s.predicted:.2f}" if s.predicted is not None else ""
            held = f"   held out {s.held_out.describe()}" if s.held_out is not None else ""
            log(f"  {i}. {s.move.name if s.move else 'base model':<32} {s.fit.rms_over_noise:8.2f}{pred}{held}")
        log(f"verdict: {imp.verdict} -- {imp.explanation}")
        f = imp.final.fit
        log("recovered vs hidden truth:")
        for n in f.free:
            se = f.stderr.get(n)
            log(f"  {n:>4} = {f.values[n]:.4g} +/- {se:.2g}   (truth {truth.parameters.get(n, float('nan')):.4g})"
                if se is not None else f"  {n:>4} = {f.values[n]:.4g}")
        log(f"wrote {', '.join(names)} to {out / 'results'}")
        log(textwrap.dedent(f"""
            next: copy {out / 'example'}, replace the CSVs with your measurements, and run
              ngcart improve {out / 'example' / 'experiment.toml'} --model {out / 'example' / 'model.toml'} --out my_results"""))
    return imp
