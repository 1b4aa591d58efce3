"""Fluid load support under a stationary and a sliding cylinder: the paper's Fig. 8-10 in ngcart.

The paper's conditions A-E (``ngcart.paper.conditions``; A homogeneous, B + depth-dependent modulus,
C = B + compaction effect on permeability, D = B + fibrils, E all three; finite strain, Table 1)
under its sliding test (``paper.sliding_experiment``): force control, 0.5 N/mm by a 1 s ramp, held
to t = 93 s, on a 1.5 mm x 25 mm plane-strain strip; the sliding run reciprocates the loaded
indenter at 4 mm/s over +-4 mm, 23 cycles from t = 1 s.  Two runs of the device per condition
(stationary, sliding); the fluid load support W_p/W is read

  (a) at the end of the 1 s ramp (t = 1 s, from the stationary run; the sliding run's ramp is the
      same and its value is printed as a check),
  (c) "at 92 s" stationary and (d) "at 92 s" sliding: 92 s after the ramp, t = 93 s, where the
      sliding indenter is back at the centre after 23 cycles, moving right (paper Sec. 3.3:
      "The time period of 92 s means that the indenter locates at the horizontal center of the
      tissue surface after 23 cycles").  The mean over the last cycle is printed too.

Next to every W_p/W the effective friction mu_eff = mu_eq [1 - (1 - phi) W_p/W]
(``ngcart.fem.outputs.effective_friction``, mu_eq = 0.2, phi = 0).  Outputs in ``--out``:
fls_bars.png (like Fig. 8), flow_fields.png (Darcy flux near the indenter at the end, like Fig. 9),
surface_seepage.png (seepage c_s p along the surface, like Fig. 10), fls_time.png, summary.json
(values with units, the claims table), summary.csv, and runs/<case>.json + .csv per run (a cache:
finished runs are not recomputed).  ``--resume`` continues killed runs from their checkpoints
(``ngcart.fem.longrun.run_long``, every 50 steps in checkpoints/).

The paper's claims checked (printed with the numbers they rest on):
  (a) at 1 s, B > A (the modulus distribution raises the fluid support) and D > B (fibrils do);
  (b) at 92 s stationary, C and E above A, B and D (compaction sustains the fluid support);
  (c) sliding raises the fluid support against stationary for every condition except C, and
      drastically for D (read here: D gains the most);
  (d) E is highest both stationary and sliding.
A claim whose deciding W_p/W differences lie within RESOLUTION (0.003, the slide's time-step
resolution) is printed "unresolved", with the side it leans to.

    python studies/sliding_load_support.py [--conditions ABCDE] [--modes stationary,sliding]
        [--cycles 23] [--hf 0.1] [--order 1] [--rtol 1e-3] [--out DIR] [--resume] [--quick]
        [--workers N | --scheduler ADDRESS]

``--workers N`` solves the runs (independent) in N local worker processes, ``--scheduler
ADDRESS`` on a Dask cluster (:mod:`ngcart.loop.executor`); the results are the same.
``--quick``: hf 0.3 mm, order 1, rtol 2e-2, half a second of sliding (0 -> +2 mm, t_end = 1.5 s); the
tests run it.  ``--t-end`` ends the runs earlier than 1 + 4 cycles s.
"""
from __future__ import annotations

from ngcart.cli.entry import own_process

own_process()  # one BLAS thread, as in the ngcart command (before numpy loads)

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from ngcart.fem.outputs import MU_EQ, PHI
from ngcart.io.errors import SolverError
from ngcart.io.results import write_atomic, write_json
from ngcart.paper import conditions as paper
from ngcart.loop.executor import add_executor_options, study_executor
from ngcart.paper.sliding import CYCLE, DT0, case_task, run_case  # noqa: F401 (study.run_case: tests)

ROOT = Path(__file__).resolve().parents[1]

