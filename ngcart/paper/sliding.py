"""One run of the paper's sliding test (Sec. 2.5) and its fluid-load-support summary, cached.

:func:`run_case` runs condition A-E (:mod:`ngcart.paper.conditions`) stationary or sliding under
``paper.sliding_experiment`` through :func:`ngcart.fem.longrun.run_long` (checkpoints, resume)
and returns the force table, W_p/W and mu_eff at the ramp end and at the end
(:func:`summarise`) and flow snapshots near the indenter (:func:`flow_snapshot`, the data of the
paper's Fig. 9-10); the result is cached in ``out/runs/<key>.json``.  Used by
studies/sliding_load_support.py, studies/convergence_indentation.py (:mod:`ngcart.paper.levels`)
and studies/indentation_speeds.py; :func:`case_task` is :func:`run_case` as an executor task.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ngcart.fem.outputs import (
    MU_EQ,
    PHI,
    FieldEvaluator,
    IndentationRecorder,
    effective_friction,
    surface_seepage,
    write_table_csv,
)
from ngcart.io.results import read_cached, write_json
from ngcart.paper import conditions as paper

#: first time step (s).  The stepper's default (1e-5 of the ramp) fails with the fibril models on
#: some meshes: at loads that small the tension-only kink of every fibre (strains ~ 0) makes the
#: Newton corrections stall just above the tolerance at any step size (measured: D at hf 0.2 and
#: E at hf 0.3 under force control, E at hf 0.1 under displacement control); 1e-4 s or 1e-3 s
#: starts above that regime and the error control takes over from the second step.
DT0 = 1e-4
CYCLE = 4 * paper.SLIDING_AMPLITUDE / paper.SLIDING_SPEED        # 4 s
UNITS = {"fls": "-", "W": "N/mm", "W_p": "N/mm", "mu_eff": "-", "depth": "mm", "time": "s",
         "halfwidth": "mm", "hf": "mm", "rtol": "-", "wall": "s", "flux": "mm/s",
         "seepage": "mm/s (c_s p, outflow per reference area)", "pore_pressure": "MPa"}


def flow_snapshot(problem, t: float, *, half_width: float = 3.0, nx: int = 49, ny: int = 13):
    """Darcy flux w = -k grad_x p (mm/s) and pore pressure on a grid near the indenter (reference
    and current coordinates) and the surface seepage c_s p along the top (Fig. 9-10 data)."""
    mesh, h = problem.mesh, problem.thickness
    xc = float(problem.xc.Get())
    lo, hi = problem.surface_span
    xs = np.linspace(max(lo + 1e-6, xc - half_width), min(hi - 1e-6, xc + half_width), nx)
    ys = np.linspace(h / (2 * ny), h * (1 - 1e-4), ny)
    X, Y = (a.ravel() for a in np.meshgrid(xs, ys))
    pts = mesh(X, Y)
    ev = FieldEvaluator(problem)
    w = np.asarray(ev.flux(pts)).reshape(-1, 3)[:, :2]
    u = np.asarray(problem.gf.components[0](pts)).reshape(-1, 2)
    p = np.asarray(problem.gf.components[1](pts)).ravel()
    sx, sxc, seep, sealed = surface_seepage(problem)
    keep = np.abs(sx - xc) <= half_width
    return {"time": float(t), "indenter_x": xc, "depth": float(problem.delta),
            "radius": float(problem.radius), "thickness": float(h),
            "grid": {"x_ref": X.tolist(), "y_ref": Y.tolist(), "x": (X + u[:, 0]).tolist(),
                     "y": (Y + u[:, 1]).tolist(), "wx": w[:, 0].tolist(), "wy": w[:, 1].tolist(),
                     "pore_pressure": p.tolist()},
            "surface": {"x_ref": sx[keep].tolist(), "x": sxc[keep].tolist(),
                        "seepage": seep[keep].tolist(), "sealed": sealed[keep].astype(int).tolist()}}


class SnapshotRecorder(IndentationRecorder):
    """The indentation recorder plus flow snapshots at chosen times (kept in its checkpoint state)."""

    def __init__(self, *, snapshot_times=(), **kw):
        super().__init__(**kw)
        self.snapshot_times = sorted(float(t) for t in snapshot_times)
        self.snapshots: list[dict] = []

    def __call__(self, problem, t):
        super().__call__(problem, t)
        tol = 1e-9 * max(1.0, abs(t))
        while len(self.snapshots) < len(self.snapshot_times) and \
                t >= self.snapshot_times[len(self.snapshots)] - tol:
            self.snapshots.append(flow_snapshot(problem, t))

    def state(self):
        return dict(super().state(), snapshots=self.snapshots)

    def restore(self, state):
        super().restore(state)
        self.snapshots = list(state.get("snapshots", []))


def value_at(table, t: float, column: str) -> float:
    """``column`` at time t (the stepper lands on the ramp end; else linear interpolation)."""
    return float(np.interp(t, table["time"], table[column]))


def summarise(table: dict, *, t_ramp: float, t_end: float, moving: bool) -> dict:
    """FLS, W, W_p and mu_eff at the ramp end and at the end; mean FLS over the last cycle."""
    def at(t):
        W, Wp = value_at(table, t, "force"), value_at(table, t, "fluid_force")
        fls = Wp / W if W > 0 else 0.0
        return {"time": t, "W": W, "W_p": Wp, "fls": fls,
                "mu_eff": float(effective_friction(fls, MU_EQ, PHI)),
                "depth": value_at(table, t, "depth"),
                "halfwidth": value_at(table, t, "contact_halfwidth")}
    t, f = table["time"], table["fluid_load_support"]
    t0 = max(t_ramp, t_end - CYCLE)
    m = (t >= t0 - 1e-9)
    mean = float(np.trapezoid(f[m], t[m]) / (t[m][-1] - t[m][0])) if m.sum() > 1 else float(f[-1])
    return {"ramp_end": at(t_ramp), "end": at(t_end), "fls_mean_last_cycle": mean,
            "mu_eff_mean_last_cycle": float(effective_friction(mean, MU_EQ, PHI)),
            "moving": moving}


def case_key(cond: str, mode: str, s: dict) -> str:
    return (f"{cond}_{mode}_hf{s['hf']:g}_k{s['order']}_rtol{s['rtol']:g}_c{s['cycles']}"
            + (f"_T{s['t_end']:g}" if s.get("t_end") else "")
            + (f"_dt{s['dt0']:g}" if s.get("dt0") else ""))


def run_case(cond: str, mode: str, settings: dict, out: Path, *, resume=False, progress=True,
             log=print, snapshot=True, jit=False) -> dict:
    """One run of the device (condition, stationary|sliding); cached in out/runs/<key>.json.
    ``jit``: integrands compiled to machine code (same results to round-off; not in the key)."""
    from ngcart.fem import longrun
    from ngcart.fem.setups import MeshOptions, build_problem
    key = case_key(cond, mode, settings)
    cache = out / "runs" / f"{key}.json"
    data = read_cached(cache, settings)
    if data is not None:
        log(f"  {key}: cached ({cache.name})")
        return data
    moving = mode == "sliding"
    exp = paper.sliding_experiment(moving, cycles=settings["cycles"], t_end=settings.get("t_end"))
    run = exp.runs[0]
    model, spec = paper.condition(cond)
    t0 = time.perf_counter()
    prob = build_problem(exp.specimen, exp.test, model,
                         MeshOptions(maxh=settings["hf"], order=settings["order"]), runs=exp.runs,
                         jit=jit)
    t_end = run.history.t_end
    rec = SnapshotRecorder(snapshot_times=[t_end] if snapshot else [])
    ckdir = out / "checkpoints" / key
    can_resume = resume and (longrun.checkpoint_path(ckdir, run).is_file()
                             or longrun.finished_path(ckdir, run).is_file())
    traj = longrun.run_long(prob, run, "force", dt0=settings.get("dt0"), out=ckdir,
                            rtol=settings["rtol"], resume=can_resume, recorder=rec, progress=progress)
    wall = time.perf_counter() - t0
    table = rec.table()
    summary = summarise(table, t_ramp=paper.SLIDING_RAMP, t_end=t_end, moving=moving)
    data = {"condition": cond, "mode": mode, "settings": settings, "key": key,
            "effects": list(spec.effects), "ndof": prob.ndof, "wall_time_s": wall,
            "resumed": bool(can_resume), "steps": int(traj.stats.get("steps", len(table["time"]))),
            "newton_iterations": int(traj.stats.get("newton_iterations", 0)),
            "min_J": traj.stats.get("min_J"), "min_J_time": traj.stats.get("min_J_time"),
            "summary": summary, "snapshots": rec.snapshots,
            "table": {k: v.tolist() for k, v in table.items()}, "units": UNITS}
    write_table_csv(out / "runs" / f"{key}.csv", table)
    write_json(cache, data)
    log(f"  {key}: {data['steps']} steps, {prob.ndof} dofs, {wall:.0f} s wall, "
        f"FLS(1 s) {summary['ramp_end']['fls']:.4f}, FLS({t_end:g} s) {summary['end']['fls']:.4f}")
    return data


def case_task(kw: dict) -> dict:
    """:func:`run_case` from its keyword arguments (cond, mode, settings, out, ...): a picklable
    task for the executors of :mod:`ngcart.loop.executor`."""
    return run_case(**kw)
