"""Benchmark of the rigid-cylinder indentation device (ngcart.fem.indentation).

(i)  stationary: 2 s ramp to 10 % of the thickness (0.15 mm on a 1.5 mm x 10 mm strip, R = 5 mm),
     hold to 182 s, displacement control.  Target: < 15 s wall (issue 17; 30 s until 2026-12-25).
(ii) sliding: 0.5 N/mm force control (1 s ramp, then held) on a 25 mm strip, the indenter
     reciprocating +-4 mm at 4 mm/s for 23 cycles (92 s).  Target: < 180 s wall on both cores
     (--threads 2; issue 17; 10 min until 2026-12-25).
Both with "condition E" (ngcart.paper.conditions): finite strain + depth_modulus + strain_permeability +
fibrils (directions x, y), E = 0.44 MPa, nu = 0.125, k0 = 0.02943 mm^4/(N s), M = 38, K = 3.5 MPa,
seepage 1 mm^3/(N s),
at the resolution of 1 % accuracy found by studies/convergence_indentation.py (RESOLUTION:
hf 0.1 mm under the indenter and rtol 3e-3 for (i), hf 0.3 mm along the sliding path and rtol
1e-3 for (ii), order 1; until 2026-12-17 (i) ran at rtol 1e-3, the sweeps' base point), on the
meshes that study verified: the experiments of ngcart.paper.conditions built by ngcart.fem.setups.build_problem,
as every study builds them (until 2026-12-17 the bench meshed its own strips, finer away from
the indenter: 4277 and 5065 dofs instead of 3476 and 2721).

    python studies/bench_indenter.py              # the full benchmark (order 1; hf 0.1 / 0.3 mm)
    python studies/bench_indenter.py --only i --jit --threads 2 --rtol 1e-3   # (i) 3x finer in time
    python studies/bench_indenter.py --quick      # coarse mesh, short runs (< 60 s)
    python studies/bench_indenter.py --only ii --tstop 3   # the slide to t = 3 s, extrapolated
    python studies/bench_indenter.py --only i --hf 0.05 --order 1 --rtol 1e-3
    python studies/bench_indenter.py --cost --jit  # what one Newton iteration of (ii) costs
    python studies/bench_indenter.py --only ii --jit --threads 2   # both cores (assembly, residual)
    python studies/bench_indenter.py --only i --condition C        # what an effect costs (C: E
                                                                   # without fibrils)
    python studies/bench_indenter.py --only i --fibril-smoothing 1e-2   # smoothed fibril switch

Single-threaded by default (ngsolve.SetNumThreads(1)); --threads 2 runs assembly and residual
in NGSolve's task manager (UMFPACK stays serial); wall and CPU (process) time are both reported.
"""
from __future__ import annotations

from ngcart.cli.entry import own_process

own_process()  # one BLAS thread, as in the ngcart command (before numpy loads)

import argparse
import dataclasses
import math
import time

import ngsolve as ngs
import numpy as np

from ngcart.fem import resolution, stepper
from ngcart.fem.setups import MeshOptions, build_problem
from ngcart.paper import conditions as paper
from ngcart.physics.model import Biphasic

TARGET_I = 15.0       # s wall, stationary run
TARGET_II = 180.0     # s wall, 23-cycle slide
H = paper.THICKNESS
#: the resolution of 1 % accuracy (studies/convergence_indentation.py, README): the stationary
#: peak force and W_p/W need hf 0.1 mm, the sliding W_p/W hf 0.3 mm (order 1).  In time the
#: stationary run needs rtol 3e-3: its rtol sweep keeps the peak force and W_p/W within 0.22 %
#: down to rtol 1e-2 and puts the relaxed force's 1 % at rtol 5.6e-3 (Richardson), and on the
#: full 182 s run every reported output at rtol 3e-3 is within 0.3 % of rtol 3e-4 (README).
#: The slide keeps rtol 1e-3: its steps are set by the slide limit (rtol 1e-2...1e-3 moved every
#: value by <= 0.12 %, 201-229 steps).
#: Read from the one table of ngcart.fem.resolution (the command line's 1 % defaults).
RESOLUTION = {k: {"hf": r.maxh, "rtol": r.rtol} for k, r in
              (("i", resolution.row("indentation", "1%")), ("ii", resolution.row("sliding", "1%")))}
