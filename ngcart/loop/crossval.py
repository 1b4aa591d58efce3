"""Prediction of a run the fit has not seen: leave-one-run-out.

For every run i of a fitted experiment: the same model (structure, free parameters, noise) is
fitted to the other runs, started at the full-data optimum (a warm start: a few evaluations,
with the forward models of the full fit, so nothing is meshed or compiled again), and run i is
predicted with those parameters.  Its held-out misfit is chi2_i = sum((data_i - prediction_i)/sigma)^2;
the pooled figure is rms/noise = sqrt(sum chi2_i / sum n_i).  With tangent-linear
sensitivities the full fit's last evaluation (prediction and Jacobian of the kept runs at its
optimum) seeds each held-out fit, so its start is not solved again.  A model that captures physics
predicts another speed or amplitude; one that only absorbs misfit does not.

A lower bound without fits (:func:`held_out_bound`): with theta_f the full fit's optimum and
theta_i the held-out fit's (started at theta_f, so others_i(theta_i) <= others_i(theta_f)),
chi2_i(theta_i) = total(theta_i) - others_i(theta_i) >= total(theta_f) - others_i(theta_f) =
chi2_i(theta_f): a run left out is predicted no better than the full fit fits it.  The bound is
taken at BOUND_FRACTION of chi2_i(theta_f), the slack for a full fit stopped short of its
optimum and for the chi^2 noise of adaptive time steps (both far below 10 %).  The gate needs
the held-out error of the model *before* a move only to see that the move's is lower; when the
move's is below the bound, the fits of the model before it are not run.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ngcart.io.errors import CheckpointError, InputError, SolverError

#: evaluations of each warm-started held-out fit
MAX_NFEV = 12
#: the fraction of each run's chi^2 at the full fit taken as the bound on its held-out chi^2
BOUND_FRACTION = 0.9


@dataclass(eq=False)
class HeldOut:
    """Leave-one-run-out result: per run its held-out misfit and the parameters fitted without it."""

    runs: list = field(default_factory=list)   # dicts: name, n_points, chi2, rms_over_noise, values, error
    wall_time: float = 0.0
    bound: bool = False          # the figures are lower bounds (held_out_bound), not fits

    @property
    def chi2(self) -> float:
        return float(sum(r["chi2"] for r in self.runs))

    @property
    def n_points(self) -> int:
        return int(sum(r["n_points"] for r in self.runs))

    @property
    def rms_over_noise(self) -> float:
        return math.sqrt(self.chi2 / self.n_points) if self.n_points else math.nan

    def to_dict(self) -> dict:
        method = ("leave-one-run-out: each run predicted by the model fitted to the other runs "
                  f"(warm start at the full-data optimum, at most {MAX_NFEV} evaluations)")
        if self.bound:
            method = (f"a lower bound on the leave-one-run-out misfit: {BOUND_FRACTION:g} x each run's "
                      "chi^2 at the full fit (a run left out is predicted no better than the full fit "
                      "fits it); the held-out fits were not run, the bound decided the gate")
        return {"rms_over_noise": self.rms_over_noise, "chi2": self.chi2, "n_points": self.n_points,
                "lower_bound": self.bound, "runs": [{k: v for k, v in r.items()} for r in self.runs],
                "wall_time_s": self.wall_time, "method": method}

    def describe(self) -> str:
        """The pooled rms/noise as a report prints it (a bound with its sign)."""
        return (">= " if self.bound else "") + f"{self.rms_over_noise:.3f}"


def held_out_bound(fit) -> HeldOut | None:
    """A lower bound on :func:`leave_one_run_out` of ``fit`` from its own residual, no fit
    (module doc); None with fewer than two runs."""
    if len(fit.experiment.runs) < 2:
        return None
    out = HeldOut(bound=True)
    for run, res in zip(fit.experiment.runs, fit.residual):
        n = int(len(res))
        chi2 = BOUND_FRACTION * float(np.sum((res / fit.noise) ** 2))
        out.runs.append({"name": run.name, "n_points": n, "chi2": chi2,
                         "rms_over_noise": math.sqrt(chi2 / n) if n else math.nan})
    return out


def leave_one_run_out(fit, *, max_nfev: int = MAX_NFEV, log=None, reuse: bool = True,
                      **fit_kw) -> HeldOut | None:
    """Held-out misfit of every run of ``fit`` (a :class:`ngcart.loop.fitting.FitResult`); None with
    fewer than two runs (nothing to hold out); ``reuse``: seed each held-out fit with the full
    fit's evaluation at its optimum (module doc); ``fit_kw``: the held-out fits' stopping options
    (``gain_tol``, ``grid_span`` of :func:`ngcart.loop.fitting.fit`)."""
    from ngcart.loop.fitting import fit as fit_model
    nrun = len(fit.experiment.runs)
    if nrun < 2 or fit.bank is None:
        return None
    t0 = time.perf_counter()
    out = HeldOut()
    spec = fit.spec()
    for i, run in enumerate(fit.experiment.runs):
        others = [j for j in range(nrun) if j != i]
        sub = fit.bank.subset(others)
        n = int(len(fit.measured[i]))
        entry = {"name": run.name, "n_points": n}
        try:
            fi = fit_model(sub.experiment, spec, fit.free, noise=fit.noise, noise_source=fit.noise_source,
                           bank=sub, max_nfev=max_nfev, seed=fit.evaluation(others) if reuse else None,
                           own_grid=False, **fit_kw)
            one = fit.bank.subset([i]).get(fit.kinematics, fit.effects, fit.options)
            pred = one.predict(fi.values)[0]
            chi2 = float(np.sum(((fit.measured[i] - pred) / fit.noise) ** 2))
            entry.update(chi2=chi2, rms_over_noise=math.sqrt(chi2 / n),
                         values={k: fi.values[k] for k in fit.free}, nfev=fi.nfev)
        except CheckpointError:
            raise
        except (SolverError, InputError) as e:
            entry.update(chi2=math.inf, rms_over_noise=math.inf, error=str(e))
        out.runs.append(entry)
        if log:
            log(f"held out {run.name!r}: rms/noise {entry['rms_over_noise']:.3f}")
    out.wall_time = time.perf_counter() - t0
    return out
