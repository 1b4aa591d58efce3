"""Tight verification against the closed forms: max error over the whole curve <= 1e-3 of the peak.

Each case (ngcart.verification) is run at the coarse test settings and at tight settings; the
table gives the max error over every accepted time step, the error away from the first 0.1 s
after each jump of the loading rate (where the drained surface has a sqrt(t) boundary layer),
steps, dofs and wall time.

    python studies/verification.py
"""
from __future__ import annotations

import argparse

import numpy as np

from ngcart.setups import MeshOptions
from ngcart.verification import CASES, run_case

SETTINGS = {
    "coarse (tests)": ({}, MeshOptions(order=2), 1e-3),
    "tight": ({"confined-ramp": MeshOptions(order=3, layers=24, grading=100.0),
               "confined-creep": MeshOptions(order=3, layers=24, grading=100.0)},
              MeshOptions(order=2, maxh=0.2), 1e-5),
}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.parse_args(argv)
    print(f"{'case':26s} {'settings':15s} {'k':>2s} {'dofs':>5s} {'steps':>5s} {'wall[s]':>7s} "
          f"{'max err/peak':>12s} {'away from jumps':>15s}")
    out = {}
    for label, (special, default, rtol) in SETTINGS.items():
        for name, make in CASES.items():
            opts = special.get(name, default)
            res = run_case(make(), opts, rtol=rtol)
            t = res.trajectory.time
            away = (t > 0.1) & (np.abs(t - 2.0) > 0.1)
            err_away = np.max(np.abs(res.observed - res.exact)[away]) / np.max(np.abs(res.exact))
            s = res.stats
            print(f"{name:26s} {label:15s} {opts.order:2d} {s['dofs']:5d} {s['steps']:5d} "
                  f"{s['wall_time']:7.2f} {res.max_error:12.2e} {err_away:15.2e}")
            out[(name, label)] = res.max_error
    return out


if __name__ == "__main__":
    main()