#: True when the run uses the settings the targets refer to (RESOLUTION, order 1)
OFFICIAL = [True]


#: the run settings the command line may change; the targets refer to these defaults: the
#: model condition (``--condition``), the fibrils' smoothing width (``--fibril-smoothing``; 0 is
#: the paper's sharp switch) and the Newton tolerance (``--newton-tol``)
DEFAULTS = {"condition": "E", "fibril_smoothing": 0.0, "newton_tol": stepper.NEWTON_TOL}
SETTINGS = dict(DEFAULTS)


def model():
    """The paper's model condition SETTINGS["condition"] (ngcart.paper.conditions: A-E of Fig. 8, Table 1
    values), its fibrils smoothed by SETTINGS["fibril_smoothing"] (option smoothing)."""
    spec = paper.condition_spec(SETTINGS["condition"])
    w = SETTINGS["fibril_smoothing"]
    if w and "fibrils" in spec.effects:
        options = dict(spec.options)
        options["fibrils"] = {**options.get("fibrils", {}), "smoothing": w}
        spec = dataclasses.replace(spec, options=options)
    return Biphasic.from_spec(spec)


def _report(name, prob, tr, wall, cpu, setup, target, extra=""):
    st = tr.stats
    fls = tr.fluid_force / np.where(tr.force > 0, tr.force, 1.0)
    out = {"wall": wall, "cpu": cpu, "setup": setup, "steps": st["steps"],
           "rejected": st["rejected"], "cutbacks": st["cutbacks"],
           "newton": st["newton_iterations"], "factorisations": st["factorisations"],
           "dofs": prob.ndof, "timers": st["timers"], "stats": dict(prob.stats)}
    print(f"\n== ({name}) condition {SETTINGS['condition']}, {prob.ndof} dofs, order {prob.order}")
    print(f"   wall {wall:.1f} s (setup {setup:.1f} s), cpu {cpu:.1f} s")
    print(f"   steps {st['steps']} accepted, {st['rejected']} rejected, {st['cutbacks']} cut back;"
          f" Newton iterations {st['newton_iterations']}, factorisations {st['factorisations']}")
    print("   timers (s): " + ", ".join(f"{k} {v:.2f}" for k, v in st["timers"].items())
          + f"; device {dict(prob.stats)}")
    if st["factorisations"] and "factorisation" in st["timers"]:
        # the machine's state moves the walls by up to 2x: runs compare by their counts and this
        print(f"   machine: {st['timers']['factorisation'] / st['factorisations'] * 1e3:.2f} ms per "
              f"factorisation ({prob.ndof} dofs)")
    print("   " + extra)
    ok = wall < target
    note = "" if OFFICIAL[0] else " [not the benchmark's settings: indicative only]"
    print(f"   target: wall < {target:.0f} s -> {'MET' if ok else 'NOT MET'} ({wall:.1f} s){note}")
    out["met"] = ok
    return out, fls


def stationary_problem(hf, order, *, ramp=2.0, tend=182.0, jit=False):
    """(problem, history) of (i): the strip, mesh and load of ``paper.speeds_experiment`` built
    by ``ngcart.fem.setups.build_problem`` -- the construction studies/convergence_indentation.py
    verified (its hf 0.1 level is this mesh)."""
    exp = paper.speeds_experiment(ramps=(ramp,), hold_to=tend)
    prob = build_problem(exp.specimen, exp.test, model(), MeshOptions(maxh=hf, order=order),
                         runs=exp.runs, jit=jit)
    return prob, exp.runs[0].history