MODES = ("stationary", "sliding")
DEFAULTS = dict(hf=0.1, order=1, rtol=1e-3, cycles=paper.SLIDING_CYCLES, dt0=1e-4)
#: quick: half a second of sliding, 0 -> +2 mm (t_end = 1.5 s; B at hf 0.3 fails at t = 1.92 s,
#: near the first reversal: "Newton did not converge ... last correction 1.44e-05")
QUICK = dict(hf=0.3, order=1, rtol=2e-2, cycles=1, dt0=1e-4, t_end=1.5)


# ----------------------------------------------------------------------------- claims

#: W_p/W differences below this do not decide a claim: the slide's time-step resolution
#: (slide_cfl 1 vs 0.25 moved W_p/W by 0.3 % on A; the defaults of 2026-12-25 moved D's by
#: 0.30 %: docs/indentation.md)
RESOLUTION = 3e-3


def _resolved(diffs) -> bool:
    """Whether the comparisons "d > 0" of a claim decide it beyond RESOLUTION: all hold by
    more than it, or one fails by more than it."""
    return all(d > RESOLUTION for d in diffs) or any(d < -RESOLUTION for d in diffs)


def claims(res: dict, t_end: float = 93.0) -> list[dict]:
    """The paper's four claims, each with its numbers and True/False (None: runs missing); read
    at the end of the runs, t_end (the paper's "92 s" is t = 93 s).  (c) and (d) are read over
    the sliding runs that exist (``missing`` names the others) as long as C, D and E ran.
    ``margin``: the smallest |difference| the claim rests on; ``resolved``: False where the
    comparisons that decide it lie within RESOLUTION (then neither yes nor NO is shown)."""
    def fls(cond, mode, when):
        r = res.get((cond, mode))
        return None if r is None else r["summary"][when]["fls"]

    out = []

    def add(cid, text, holds, numbers, missing=(), diffs=()):
        diffs = [float(d) for d in diffs] if holds is not None else []
        out.append({"claim": cid, "text": text, "holds": holds, "numbers": numbers,
                    "missing": list(missing),
                    "margin": min(map(abs, diffs)) if diffs else None,
                    "resolved": None if holds is None else _resolved(diffs)})

    a = {c: fls(c, "stationary", "ramp_end") for c in "ABD"}
    add("a", "at 1 s, B > A and D > B (modulus distribution and fibrils raise FLS)",
        None if None in a.values() else bool(a["B"] > a["A"] and a["D"] > a["B"]),
        {f"{c} 1 s": v for c, v in a.items()},
        diffs=() if None in a.values() else (a["B"] - a["A"], a["D"] - a["B"]))
    b = {c: fls(c, "stationary", "end") for c in "ABCDE"}
    add("b", f"at {t_end:g} s stationary, C and E above A, B, D (compaction sustains FLS)",
        None if None in b.values() else bool(min(b["C"], b["E"]) > max(b["A"], b["B"], b["D"])),
        {f"{c} stat": v for c, v in b.items()},
        diffs=() if None in b.values() else
        [b[c] - max(b["A"], b["B"], b["D"]) for c in "CE"])
    s = {c: fls(c, "sliding", "end") for c in "ABCDE"}
    gain = {c: (None if s[c] is None or b[c] is None else s[c] - b[c]) for c in "ABCDE"}
    # (c) and (d) are read over the conditions that ran (a failed run, e.g. B's slide, is named
    # in "missing"); they need C, D and E themselves
    ran = {c: g for c, g in gain.items() if g is not None}
    ok, dc = None, ()
    if all(c in ran for c in "CDE"):
        ok = bool(all(ran[c] > 0 for c in "ABDE" if c in ran) and ran["C"] <= 0
                  and ran["D"] == max(ran.values()))
        dc = [ran[c] for c in "ABDE" if c in ran] + [-ran["C"]] + \
            [ran["D"] - max(g for c, g in ran.items() if c != "D")]
    add("c", f"at {t_end:g} s sliding raises FLS vs stationary for all but C, drastically for D "
        "(D gains most)",
        ok, {f"{c} slide-stat": v for c, v in gain.items()}, missing=[c for c in "ABCDE" if c not in ran],
        diffs=dc)
    hs = None if None in b.values() else bool(b["E"] == max(b.values()))
    s_ran = {c: v for c, v in s.items() if v is not None}
    hm = None if s["E"] is None else bool(s["E"] == max(s_ran.values()))
    hd = None if hs is None or hm is None else bool(hs and hm)
    add("d", f"at {t_end:g} s E is highest both stationary and sliding", hd,
        {"E stat": b["E"], "max other stat": _max_other(b), "E slide": s["E"],
         "max other slide": _max_other(s)}, missing=[c for c in "ABCDE" if c not in s_ran],
        diffs=() if hd is None else (b["E"] - _max_other(b), s["E"] - _max_other(s)))
    return out


