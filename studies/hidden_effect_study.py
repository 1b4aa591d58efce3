"""Hidden-effect study: for every case of ngcart.hidden.CASES, does the loop find what was hidden?

For each case: synthetic data of a true model with hidden effect(s) (noise 5 mN or 2 mN, coarse
mesh, time tolerance 1e-5), the loop run from the base model, and a table row with the rank and
p-value of the hidden effect(s) in the first diagnosis, rms/noise before and after, the effects
added, the recovery of the true parameters (largest |fitted - true| / stderr) and the wall time.
EXTRA_CASES (harder, study only) follow the required ones.  With --seeds N every case is repeated over N noise seeds (pass rate).  --controls adds the
false-positive rate of the verdict on base-model data over --control-seeds seeds.

    python studies/hidden_effect_study.py [--seeds 1] [--only TEXT] [--controls] [--control-seeds 40]
                                          [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import time

import ngcart.effects  # noqa: F401
from ngcart.hidden import CASES, EXTRA_CASES, problems, run_case


def row(r, case):
    rank = ", ".join(f"{e}: {r['rank'][e]}" for e in case.expected)
    lg = max(r["log10_p"].values(), default=0.0)
    p = max(v for v in r["p_value"].values())
    p = f"{p:.1e}" if p > 0 else f"1e{lg:.0f}"
    zmax = max((abs(v["z"]) for v in r["recovery"].values()), default=float("nan"))
    worst = max(r["recovery"], key=lambda n: abs(r["recovery"][n]["z"]))
    return (f"| {case.name} | {rank} | {p} | {r['before']:.2f} -> {r['after']:.2f} | "
            f"{', '.join(r['added']) or '-'} | {zmax:.2f} ({worst}) | {r['wall_time']:.0f} s | "
            f"{'yes' if not problems(r, case) else 'NO: ' + '; '.join(problems(r, case))} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--controls", action="store_true")
    ap.add_argument("--control-seeds", type=int, default=40)
    ap.add_argument("--json", default=None)
    ap.add_argument("--only", default=None, help="run only the cases whose name contains this text")
    args = ap.parse_args()
    print("| case | rank of hidden effect(s) | largest p | rms/noise before -> after | added | "
          "max abs z (param) | wall | passes |")
    print("|---|---|---|---|---|---|---|---|")
    out = []
    for case in list(CASES.values()) + list(EXTRA_CASES.values()):
        if args.only and args.only not in case.name:
            continue
        for k in range(args.seeds):
            r = run_case(case, seed=case.seed + k)
            print(row(r, case), flush=True)
            out.append({kk: v for kk, v in r.items() if kk != "improvement"})
    if args.controls:
        from ngcart.diagnosis import diagnose
        from ngcart.fitting import fit
        from ngcart.hidden import HiddenCase, base_spec, experiment, synthetic
        from ngcart.sensitivity import ForwardBank
        base = HiddenCase("base model", experiment("confined-compression", (5.0, 50.0)), (),
                          dict(E=0.5, k0=0.02), dict(E=0.4, k0=0.03))
        t0, wrong = time.perf_counter(), []
        for seed in range(100, 100 + args.control_seeds):
            data = synthetic(base, seed=seed)
            dx = diagnose(fit(data, base_spec(base), bank=ForwardBank(data, base.options, rtol=base.rtol)))
            if dx.verdict != "noise":
                wrong.append((seed, dx.verdict, dx.effect))
        n = args.control_seeds
        print(f"\nfalse-positive rate on base-model data: {len(wrong)}/{n} = {len(wrong) / n:.1%} "
              f"{wrong} ({time.perf_counter() - t0:.0f} s)")
        out.append({"false_positives": wrong, "repeats": n})
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2, default=float)


if __name__ == "__main__":
    main()