def run_stationary(hf, order, rtol, tend=182.0, ramp=2.0, target=TARGET_I, jit=False):
    t0, c0 = time.perf_counter(), time.process_time()
    prob, hist = stationary_problem(hf, order, ramp=ramp, tend=tend, jit=jit)
    setup = time.perf_counter() - t0
    tr = stepper.integrate(prob, hist, control="displacement", rtol=rtol,
                           newton_tol=SETTINGS["newton_tol"])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    i = int(np.argmax(tr.force))
    iramp = int(np.argmin(np.abs(tr.time - ramp)))
    fls = tr.fluid_force / np.where(tr.force > 0, tr.force, 1.0)
    extra = (f"peak force {tr.force[i]:.6g} N/mm at t = {tr.time[i]:.4g} s; FLS at the peak "
             f"{fls[i]:.5f}, at the end of the ramp {fls[iramp]:.5f}, at t = {tr.time[-1]:g} s "
             f"{fls[-1]:.5f}; force at the end {tr.force[-1]:.6g}")
    out, _ = _report("i: stationary ramp + hold", prob, tr, wall, cpu, setup, target, extra)
    out.update(fpeak=float(tr.force[i]), fls_peak=float(fls[i]), fls_ramp=float(fls[iramp]),
               fls_end=float(fls[-1]))
    return out


def sliding_problem(hf, order, cycles, *, tstop=None, jit=False):
    """(problem, history, full end time) of (ii): ``paper.sliding_experiment`` (25 mm strip,
    0.5 N/mm, +-4 mm at 4 mm/s) built by ``ngcart.fem.setups.build_problem``, refined along the whole
    sliding path -- the construction studies/sliding_load_support.py runs and
    studies/convergence_indentation.py verified (its hf 0.3 level is this mesh).  ``tstop``:
    end the load history there (before the slide's end)."""
    exp = paper.sliding_experiment(True, cycles=cycles)
    t_full = float(exp.runs[0].history.t_end)
    if tstop is not None and tstop < t_full:
        exp = paper.sliding_experiment(True, cycles=cycles, t_end=tstop)
    run = exp.runs[0]
    prob = build_problem(exp.specimen, exp.test, model(), MeshOptions(maxh=hf, order=order),
                         runs=exp.runs, jit=jit)
    prob.configure_run(run)
    return prob, run.history, t_full


def run_cost(hf, order, jit=False, speed=paper.SLIDING_SPEED, slide_time=92.0, repeat=3):
    """The cost floor of (ii): the parts of one Newton iteration on the sliding mesh (best of
    ``repeat``) times the steps the slide limit h_c/v demands.  The state is a small uniform
    compression (no contact; displacement-control dofs): the timings depend on the mesh and
    the forms, not on the state."""
    prob, _, _ = sliding_problem(hf, order, 1, jit=jit)
    free = prob.free_dofs(False)
    prob.gf.components[0].Set(ngs.CF((0.0004 * ngs.x, -0.02 * ngs.y / H)))
    res, du = prob.gf.vec.CreateVector(), prob.gf.vec.CreateVector()
    inv = []

    def best(f):
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t0)
        return min(ts)

    def factorise():
        inv[:] = [prob.a.mat.Inverse(free, inverse="umfpack")]

    def solve():
        du.data = inv[0] * res
    t = {"residual": best(lambda: prob.a.Apply(prob.gf.vec, res)),
         "assembly": best(lambda: prob.a.AssembleLinearization(prob.gf.vec)),
         "factorisation": best(factorise)}
    t["solve"] = best(solve)
    limit = prob.slide_step(speed)           # the stepper's max_step while sliding
    steps = int(math.ceil(slide_time / limit))
    one = t["assembly"] + t["factorisation"] + 2 * (t["residual"] + t["solve"])
    print(f"\n== cost floor of (ii): {prob.ndof} dofs, order {order}, jit {jit}")
    print("   " + ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in t.items()))
    print(f"   slide limit slide_cfl h_c/v = {prob.slide_cfl:g} x {prob.h_contact:.3g} mm / "
          f"{speed:g} mm/s = {limit:.3g} s -> at least {steps} steps for {slide_time:g} s of "
          f"sliding")
    print(f"   one iteration with a fresh tangent (assembly + factorisation + 2 residuals + 2 "
          f"solves) {one * 1e3:.0f} ms -> {steps * one / 60:.1f} min at one per step; the "
          f"factorisations alone {steps * t['factorisation'] / 60:.1f} min")
    return {"dofs": prob.ndof, "timers_s": t, "steps": steps, "floor_s": steps * one}