def _max_other(d):
    vals = [v for c, v in d.items() if c != "E" and v is not None]
    return max(vals) if vals else None


# ----------------------------------------------------------------------------- figures

def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def fig_bars(res, conds, path: Path, t_end: float, failed=None):
    """Fig. 8 of the paper: W and W_p per condition; ``failed``: "C mode" -> error of a run."""
    plt = _plt()
    panels = [("(a) end of the 1 s ramp", "stationary", "ramp_end"),
              (f"(c) stationary, {t_end - 1:g} s after the ramp", "stationary", "end"),
              (f"(d) sliding, {t_end - 1:g} s after the ramp", "sliding", "end")]
    fig, axes = plt.subplots(1, 3, figsize=(12, 4), sharey=True)
    for ax, (title, mode, when) in zip(axes, panels):
        xs = np.arange(len(conds))
        for i, c in enumerate(conds):
            r = res.get((c, mode))
            if r is None:
                ax.text(i, 0.02, "not run\n(failed)" if failed and f"{c} {mode}" in failed
                        else "not run", ha="center", va="bottom", fontsize=8, rotation=90)
                continue
            v = r["summary"][when]
            ax.bar(i, v["W_p"], color="tab:blue", label="fluid" if i == 0 else None)
            ax.bar(i, v["W"] - v["W_p"], bottom=v["W_p"], color="tab:gray",
                   label="solid" if i == 0 else None)
            ax.text(i, v["W"] * 1.01, f"{100 * v['fls']:.0f}%", ha="center", va="bottom")
        ax.set_xticks(xs, conds)
        ax.set_title(title, fontsize=10)
        ax.set_ylim(0, 0.6)
    axes[0].set_ylabel("load support (N/mm)")
    axes[0].legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _indenter(ax, snap):
    R, h, d, xc = snap["radius"], snap["thickness"], snap["depth"], snap["indenter_x"]
    th = np.linspace(-0.8, 0.8, 200)
    ax.plot(xc + R * np.sin(th), h + R - d - R * np.cos(th), "k-", lw=1)


