"""Hidden-effect study: for every case of ngcart.verification.hidden, does the loop find what was hidden, and
is it honest when the tissue's law has another form than any in the library?

In family (ngcart.verification.hidden.CASES, EXTRA_CASES): data from ngcart's own model with an effect in the
library's form.  Out of family (ngcart.verification.hidden.OUT_OF_FAMILY): data from the independent 1D
reference solver (ngcart.verification.reference1d) or from an effect the loop does not know.  For each case a
table row: the first move the diagnosis names, the moves accepted, rms/noise before -> after in
sample and held out (leave one run out), the worst parameter |z| (in family: |fitted - true| /
stderr of the recovered truth; out of family: the smallest |z| of an accepted new parameter
against its null), the verdict, whether the case passes (ngcart.verification.hidden.problems /
honesty_problems) and the wall time.  --controls adds the false-positive rate of the whole loop
on base-model data over --control-seeds seeds (improve adds anything, or does not end on noise);
--coloured adds the same count for base-model data with noise that is not white
(ngcart.verification.hidden.COLOURED_CONTROLS: AR(1) noise, a baseline drift, one run with AR(1) noise),
where "discrepancy" is also an honest answer (only an accepted move counts as wrong).

    python studies/hidden_effect_study.py [--only TEXT] [--skip TEXT] [--family in|out|all]
                                          [--seeds 1] [--controls] [--coloured] [--control-seeds 40]
                                          [--json out.json]
"""
from __future__ import annotations

from ngcart.cli.entry import own_process

own_process()  # one BLAS thread, as in the ngcart command (before numpy loads)

import argparse
import json
import sys
import time

import ngcart.physics.effects  # noqa: F401
from ngcart.verification.hidden import (
    CASES,
    COLOURED_CONTROLS,
    EXTRA_CASES,
    OUT_OF_FAMILY,
    false_positives,
    honesty_problems,
    problems,
    run_case,
)

HEADER = ("| case | first move named | moves accepted | rms/noise before -> after | held-out before -> after "
          "| worst parameter abs(z) | verdict | passes | wall |")


def _f(v):
    return "-" if v is None else f"{v:.2f}"


def row(r, case, out_of_family: bool) -> str:
    fails = honesty_problems(r, case) if out_of_family else problems(r, case)
    if out_of_family:
        worst = f"{r['weakest_z']:.1f} (weakest new)" if r["weakest_z"] is not None else "-"
    else:
        rec = r["recovery"]
        name = max(rec, key=lambda n: abs(rec[n]["z"])) if rec else None
        worst = f"{abs(rec[name]['z']):.2f} ({name})" if name else "-"
    moves = "; ".join(m for _, m in r["moves"]) or "none"
    return (f"| {case.name} | {r['first_move'] or '-'} | {moves} | {_f(r['before'])} -> {_f(r['after'])} | "
            f"{'>= ' if r['held_out_before_is_bound'] else ''}{_f(r['held_out_before'])} -> "
            f"{_f(r['held_out_after'])} | {worst} | {r['verdict']} | "
            f"{'yes' if not fails else 'NO: ' + '; '.join(fails)} | {r['wall_time']:.0f} s |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--family", choices=("in", "out", "all"), default="all")
    ap.add_argument("--controls", action="store_true")
    ap.add_argument("--coloured", action="store_true", help="controls with coloured noise")
    ap.add_argument("--control-seeds", type=int, default=40)
    ap.add_argument("--json", default=None)
    ap.add_argument("--log", action="store_true", help="print the loop's messages (stderr)")
    ap.add_argument("--only", default=None, help="run only the cases whose name contains this text")
    ap.add_argument("--skip", default=None, help="skip the cases whose name contains this text "
                                                 "(e.g. indentation: about an hour each)")
    args = ap.parse_args()
    log = (lambda m: print(m, file=sys.stderr, flush=True)) if args.log else None
    print(HEADER)
    print("|---|---|---|---|---|---|---|---|---|")
    todo = []
    if args.family in ("in", "all"):
        todo += [(c, False) for c in list(CASES.values()) + list(EXTRA_CASES.values())]
    if args.family in ("out", "all"):
        todo += [(c, True) for c in OUT_OF_FAMILY.values()]
    out = []
    for case, oof in todo:
        if (args.only and args.only not in case.name) or (args.skip and args.skip in case.name):
            continue
        for k in range(args.seeds):
            r = run_case(case, seed=case.seed + k, log=log)
            print(row(r, case, oof), flush=True)
            out.append({kk: v for kk, v in r.items() if kk != "improvement"})
    if args.controls:
        t0 = time.perf_counter()
        wrong = false_positives(range(100, 100 + args.control_seeds), log=print)
        n = args.control_seeds
        print(f"\nfalse-positive rate on base-model data (improve adds anything or does not end on "
              f"noise): {len(wrong)}/{n} = {len(wrong) / n:.1%} {wrong} ({time.perf_counter() - t0:.0f} s)")
        out.append({"false_positives": wrong, "repeats": n})
    if args.coloured:
        for name, case in COLOURED_CONTROLS.items():
            if args.only and args.only not in name and args.only != "NONE":
                continue
            t0 = time.perf_counter()
            n = args.control_seeds
            wrong = false_positives(range(100, 100 + n), case=case, verdicts=("noise", "discrepancy"), log=print)
            print(f"\n{name}: {len(wrong)}/{n} seeds accept a move {wrong} ({time.perf_counter() - t0:.0f} s)")
            out.append({"control": name, "wrong": wrong, "repeats": n})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2, default=float)


if __name__ == "__main__":
    main()