def run_sliding(hf, order, rtol, cycles, speed=paper.SLIDING_SPEED, target=TARGET_II,
                progress=True, tstop=None, jit=False):
    t0, c0 = time.perf_counter(), time.process_time()
    prob, hist, T_full = sliding_problem(hf, order, cycles, tstop=tstop, jit=jit)
    setup = time.perf_counter() - t0
    T = float(hist.t_end)                 # < T_full when stopped early: then extrapolated
    load = float(np.max(hist.values))
    last = [time.perf_counter()]

    at_ramp_end = [None]

    def prog(t, te, s):
        if at_ramp_end[0] is None and t >= 1.0 - 1e-12:
            at_ramp_end[0] = time.perf_counter() - t0
        if progress and time.perf_counter() - last[0] > 30:
            last[0] = time.perf_counter()
            print(f"   ... t = {t:.3f}/{te:g} s, step {s}, wall {last[0] - t0:.0f} s, "
                  f"cpu {time.process_time() - c0:.0f} s", flush=True)
    tr = stepper.integrate(prob, hist, control="force", rtol=rtol, progress=prog,
                           newton_tol=SETTINGS["newton_tol"])
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    fls = tr.fluid_force / np.where(tr.force > 0, tr.force, 1.0)
    i1 = int(np.argmin(np.abs(tr.time - 1.0)))
    hold = tr.time >= 1.0
    err = float(np.max(np.abs(tr.force[hold] / load - 1.0), initial=0.0))
    i = int(np.argmax(tr.force))
    slide_steps = int(np.sum(tr.time > 1.0))
    per = (wall - setup) / max(1, tr.stats["steps"] + tr.stats["rejected"])
    extra = (f"peak force {tr.force[i]:.6g} N/mm; FLS at the end of the ramp (1 s) {fls[i1]:.5f}, "
             f"at t = {tr.time[-1]:g} s {fls[-1]:.5f}; depth at the end {tr.delta[-1]:.6f} mm; "
             f"load held to {err:.1e}; {slide_steps} sliding steps, {per * 1e3:.0f} ms per step")
    full = cycles == 23 and T == T_full
    tgt = target if full else target * T / 93.0
    name = "ii: sliding, force control" + ("" if full else f", {cycles} cycles to t = {T:g} s "
                                                            f"(target scaled to {tgt:.0f} s)")
    out, _ = _report(name, prob, tr, wall, cpu, setup, tgt, extra)
    if not full:
        # the slide's cost per simulated second (after the 1 s ramp) times 92 s
        ramp = int(np.searchsorted(tr.time, 1.0))
        print(f"   steps: {ramp} in the ramp, {slide_steps} sliding (mean dt "
              f"{(T - 1.0) / max(1, slide_steps):.3g} s; the slide limit slide_cfl h_c/v is "
              f"{prob.slide_step(speed):.3g} s)")
        if T > 1.0 and at_ramp_end[0] is not None:
            w1 = at_ramp_end[0]
            est = w1 + (wall - w1) * 92.0 / (T - 1.0)
            print(f"   wall {w1:.1f} s to the end of the ramp, then {wall - w1:.1f} s for "
                  f"{T - 1.0:.3g} s of sliding: extrapolated to 23 cycles (92 s of sliding) "
                  f"~{est:.0f} s wall -> target {'MET' if est < target else 'NOT MET'}")
            out["extrapolated"] = est
    out.update(fpeak=float(tr.force[i]), fls_ramp=float(fls[i1]), fls_end=float(fls[-1]),
               load_error=err, ms_per_step=per * 1e3)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="coarse mesh, few cycles (< 60 s)")
    ap.add_argument("--hf", type=float, default=None, help="element size under the indenter (mm)")
    ap.add_argument("--order", type=int, default=1)
    ap.add_argument("--cycles", type=int, default=None)
    ap.add_argument("--rtol", type=float, default=None,
                    help="time-step tolerance (default: the 1 %% resolution, (i) 3e-3, (ii) 1e-3; "
                         "quick: 1e-2)")
    ap.add_argument("--only", choices=("i", "ii"), default=None)
    ap.add_argument("--tstop", type=float, default=None,
                    help="stop the slide (ii) at this time (s) and extrapolate")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--condition", choices=tuple(paper.CONDITIONS), default="E",
                    help="the paper's model condition (A-E, Fig. 8); the targets refer to E, the "
                         "others show what each effect costs")
    ap.add_argument("--fibril-smoothing", type=float, default=0.0, metavar="W",
                    help="smooth the fibrils' tension-only switch over a fibre strain W (option "
                         "smoothing of the fibrils effect; 0: the paper's sharp law, which the "
                         "targets refer to)")
    ap.add_argument("--newton-tol", type=float, default=stepper.NEWTON_TOL,
                    help="Newton tolerance (scaled max-norm of the correction; default "
                         f"{stepper.NEWTON_TOL:g}, which the targets refer to)")
    ap.add_argument("--cost", action="store_true",
                    help="only time the parts of one Newton iteration on the (ii) mesh and "
                         "print the cost floor of the 92 s slide")
    ap.add_argument("--jit", action="store_true",
                    help="compile the integrands to machine code (~3 s of compiler time each "
                         "with ngcart's precompiled header, built once per machine in ~14 s; "
                         "an integrand compiled before comes from the object cache in ~0.5 s; "
                         "set-up time is part of the wall time reported)")
    a = ap.parse_args(argv)
    ngs.SetNumThreads(a.threads)
    SETTINGS.update({k: getattr(a, k) for k in DEFAULTS})
    changed = [k for k in DEFAULTS if k != "condition" and SETTINGS[k] != DEFAULTS[k]]
    hf = {k: a.hf or (0.3 if a.quick else v["hf"]) for k, v in RESOLUTION.items()}
    rtol = {k: a.rtol or (1e-2 if a.quick else v["rtol"]) for k, v in RESOLUTION.items()}
    cycles = a.cycles or (1 if a.quick else 23)

    def official(run):
        OFFICIAL[0] = (not a.quick and hf[run] == RESOLUTION[run]["hf"] and a.order == 1
                       and rtol[run] == RESOLUTION[run]["rtol"] and SETTINGS == DEFAULTS)
    extras = "".join(f", {k.replace('_', ' ')} {SETTINGS[k]:g}" for k in changed)
    print(f"bench_indenter: condition {a.condition} ({paper.DESCRIPTIONS[a.condition]}){extras}, "
          f"hf (i) {hf['i']} mm, (ii) {hf['ii']} mm, order {a.order}, rtol (i) {rtol['i']:g}, "
          f"(ii) {rtol['ii']:g}, "
          f"cycles {cycles}, threads {a.threads}, jit {a.jit}" + (" (quick)" if a.quick else ""))
    print(f"targets: (i) < {TARGET_I:.0f} s wall, (ii) < {TARGET_II:.0f} s wall for 23 cycles "
          "(order 1, the resolution of 1 % accuracy: " + ", ".join(
              f"({k}) hf {v['hf']} mm, rtol {v['rtol']:g}" for k, v in RESOLUTION.items()) + ")")
    res = {}
    if a.cost:
        with ngs.TaskManager() if a.threads > 1 else _null():
            run_cost(hf["ii"], a.order, jit=a.jit)
        return res
    with ngs.TaskManager() if a.threads > 1 else _null():
        if a.only in (None, "i"):
            official("i")
            res["i"] = run_stationary(hf["i"], a.order, rtol["i"],
                                      tend=2.5 if a.quick else 182.0, jit=a.jit)
        if a.only in (None, "ii"):
            official("ii")
            res["ii"] = run_sliding(hf["ii"], a.order, rtol["ii"], cycles,
                                    tstop=a.tstop or (1.05 if a.quick else None), jit=a.jit)
    print("\nsummary:")
    for k, r in res.items():
        ext = f", extrapolated to the full run ~{r['extrapolated']:.0f} s" if "extrapolated" in r else ""
        print(f"   ({k}) wall {r['wall']:.1f} s, cpu {r['cpu']:.1f} s, target "
              f"{'MET' if r['met'] else 'NOT MET'}{ext}")
    return res


class _null:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


if __name__ == "__main__":
    main()