def fig_flow(res, conds, path: Path):
    plt = _plt()
    snaps = {k: r["snapshots"][-1] for k, r in res.items() if r.get("snapshots")}
    if not snaps:
        return None
    modes = [m for m in MODES if any(k[1] == m for k in snaps)]
    wmax = max(np.max(np.hypot(s["grid"]["wx"], s["grid"]["wy"])) for s in snaps.values())
    fig, axes = plt.subplots(len(conds), len(modes), figsize=(6 * len(modes), 1.9 * len(conds)),
                             squeeze=False, sharex=True)
    for i, c in enumerate(conds):
        for j, m in enumerate(modes):
            ax = axes[i][j]
            s = snaps.get((c, m))
            if s is None:
                ax.set_axis_off()
                continue
            g = s["grid"]
            # one arrow scale for all panels (as in the paper's Fig. 9)
            ax.quiver(g["x"], g["y"], g["wx"], g["wy"], angles="xy", scale_units="xy",
                      scale=wmax / 0.25, width=0.002)
            _indenter(ax, s)
            ax.set_ylim(0, s["thickness"] + 0.3)
            ax.set_aspect("equal")
            fls = res[(c, m)]["summary"]["end"]["fls"]
            ax.set_title(f"{c} {m}, t = {s['time']:g} s, W_p/W = {100 * fls:.1f} %", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("x (mm, current)")
    fig.suptitle(f"Darcy flux near the indenter (longest arrow {wmax:.3g} mm/s = 0.25 mm)",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_seepage(res, conds, path: Path):
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), sharey=True)
    any_ = False
    for ax, m in zip(axes, MODES):
        for i, c in enumerate(conds):
            r = res.get((c, m))
            if r is None or not r.get("snapshots"):
                continue
            s = r["snapshots"][-1]["surface"]
            ax.plot(s["x"], s["seepage"], color=f"C{i}", label=c)
            any_ = True
        ax.axhline(0, color="k", lw=0.6)
        ax.set(xlabel="x (mm, current)", title=f"surface seepage at the end, {m}")
    axes[0].set_ylabel("outflow c_s p (mm/s; < 0 drawn in)")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path if any_ else None


def fig_time(res, conds, path: Path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    for i, c in enumerate(conds):
        for m, ls in zip(MODES, ("--", "-")):
            r = res.get((c, m))
            if r is not None:
                ax.plot(r["table"]["time"], r["table"]["fluid_load_support"], ls, color=f"C{i}",
                        lw=1, label=f"{c} {m}")
    ax.set(xlabel="time (s)", ylabel="fluid load support W_p/W", ylim=(0, 1))
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- tables

def _f(v, fmt="{:.4f}"):
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)


