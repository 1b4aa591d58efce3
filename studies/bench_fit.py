"""Benchmark of the loop: a 3-run confined fit with 3 free parameters, diagnose, and the held-out check.

Data: synthetic confined compression of a 1 mm x 3 mm plug, ramps to 5 % in 5, 25 and 100 s, each
held 150 s, true model with strain-dependent permeability (E 0.5 MPa, k0 0.02 mm^4/(N s), M = 3),
noise 5 mN.  Mesh and time tolerance are the command line's defaults (order 2, 12 graded layers,
rtol 3e-4) unless --quick (order 1, 6 layers, rtol 1e-3).
  fit       E, k0, M of the true structure from a start 20-50 % off (tangent-linear sensitivities)
  diagnose  the base-model fit (E, k0) scored against every move it admits (adding each
            registered effect it lacks, in each form the loop may add it in)
  held out  leave-one-run-out of the 3-parameter fit (3 warm-started fits on two runs each, and
            the prediction of the third): the cost the identifiability gate adds per move
Targets: the fit under 60 s, diagnose under 2x the fit.

    python studies/bench_fit.py [--quick]
"""
from __future__ import annotations

import argparse
import os
import time

import ngcart.effects  # noqa: F401
from ngcart.crossval import leave_one_run_out
from ngcart.diagnosis import diagnose
from ngcart.fitting import fit
from ngcart.hidden import HiddenCase, base_spec, experiment, synthetic
from ngcart.model import catalog
from ngcart.modelfile import ModelSpec
from ngcart.sensitivity import ForwardBank
from ngcart.setups import MeshOptions


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    options = MeshOptions(order=1, layers=6) if args.quick else MeshOptions(order=2, layers=12)
    rtol = 1e-3 if args.quick else 3e-4
    case = HiddenCase("bench", experiment("confined-compression", (5.0, 25.0, 100.0)), ("strain_permeability",),
                      dict(E=0.5, k0=0.02, M=3.0), dict(E=0.4, k0=0.03), options=options, rtol=rtol)
    t0 = time.perf_counter()
    data = synthetic(case)
    print(f"synthetic data: {time.perf_counter() - t0:.1f} s; mesh {options}, rtol {rtol}, "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    values = {n: p.default for n, p in catalog(("strain_permeability",)).items()}
    values.update(E=0.4, k0=0.03, M=2.0)
    spec = ModelSpec("small", ("strain_permeability",), values, ("E", "k0", "M"))
    bank = ForwardBank(data, options, rtol=rtol)
    t0 = time.perf_counter()
    res = fit(data, spec, bank=bank)
    t_fit = time.perf_counter() - t0
    steps = [tr.stats["steps"] for tr in bank.get("small", ("strain_permeability",)).trajectories]
    print(f"fit (3 runs, E k0 M): {t_fit:.1f} s, {res.nfev} evaluations, {res.sensitivity}, steps per run "
          f"{steps}, rms/noise {res.rms_over_noise:.3f}, M = {res.values['M']:.3f} +/- {res.stderr['M']:.3f}")

    t0 = time.perf_counter()
    base = fit(data, base_spec(case), bank=bank)
    t_base = time.perf_counter() - t0
    t0 = time.perf_counter()
    dx = diagnose(base)
    t_dx = time.perf_counter() - t0
    print(f"base fit (3 runs, E k0): {t_base:.1f} s, {base.nfev} evaluations")
    print(f"diagnose ({len(dx.candidates)} moves): {t_dx:.1f} s = {t_dx / t_fit:.2f} x the 3-parameter "
          f"fit; best {dx.best.name} (p = {dx.best.p_value:.1e}), verdict {dx.verdict}")
    t0 = time.perf_counter()
    held = leave_one_run_out(res)
    t_lo = time.perf_counter() - t0
    print(f"leave-one-run-out of the 3-parameter fit: {t_lo:.1f} s = {t_lo / t_fit:.2f} x the fit "
          f"(held-out rms/noise {held.rms_over_noise:.3f}; per run "
          + ", ".join(f"{r['rms_over_noise']:.3f}" for r in held.runs) + ")")
    print(f"targets: fit < 60 s: {'met' if t_fit < 60 else 'NOT met'}; diagnose < 2 x fit: "
          f"{'met' if t_dx < 2 * t_fit else 'NOT met'}")


if __name__ == "__main__":
    main()
