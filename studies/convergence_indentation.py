"""Convergence of the indentation observables: mesh size under the indenter, order, time tolerance.

Two cases (``ngcart.paper.conditions`` set-ups, plane strain, R = 5 mm, thickness 1.5 mm):

* stationary -- condition E (Table 1 model), displacement control, 10 % (0.15 mm) in 2 s (the
  fastest ramp of ``paper.speeds_experiment``), held to ``--hold-to`` s (default 20): peak force
  [N/mm], fluid load support W_p/W at the peak [-], force at the end [N/mm];
* sliding -- ``--sliding-condition`` (default E), force control 0.5 N/mm (1 s ramp) and
  ``--cycles`` reciprocating cycles (default 2: a few cycles, not the paper's 23; t_end = 1 + 4
  cycles s): W_p/W at the end of the ramp, at the end and averaged over the last cycle [-],
  indenter depth at the end [mm].

Sweeps, each about the base point (hf = 0.1 mm, order 1, rtol = 1e-3): hf under the indenter
(``--hf-levels``), Taylor-Hood order k (``--orders``), time-step tolerance rtol (``--rtols``).
For a sweep of three or more levels the observed order p and the extrapolated value are
Richardson's (q = q* + C x^p, solved for p from the last three levels; x = hf or rtol); when the
differences do not decrease monotonically the finest level is the reference.  Printed per
quantity: the values, the error of every level against the reference, p, and the resolution
needed for 1 % accuracy, x_1% = (0.01 |q*| / |C|)^(1/p) (or "finest within 1 %" / "not reached").

Every distinct level is solved once (``--workers N``: in N local worker processes,
``--scheduler ADDRESS``: on a Dask cluster; serial by default, same results) and cached in
``--out``/runs/<key>.json (re-running recomputes nothing finished);
summary.json has the tables with units.

    python studies/convergence_indentation.py [--cases stationary,sliding] [--quick] [--out DIR]
    python studies/convergence_indentation.py --cases sliding --cycles 1 --hf-levels 0.4,0.3,0.2 \
        --base-hf 0.2 --jit          # the sliding case at affordable resolutions

``--quick``: coarse levels (stationary: E held to 4 s at hf 0.5/0.35/0.25, rtol 5e-2/2e-2/1e-2;
sliding: condition A -- the fibril models fail at the first force-controlled step on such coarse
meshes -- over 1 s of sliding at hf 0.4/0.3/0.2), order sweep 1, 2; the tests run it.
"""
from __future__ import annotations

from ngcart.cli.entry import own_process

own_process()  # one BLAS thread, as in the ngcart command (before numpy loads)

import argparse
import json
import math
import sys
from pathlib import Path

from ngcart.io.results import write_json
from ngcart.loop.executor import add_executor_options, study_executor
from ngcart.paper import conditions as paper
from ngcart.paper import sliding
from ngcart.paper.levels import RUNNERS, level_task
from ngcart.verification.convergence import richardson

ROOT = Path(__file__).resolve().parents[1]

BASE = dict(hf=0.1, order=1, rtol=1e-3)
FULL = {"stationary": dict(hf_levels=(0.2, 0.1, 0.05), orders=(1, 2), rtols=(1e-2, 3e-3, 1e-3, 3e-4),
                           hold_to=20.0, condition="E"),
        "sliding": dict(hf_levels=(0.2, 0.1, 0.05), orders=(1, 2), rtols=(1e-2, 3e-3, 1e-3),
                        cycles=2, t_end=None, condition="E")}
QUICK = {"stationary": dict(hf_levels=(0.5, 0.35, 0.25), orders=(1, 2), rtols=(5e-2, 2e-2, 1e-2),
                            hold_to=4.0, condition="E", base=dict(hf=0.35, order=1, rtol=2e-2)),
         "sliding": dict(hf_levels=(0.4, 0.3, 0.2), orders=(1, 2), rtols=(5e-2, 2e-2, 1e-2),
                         cycles=1, t_end=2.0, condition="A", base=dict(hf=0.3, order=1, rtol=2e-2))}
QUANTITIES = {"stationary": [("peak_force", "N/mm"), ("fls_at_peak", "-"), ("final_force", "N/mm")],
              "sliding": [("fls_ramp_end", "-"), ("fls_end", "-"), ("fls_mean_last_cycle", "-"),
                          ("depth_end", "mm")]}


# ----------------------------------------------------------------------------- analysis

def analyse(levels, values, *, extrapolate=True):
    """Reference (Richardson or finest), errors per level, p and the 1 % resolution."""
    x = [float(v) for v in levels]
    q = [float(v) for v in values]
    rich = richardson(x, q) if extrapolate else None
    if rich is not None:
        ref, p, C = rich
        kind = "Richardson"
        need = (0.01 * abs(ref) / abs(C)) ** (1 / p) if C != 0 else math.inf
    else:
        ref, p, C, kind, need = q[-1], None, None, "finest", None
    err = [abs(v - ref) / abs(ref) if ref else math.nan for v in q]
    if need is None:
        # without a model of the error: is the finest level within 1 % of the one before?
        if len(q) < 2:
            need_text = "one level only"
        elif abs(q[-1] - q[-2]) <= 0.01 * abs(q[-1]):
            need_text = "finest within 1 % of previous"
        else:
            need_text = "not reached (refine further)"
    else:
        need_text = f"{need:.3g}"
    return {"levels": x, "values": q, "reference": ref, "reference_kind": kind, "p": p,
            "errors": err, "x_for_1pct": need, "x_for_1pct_text": need_text}


