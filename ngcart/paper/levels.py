"""One resolution level of the indentation convergence study, cached: an executor task.

A level is a stationary run (condition ``settings['condition']``, 10 % = 0.15 mm in 2 s, the
fastest ramp of ``paper.speeds_experiment``, held to ``settings['hold_to']``: peak force [N/mm],
W_p/W at the peak [-], force at the end [N/mm]) or a sliding run
(:func:`ngcart.paper.sliding.run_case`: W_p/W at the ramp end, at the end and over the last cycle
[-], depth at the end [mm]).  :func:`level_task` runs one from a picklable tuple, so the levels of
studies/convergence_indentation.py can be solved by any executor of
:mod:`ngcart.loop.executor` (each level is independent; identical results in any order).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ngcart.io.results import read_cached, write_json
from ngcart.paper import conditions as paper
from ngcart.paper import sliding


def run_stationary(settings: dict, out: Path, *, progress=False, log=print, jit=False) -> dict:
    """The stationary level (cached in out/runs/<key>.json; ``jit``: machine-code integrands,
    same results to round-off, not in the key)."""
    from ngcart.fem.setups import MeshOptions, build_problem
    from ngcart.fem.stepper import integrate
    key = (f"stationary_{settings['condition']}_hf{settings['hf']:g}_k{settings['order']}"
           f"_rtol{settings['rtol']:g}_T{settings['hold_to']:g}")
    cache = out / "runs" / f"{key}.json"
    data = read_cached(cache, settings)
    if data is not None:
        log(f"  {key}: cached")
        return data
    exp = paper.speeds_experiment(ramps=(2.0,), hold_to=settings["hold_to"])
    model, _ = paper.condition(settings["condition"])
    t0 = time.perf_counter()
    prob = build_problem(exp.specimen, exp.test, model,
                         MeshOptions(maxh=settings["hf"], order=settings["order"]), runs=exp.runs,
                         jit=jit)
    tr = integrate(prob, exp.runs[0].history, control="displacement", rtol=settings["rtol"],
                   dt0=settings.get("dt0"))
    i = int(np.argmax(tr.force))
    data = {"settings": settings, "key": key, "ndof": prob.ndof, "steps": int(tr.stats["steps"]),
            "wall_time_s": time.perf_counter() - t0,
            "values": {"peak_force": float(tr.force[i]),
                       "fls_at_peak": float(tr.fluid_force[i] / tr.force[i]),
                       "final_force": float(tr.force[-1])}}
    write_json(cache, data)
    log(f"  {key}: {data['ndof']} dofs, {data['steps']} steps, {data['wall_time_s']:.0f} s")
    return data


def run_sliding(settings: dict, out: Path, *, progress=False, log=print, jit=False) -> dict:
    """The sliding level (cached by :func:`ngcart.paper.sliding.run_case`)."""
    s = {"hf": settings["hf"], "order": settings["order"], "rtol": settings["rtol"],
         "cycles": settings["cycles"], "dt0": settings.get("dt0")}
    if settings.get("t_end"):
        s["t_end"] = settings["t_end"]
    r = sliding.run_case(settings["condition"], "sliding", s, out, progress=progress, log=log,
                         snapshot=False, jit=jit)
    sm = r["summary"]
    return {"settings": settings, "key": r["key"], "ndof": r["ndof"], "steps": r["steps"],
            "wall_time_s": r["wall_time_s"],
            "values": {"fls_ramp_end": sm["ramp_end"]["fls"], "fls_end": sm["end"]["fls"],
                       "fls_mean_last_cycle": sm["fls_mean_last_cycle"],
                       "depth_end": sm["end"]["depth"]}}


RUNNERS = {"stationary": run_stationary, "sliding": run_sliding}


def level_task(task: tuple) -> dict:
    """``(case, settings, out, jit)`` -> the level's result (``case``: stationary | sliding)."""
    case, settings, out, jit = task
    return RUNNERS[case](settings, Path(out), jit=jit)