def print_tables(res, conds, t_end, out=print):
    out(f"\n### Fluid load support W_p/W [-] and effective friction mu_eff [-] "
        f"(mu_eq = {MU_EQ}, phi = {PHI})\n")
    out(f"| cond | effects | W_p/W 1 s | mu_eff 1 s | W_p/W 1 s (sliding run) | "
        f"W_p/W {t_end:g} s stat | mu_eff stat | W_p/W {t_end:g} s slide | mu_eff slide | "
        f"mean last cycle slide | depth stat [mm] | depth slide [mm] |")
    out("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for c in conds:
        st, sl = res.get((c, "stationary")), res.get((c, "sliding"))
        g = lambda r, w, k: None if r is None else r["summary"][w][k]  # noqa: E731
        out(f"| {c} | {'+'.join(paper.CONDITIONS[c]) or 'none'} | {_f(g(st, 'ramp_end', 'fls'))} | "
            f"{_f(g(st, 'ramp_end', 'mu_eff'))} | {_f(g(sl, 'ramp_end', 'fls'))} | "
            f"{_f(g(st, 'end', 'fls'))} | {_f(g(st, 'end', 'mu_eff'))} | "
            f"{_f(g(sl, 'end', 'fls'))} | {_f(g(sl, 'end', 'mu_eff'))} | "
            f"{_f(None if sl is None else sl['summary']['fls_mean_last_cycle'])} | "
            f"{_f(g(st, 'end', 'depth'))} | {_f(g(sl, 'end', 'depth'))} |")
    out("\n### Runs\n")
    out("| run | dofs | steps | Newton its | wall [s] | resumed | smallest J = det F (at t [s]) |")
    out("|---|---|---|---|---|---|---|")
    for (c, m), r in sorted(res.items()):
        J = r.get("min_J")          # runs cached before it was recorded have none
        where = "n/a" if J is None else f"{J:.3f} ({r.get('min_J_time', float('nan')):.3g})"
        out(f"| {c} {m} | {r['ndof']} | {r['steps']} | {r['newton_iterations']} | "
            f"{r['wall_time_s']:.0f} | {r['resumed']} | {where} |")


def print_claims(cl, out=print):
    out("\n### The paper's claims in ngcart\n")
    out("| claim | statement | holds | numbers (W_p/W [-]) |")
    out("|---|---|---|---|")
    for c in cl:
        nums = ", ".join(f"{k} {_f(v)}" for k, v in c["numbers"].items())
        holds = "not run" if c["holds"] is None else ("yes" if c["holds"] else "NO")
        if c["holds"] is not None and not c.get("resolved", True):
            holds = (f"unresolved (leans {holds}: margin {c['margin']:.1g} < resolution "
                     f"{RESOLUTION:g})")
        if c["holds"] is not None and c.get("missing"):
            holds += f" (without {', '.join(c['missing'])}: not run)"
        out(f"| ({c['claim']}) | {c['text']} | {holds} | {nums} |")


# ----------------------------------------------------------------------------- main

def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--conditions", default="ABCDE", help="subset of ABCDE (default all)")
    ap.add_argument("--modes", default="stationary,sliding",
                    help="comma list of stationary, sliding (default both)")
    ap.add_argument("--cycles", type=int, default=None,
                    help=f"sliding cycles of 4 s (default {DEFAULTS['cycles']}; t_end = 1 + 4 cycles)")
    ap.add_argument("--t-end", type=float, default=None, dest="t_end",
                    help="end of the runs, s (default 1 + 4 cycles; quick 3)")
    ap.add_argument("--hf", type=float, default=None,
                    help=f"element size under the indenter, mm (default {DEFAULTS['hf']})")
    ap.add_argument("--order", type=int, default=None, help="Taylor-Hood k (default 1)")
    ap.add_argument("--rtol", type=float, default=None, help="time-step tolerance (default 1e-3)")
    ap.add_argument("--dt0", type=float, default=None,
                    help=f"first time step, s (default {DT0:g}; 0: the stepper's default)")
    ap.add_argument("--out", type=Path, default=ROOT / "studies" / "output" / "sliding_load_support")
    ap.add_argument("--resume", action="store_true",
                    help="continue killed runs from their checkpoints in OUT/checkpoints")
    ap.add_argument("--quick", action="store_true", help="coarse mesh, loose tolerance, 1 cycle")
    ap.add_argument("--no-progress", action="store_true", help="no progress bars")
    ap.add_argument("--jit", action="store_true",
                    help="compile the integrands to machine code: ~10 s of compiler time for a "
                         "new model (precompiled header), ~2 s once compiled (object cache), "
                         "then about 2x faster (use for the 92 s runs)")
    add_executor_options(ap)
    args = ap.parse_args(argv)
    base = QUICK if args.quick else DEFAULTS
    settings = {k: (getattr(args, k) if getattr(args, k) is not None else base[k])
                for k in ("hf", "order", "rtol", "cycles", "dt0")}
    settings["hf"], settings["rtol"] = float(settings["hf"]), float(settings["rtol"])
    settings["dt0"] = float(settings["dt0"]) or None
    t_end = args.t_end if args.t_end is not None else base.get("t_end")
    if t_end is not None:
        if not t_end > paper.SLIDING_RAMP:
            ap.error("--t-end must be after the 1 s ramp")
        settings["t_end"] = float(t_end)
    conds = [c for c in args.conditions.upper() if c in paper.CONDITIONS]
    if not conds or len(conds) != len(args.conditions.replace(",", "")):
        ap.error(f"--conditions {args.conditions!r}: use letters of ABCDE")
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    if not modes or any(m not in MODES for m in modes):
        ap.error(f"--modes {args.modes!r}: use stationary and/or sliding")
    if settings["cycles"] < 1:
        ap.error("--cycles must be >= 1")
    return args, settings, conds, modes


def main(argv=None) -> int:
    args, settings, conds, modes = parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    t_end = settings.get("t_end") or paper.SLIDING_RAMP + CYCLE * settings["cycles"]
    print(f"settings: {settings} (t_end = {t_end:g} s), conditions {''.join(conds)}, "
          f"modes {', '.join(modes)}, out {out}")
    res, failures = {}, {}
    cases = [(c, m) for c in conds for m in modes]
    with study_executor(args.workers, args.scheduler) as ex:
        # progress bars only when the runs go one after the other here
        bars = not args.no_progress and ex.kind == "serial"
        tasks = [dict(cond=c, mode=m, settings=settings, out=out, resume=args.resume,
                      progress=bars, jit=args.jit) for c, m in cases]
        for i, data, err in ex.as_completed(case_task, tasks):
            c, m = cases[i]
            if isinstance(err, SolverError):  # report it, run the others; claims needing it: n/a
                failures[f"{c} {m}"] = str(err)
                print(f"  {c} {m}: FAILED: {err}")
            elif err is not None:
                raise err
            else:
                res[(c, m)] = data
    res = {k: res[k] for k in cases if k in res}
    print_tables(res, conds, t_end)
    cl = claims(res, t_end)
    print_claims(cl)
    for run, why in failures.items():
        print(f"failed run (its claims read 'not run'): {run}: {why}")
    files = [fig_bars(res, conds, out / "fls_bars.png", t_end, failures),
             fig_flow(res, conds, out / "flow_fields.png"),
             fig_seepage(res, conds, out / "surface_seepage.png"),
             fig_time(res, conds, out / "fls_time.png")]
    rows = []
    for (c, m), r in sorted(res.items()):
        s = r["summary"]
        rows.append({"condition": c, "mode": m, "effects": r["effects"],
                     "fls_ramp_end": s["ramp_end"]["fls"], "mu_eff_ramp_end": s["ramp_end"]["mu_eff"],
                     "W_ramp_end": s["ramp_end"]["W"], "W_p_ramp_end": s["ramp_end"]["W_p"],
                     "t_end": s["end"]["time"], "fls_end": s["end"]["fls"],
                     "mu_eff_end": s["end"]["mu_eff"], "W_end": s["end"]["W"],
                     "W_p_end": s["end"]["W_p"], "depth_end": s["end"]["depth"],
                     "fls_mean_last_cycle": s["fls_mean_last_cycle"], "ndof": r["ndof"],
                     "steps": r["steps"], "wall_time_s": r["wall_time_s"]})
    units = {"fls_ramp_end": "-", "mu_eff_ramp_end": "-", "W_ramp_end": "N/mm",
             "W_p_ramp_end": "N/mm", "t_end": "s", "fls_end": "-", "mu_eff_end": "-",
             "W_end": "N/mm", "W_p_end": "N/mm", "depth_end": "mm", "fls_mean_last_cycle": "-",
             "ndof": "-", "steps": "-", "wall_time_s": "s"}
    summary = {"study": "sliding_load_support", "quick": args.quick, "settings": settings,
               "settings_units": {"hf": "mm", "order": "-", "rtol": "-", "cycles": "-", "dt0": "s"},
               "t_end": t_end, "effective_friction": {"mu_eq": MU_EQ, "phi": PHI},
               "parameters": {c: paper.condition_spec(c).parameters for c in conds},
               "parameter_units": _param_units(conds), "units": units, "rows": rows,
               "claims": cl, "failed_runs": failures}
    files.append(write_json(out / "summary.json", summary))
    cols = list(units)
    lines = ["condition,mode," + ",".join(f"{k} [{units[k]}]" for k in cols)]
    lines += [f"{r['condition']},{r['mode']}," + ",".join(repr(r[k]) for k in cols) for r in rows]
    files.append(write_atomic(out / "summary.csv", "\n".join(lines) + "\n"))
    for f in files:
        if f is not None:
            print(f"wrote {f}")
    return 1 if failures else 0


def _param_units(conds):
    from ngcart.physics.modelfile import registry_catalog
    units = {}
    for c in conds:
        for n, p in registry_catalog(paper.CONDITIONS[c]).items():
            units[n] = p.unit
    return units


if __name__ == "__main__":
    sys.exit(main())