def sweeps_for(case: str, cfg: dict, base: dict):
    """(sweep name, level values, settings per level)."""
    common = {k: v for k, v in cfg.items() if k in ("hold_to", "cycles", "t_end", "condition")}
    common["dt0"] = sliding.DT0
    out = []
    out.append(("hf", list(cfg["hf_levels"]),
                [dict(common, hf=float(h), order=base["order"], rtol=base["rtol"])
                 for h in cfg["hf_levels"]]))
    out.append(("order", list(cfg["orders"]),
                [dict(common, hf=base["hf"], order=int(k), rtol=base["rtol"]) for k in cfg["orders"]]))
    out.append(("rtol", list(cfg["rtols"]),
                [dict(common, hf=base["hf"], order=base["order"], rtol=float(r)) for r in cfg["rtols"]]))
    return out


def print_case(case, tables, out=print):
    for sweep, rows in tables.items():
        out(f"\n### {case}: sweep of {sweep}\n")
        qnames = [q for q, _ in QUANTITIES[case]]
        head = " | ".join(f"{q} [{u}]" for q, u in QUANTITIES[case])
        out(f"| {sweep} | dofs | steps | wall [s] | {head} |")
        out("|---|---|---|---|" + "---|" * len(qnames))
        an = rows["analysis"]
        for i, run in enumerate(rows["runs"]):
            cells = " | ".join(f"{an[q]['values'][i]:.5g} ({100 * an[q]['errors'][i]:.2g} %)"
                               for q in qnames)
            out(f"| {an[qnames[0]]['levels'][i]:g} | {run['ndof']} | {run['steps']} | "
                f"{run['wall_time_s']:.0f} | {cells} |")
        out("| **reference** | | | | " + " | ".join(
            f"{an[q]['reference']:.5g} ({an[q]['reference_kind']}"
            + (f", p = {an[q]['p']:.2f}" if an[q]['p'] else "") + ")" for q in qnames) + " |")
        out(f"| **{sweep} for 1 %** | | | | "
            + " | ".join(an[q]["x_for_1pct_text"] for q in qnames) + " |")
        out("\n(in brackets: relative error against the reference)")


def _level_key(settings: dict) -> str:
    return json.dumps(settings, sort_keys=True)


def solve_levels(case: str, settings: list, out: Path, args) -> dict:
    """Every distinct level once (the sweeps share their base point), through the executor of
    --workers / --scheduler (serial by default): level key -> result."""
    todo = list({_level_key(s): s for s in settings}.values())
    tasks = [(case, s, str(out), args.jit) for s in todo]
    with study_executor(args.workers, args.scheduler) as ex:
        results = ex.map(level_task, tasks)
    return {_level_key(s): r for s, r in zip(todo, results)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", default="stationary,sliding")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--hf-levels", type=str, default=None, help="comma list, mm, coarse to fine")
    ap.add_argument("--orders", type=str, default=None, help="comma list")
    ap.add_argument("--rtols", type=str, default=None, help="comma list, loose to tight")
    ap.add_argument("--hold-to", type=float, default=None, dest="hold_to")
    ap.add_argument("--cycles", type=int, default=None)
    ap.add_argument("--sliding-condition", default=None)
    ap.add_argument("--base-hf", type=float, default=None, dest="base_hf",
                    help="hf (mm) of the order and rtol sweeps (default 0.1; e.g. coarser for sliding)")
    ap.add_argument("--jit", action="store_true",
                    help="machine-code integrands (~10 s of compiler for a new model with "
                         "the precompiled header, ~2 s from the object cache; same results)")
    ap.add_argument("--out", type=Path, default=ROOT / "studies" / "output" / "convergence_indentation")
    add_executor_options(ap)
    args = ap.parse_args(argv)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    if not cases or any(c not in RUNNERS for c in cases):
        ap.error("--cases: stationary and/or sliding")
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    summary = {"study": "convergence_indentation", "quick": args.quick, "cases": {},
               "units": {"hf": "mm", "order": "-", "rtol": "-", "hold_to": "s", "t_end": "s",
                         **{q: u for c in QUANTITIES.values() for q, u in c}}}
    for case in cases:
        cfg = dict((QUICK if args.quick else FULL)[case])
        base = dict(cfg.pop("base", BASE))
        if args.base_hf is not None:
            base["hf"] = args.base_hf
        if args.hf_levels:
            cfg["hf_levels"] = tuple(float(v) for v in args.hf_levels.split(","))
        if args.orders:
            cfg["orders"] = tuple(int(v) for v in args.orders.split(","))
        if args.rtols:
            cfg["rtols"] = tuple(float(v) for v in args.rtols.split(","))
        if args.hold_to is not None and case == "stationary":
            cfg["hold_to"] = args.hold_to
        if args.cycles is not None and case == "sliding":
            cfg["cycles"], cfg["t_end"] = args.cycles, None
        if args.sliding_condition and case == "sliding":
            cfg["condition"] = paper._check(args.sliding_condition)
        print(f"{case}: {cfg}, base {base}")
        sweeps = sweeps_for(case, cfg, base)
        done = solve_levels(case, [s for _, _, settings in sweeps for s in settings], out, args)
        tables = {}
        for sweep, levels, settings in sweeps:
            runs = [done[_level_key(s)] for s in settings]
            an = {q: analyse(levels, [r["values"][q] for r in runs], extrapolate=sweep != "order")
                  for q, _ in QUANTITIES[case]}
            tables[sweep] = {"runs": runs, "analysis": an}
        print_case(case, tables)
        summary["cases"][case] = {"config": {k: v for k, v in cfg.items()}, "base": base,
                                  "sweeps": tables}
    path = write_json(out / "summary.json", summary)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
