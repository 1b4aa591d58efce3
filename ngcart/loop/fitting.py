"""Least-squares identification of model parameters over all runs of an experiment at once.

    result = fit(experiment, model)          # model: ModelSpec or Biphasic; free from [fit] free
    print(result.report())                   # values +- stderr, correlations, chi2, AIC/BIC
    result.write(out_dir)                    # fit.json, fitted_model.toml, fit_<run>.png

Objective: chi^2 = sum_runs sum_i ((prediction_i - measured_i) / sigma)^2 with sigma the noise of
the observable (force under displacement control, displacement under force control), minimised
by ``scipy.optimize.least_squares`` (trust-region reflective, bounds from the parameters'
physical ranges) in the parameter space of :class:`ngcart.loop.sensitivity.Space` (log for E, k0);
a tangent-linear fit with a Gauss-Newton stop (``gain_tol``, the loop's fits) by the structured
secant trust region of :mod:`ngcart.loop.secant` instead (``FitResult.optimizer``).
The residuals, their Jacobian (tangent-linear when the model supports it, else finite
differences on frozen grids, updated by Broyden's formula between exact ones) and the cache
are :class:`ngcart.loop.objective.Objective`.  A parameter set where the solver fails returns
non-finite residuals: the optimiser then steps back (shrinks its trust region) and the event is
logged in ``FitResult.log``.  A trial point whose solution leaves the model's validity
(UnphysicalStateWarning, e.g. closed pores) is noted once in the log; the warning itself is
raised only when the optimum does so too.

Standard errors, correlations and the identifiability verdict come from the final Jacobian
(:mod:`ngcart.loop.covariance`): covariance (J^T J)^-1 of the sigma-weighted Jacobian in theta,
times max(1, reduced chi^2), plus the spread of a preload's tare, mapped to values by the delta
method; parameters at a bound get no standard error.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ngcart.experiment.noise import estimate_noise
from ngcart.fem.setups import MeshOptions
from ngcart.io.errors import InputError, UnphysicalStateWarning
from ngcart.io.tomlio import closest
from ngcart.loop.covariance import GAMMA_GOOD, GAMMA_POOR, at_bounds, covariance, identifiability
from ngcart.loop.objective import Broyden, Evaluation, ExactJacobian, Objective, fmt_values, gauss_newton_gain
from ngcart.loop.optimiser import TRF, end_point, minimise, start_point
from ngcart.loop.sensitivity import ForwardBank, Space
from ngcart.loop.stats import information_criteria
from ngcart.physics.model import Biphasic, catalog
from ngcart.physics.modelfile import ModelSpec


def structure(model):
    """(kinematics, effects, values, free, options) of a ModelSpec or a Biphasic (free: None)."""
    if isinstance(model, ModelSpec):
        return (model.kinematics, tuple(model.effects), dict(model.parameters), model.free,
                dict(model.options or {}))
    if isinstance(model, Biphasic):
        return model.kinematics, model.effect_names, model.values, None, model.options
    raise TypeError(f"model must be a ModelSpec or a Biphasic, not {type(model).__name__}")


def default_free(params: dict) -> tuple[str, ...]:
    """Every parameter that is not fixed (e.g. nu is fixed)."""
    return tuple(n for n, p in params.items() if not p.fixed)


def check_data(experiment):
    """Every run must carry measured data: a fit compares predictions with it."""
    missing = [r.name for r in experiment.runs if r.data is None]
    if missing:
        raise InputError(f"run {missing[0]!r} has no measured data (only a program), so there is "
                         "nothing to fit", file=str(experiment.path) if experiment.path else None,
                         where="[[runs]]", fix="give the run data = \"file.csv\" or remove it")
    for r in experiment.runs:
        if r.data.time.size < 3:
            raise InputError(f"run {r.name!r} has only {r.data.time.size} samples", fix="give more rows")


def noise_level(experiment, measured, given=None) -> tuple[float, str]:
    """(sigma of the observable, how it was obtained)."""
    if given is not None:
        return float(given), "given by the caller"
    data = [r.data for r in experiment.runs]
    block = max(d.block for d in data)
    if experiment.test.control == "displacement" and experiment.noise is not None:
        if block > 1:        # the file's noise is per raw sample; the fit sees block averages
            return (float(experiment.noise) / math.sqrt(block),
                    f"from the experiment file's noise / sqrt({block}) (block averages of {block} samples)")
        return float(experiment.noise), "from the experiment file's noise"
    if block > 1 and all(d.noise is not None for d in data):
        m = np.array([d.time.size for d in data], float)
        sigma = float(np.sqrt(np.sum(m * np.array([d.noise for d in data]) ** 2) / np.sum(m)))
        if sigma > 0:
            return sigma, (f"estimated on the raw records before block averaging (1.4826 x median "
                           f"absolute deviation of the local deviations), / sqrt({block}) for the "
                           f"block averages of {block} samples")
    curves = [(r.data.time, y) for r, y in zip(experiment.runs, measured)]
    sigma, how = estimate_noise(curves)
    if experiment.test.control == "force" and experiment.noise is not None:
        how += "; the file's noise is a force noise, but under force control the displacement is fitted"
    if not sigma > 0:
        raise InputError("the noise estimated from the data is zero (the curves are perfectly smooth)",
                         file=str(experiment.path) if experiment.path else None, where="noise",
                         fix='give the force noise in the experiment file, e.g. noise = "0.005 N"')
    return sigma, how


def write_record(out, json_name: str, data: dict, model_name: str, spec: ModelSpec):
    """``data`` as ``out/json_name`` and ``spec`` as the model file ``out/model_name`` (``out``
    created); returns ``out`` as a Path.  What a fit and the loop write first."""
    from pathlib import Path

    from ngcart.io.results import write_json
    from ngcart.physics.modelfile import write_model
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / json_name, data)
    write_model(spec, out / model_name, catalog)
    return out


@dataclass(eq=False)
class FitResult:
    """A fitted model with everything needed to judge it.  Arrays are per run (``runs`` order)."""

    experiment: object
    kinematics: str
    effects: tuple
    values: dict                 # all parameter values (internal units) at the optimum
    free: tuple
    stderr: dict                 # name -> stderr (None at a bound)
    at_bound: dict
    start: dict
    correlation: np.ndarray      # free parameters, order of ``free``
    noise: float
    noise_source: str
    observable: str
    unit: str
    times: list
    measured: list
    prediction: list
    jacobian: np.ndarray         # sigma-weighted d prediction / d theta, runs stacked (n, len(free))
    space: Space
    chi2: float
    n_points: int
    aic: float
    bic: float
    identifiability: dict
    stderr_scale: float
    success: bool
    message: str
    nfev: int
    njev: int
    wall_time: float
    log: list = field(default_factory=list)
    grids: list = field(default_factory=list)   # the adaptive time grids of the runs at the optimum
    sensitivity: str = ""
    bank: ForwardBank | None = None
    options: dict = field(default_factory=dict)   # effect name -> its options (e.g. its form)
    gain: float | None = None    # the chi^2 drop a Gauss-Newton step at the optimum predicts
    optimizer: str = TRF         # the minimiser that found it

    # -- derived -----------------------------------------------------------------------------
    @property
    def runs(self) -> list[str]:
        return [r.name for r in self.experiment.runs]

    @property
    def residual(self) -> list:
        """measured - predicted per run (observable units)."""
        return [m - p for m, p in zip(self.measured, self.prediction)]

    @property
    def weighted_residual(self) -> np.ndarray:
        """(measured - predicted) / sigma, runs stacked."""
        return np.concatenate(self.residual) / self.noise

    @property
    def rms(self) -> float:
        return math.sqrt(self.chi2 / self.n_points) * self.noise

    @property
    def rms_over_noise(self) -> float:
        return math.sqrt(self.chi2 / self.n_points)

    @property
    def params(self) -> dict:
        return catalog(self.effects, self.options)

    def forward(self, effects=None, options=None):
        """The bank's forward model of this fit's kinematics with ``effects`` and ``options``
        (default: the fit's), its time grids set to the fit's at the optimum: what replays and
        difference quotients around the fit solve on (the bank's model is shared, not copied)."""
        fm = self.bank.get(self.kinematics, self.effects if effects is None else effects,
                           self.options if options is None else options)
        fm.grids = [None if g is None else g.copy() for g in self.grids]
        return fm

    def evaluation(self, indices=None) -> Evaluation:
        """The fit's last evaluation (at the optimum) of the runs ``indices`` (default all): what
        seeds a fit of those runs started here (:class:`ngcart.loop.objective.Evaluation`)."""
        indices = range(len(self.times)) if indices is None else indices
        jv = self.jacobian * self.noise / self.space.dvalue_dtheta(self.values)
        per_run = np.split(jv, np.cumsum([len(t) for t in self.times])[:-1])
        return Evaluation(dict(self.values), tuple(self.free), [self.prediction[i] for i in indices],
                          [per_run[i] for i in indices], [self.grids[i] for i in indices])

    def spec(self, free=None) -> ModelSpec:
        return ModelSpec(self.kinematics, tuple(self.effects), dict(self.values),
                         tuple(free or self.free), options=dict(self.options))

    # -- output ------------------------------------------------------------------------------
    def parameters_dict(self) -> dict:
        cat = self.params
        return {n: {"value": self.values[n], "stderr": self.stderr.get(n), "unit": cat[n].unit,
                    "at_bound": self.at_bound.get(n, False), "free": n in self.free,
                    "start": self.start.get(n)} for n in self.values}

    def to_dict(self) -> dict:
        return {
            "experiment": {"name": self.experiment.name, "file": self.experiment.path,
                           "kind": self.experiment.test.kind, "control": self.experiment.test.control},
            "model": {"kinematics": self.kinematics, "effects": list(self.effects),
                      **({"options": self.options} if self.options else {})},
            "free": list(self.free),
            "parameters": self.parameters_dict(),
            "correlation": {"order": list(self.free), "matrix": self.correlation},
            "identifiability": self.identifiability,
            "noise": {"sigma": self.noise, "unit": self.unit, "observable": self.observable,
                      "source": self.noise_source},
            "rms": self.rms, "rms_over_noise": self.rms_over_noise, "chi2": self.chi2,
            "aic": self.aic, "bic": self.bic, "n_points": self.n_points,
            "criteria": "Gaussian likelihood with the noise sigma known: AIC = chi2 + 2 p, "
                        "BIC = chi2 + p ln n (p = free parameters)",
            "stderr_scale": self.stderr_scale,
            "runs": [{"name": name, "n_points": int(len(t)),
                      "rms_over_noise": float(np.sqrt(np.mean(((m - p) / self.noise) ** 2)))}
                     for name, t, m, p in zip(self.runs, self.times, self.measured, self.prediction)],
            "optimizer": {"method": self.optimizer, "success": self.success,
                          "message": self.message, "nfev": self.nfev, "njev": self.njev,
                          "sensitivities": self.sensitivity,
                          "gauss_newton_gain": self.gain, "wall_time_s": self.wall_time},
            "log": list(self.log),
            **({"resolution": self.bank.resolution} if self.bank is not None
               and self.bank.resolution else {}),
        }

    def report(self) -> str:
        """lmfit-style text report."""
        cat = self.params
        lines = [f"[[Fit]] {self.experiment.name}: {self.kinematics} strain, effects "
                 f"{list(self.effects) or 'none'}",
                 f"    runs = {len(self.runs)}, data points = {self.n_points}, free = {len(self.free)}, "
                 f"function evals = {self.nfev}, {'converged' if self.success else 'NOT converged'}",
                 f"    noise sigma = {self.noise:.4g} {self.unit} ({self.noise_source})",
                 f"    rms = {self.rms:.4g} {self.unit},  rms/noise = {self.rms_over_noise:.3f}",
                 f"    chi2 = {self.chi2:.1f},  AIC = {self.aic:.1f},  BIC = {self.bic:.1f}",
                 "[[Parameters]]"]
        for n, v in self.values.items():
            unit = cat[n].unit
            if n in self.free:
                se = self.stderr.get(n)
                tail = (f" +/- {se:.3g} ({100 * se / abs(v):.1f} %)" if se is not None and v
                        else " +/- " + (f"{se:.3g}" if se is not None else "n/a"))
                tail += "  (at bound)" if self.at_bound.get(n) else ""
                lines.append(f"    {n:>10} = {v:.5g}{tail} {unit}   (start {self.start[n]:.4g})")
            else:
                lines.append(f"    {n:>10} = {v:.5g} {unit}   (fixed)")
        if len(self.free) > 1:
            lines.append("[[Correlations]] (|c| > 0.1)")
            pairs = [(abs(self.correlation[i, j]), self.free[i], self.free[j], self.correlation[i, j])
                     for i in range(len(self.free)) for j in range(i + 1, len(self.free))]
            for a, x, y, c in sorted(pairs, reverse=True):
                if a > 0.1 and np.isfinite(c):
                    lines.append(f"    C({x}, {y}) = {c:+.3f}")
        lines.append(f"[[Identifiability]] {self.identifiability['verdict']}")
        if self.bank is not None and self.bank.resolution:
            lines.append(f"[[Resolution]] {self.bank.resolution['statement']}")
        if self.log:
            lines.append("[[Log]]")
            lines += [f"    {m}" for m in self.log]
        return "\n".join(lines)

    __str__ = report

    def write(self, out, *, figures: bool = True) -> list:
        """fit.json, fitted_model.toml and fit_<run>.png in ``out``; returns the written names."""
        out = write_record(out, "fit.json", self.to_dict(), "fitted_model.toml", self.spec())
        names = ["fit.json", "fitted_model.toml"]
        if figures:
            from ngcart.loop.figures import plot_fit
            names += [p.name for p in plot_fit(self, out)]
        return names

    def refit(self, add=None, *, free=None, start: dict | None = None, options: dict | None = None,
              **kw) -> "FitResult":
        """Fit again with the effect ``add`` (a name) switched on (its non-fixed parameters
        freed; ``options``: its options, e.g. its form), started at the fitted values updated by
        ``start`` (new parameters default to the effect's defaults), reusing the forward models
        and the noise.  (The measurement loop's moves refit through :mod:`ngcart.loop.moves`.)"""
        effects = tuple(self.effects) + ((add,) if add else ())
        opts = dict(self.options, **({add: dict(options)} if add and options else {}))
        cat = catalog(effects, opts)
        values = {n: v for n, v in self.values.items() if n in cat}
        new = [n for n in cat if n not in values]
        for n in new:
            values[n] = cat[n].default
        values.update(start or {})
        free = tuple(free) if free is not None else tuple(self.free) + tuple(
            n for n in new if not cat[n].fixed)
        spec = ModelSpec(self.kinematics, effects, values, free, options=opts)
        return self.refit_spec(spec, **kw)

    def refit_spec(self, spec: ModelSpec, **kw) -> "FitResult":
        """Fit ``spec`` to the same data with the same noise and forward models."""
        kw = dict(dict(noise=self.noise, noise_source=self.noise_source, bank=self.bank), **kw)
        return fit(self.experiment, spec, spec.free, **kw)


def fit(experiment, model, free=None, *, noise: float | None = None, noise_source: str | None = None,
        options: MeshOptions | None = None, bank: ForwardBank | None = None,
        rtol: float = 1e-4, newton_tol: float = 1e-10, max_nfev: int = 40,
        ftol: float = 1e-4, xtol: float = 1e-5, alternatives=(), sensitivity: str = "auto",
        update: str = "broyden", optimize: bool = True, verbose: int = 0, log=None,
        gain_tol: float | None = None, grid_span: float | None = None,
        seed: Evaluation | None = None, own_grid: bool = True,
        rough_gain_tol: float | None = None) -> FitResult:
    """Fit ``model`` (ModelSpec or Biphasic: its values are the start) to every run of ``experiment``.

    The order is ``fit(experiment, model)``; ``fit(model, experiment)`` is still accepted but
    deprecated (DeprecationWarning).
    free: names to fit (default: the spec's [fit] free, else every non-fixed parameter).
    noise: sigma of the observable (default: experiment file, else estimated; see noise_level).
    bank: forward models to reuse (default: a new ForwardBank with ``options``).
    sensitivity: "auto" (tangent-linear when the model supports it, else finite differences),
    "tangent" or "fd".
    update: with finite differences, "broyden" (default) updates the Jacobian by Broyden's rank-one
    formula between exact ones (at the start and at the optimum, finishing with exact Jacobians if
    they still find a noticeable step); "exact" recomputes it at every iteration.
    optimize: False evaluates the result (residuals, Jacobian, stderr) at the given values.
    alternatives: further start points (dicts of values updating the start); the best is used.
    log: callable(str) for progress messages (kept in ``FitResult.log``, except the line per
    evaluation).
    ftol, xtol: scipy's stopping tolerances; ftol = 1e-4 stops when chi^2 falls by less than
    1e-4 of itself per step (far below its statistical spread sqrt(2 n)).
    gain_tol: with tangent-linear sensitivities, stop where the Gauss-Newton step predicts a
    chi^2 drop below gain_tol (within sqrt(gain_tol) stderr of the optimum); grid_span: replay
    the time grids of a point within it (:mod:`ngcart.loop.objective`); None: scipy's
    tolerances only, and every evaluation adapts its grids.  rough_gain_tol: the gain below
    which a rough chi^2 also stops the fit (default ``objective.ROUGH_GAIN_TOL``).
    seed: an evaluation already done (:meth:`FitResult.evaluation`), read back if the fit
    evaluates its values (a warm start at another fit's optimum).
    own_grid: an end point solved on a replayed grid that carries contact active sets (the
    indenter) is solved again on grids adapted at it (Objective.own_grid), as the difference
    quotients of a diagnosis need; False for a fit that only predicts (a held-out fit).
    """
    t0 = time.perf_counter()
    if isinstance(experiment, (ModelSpec, Biphasic)) and not isinstance(model, (ModelSpec, Biphasic)):
        warnings.warn("fit(model, experiment) is deprecated: call fit(experiment, model)",
                      DeprecationWarning, stacklevel=2)
        experiment, model = model, experiment
    check_data(experiment)
    kin, effects, values, spec_free, effect_options = structure(model)
    params = catalog(effects, effect_options)
    values = {n: values.get(n, p.default) for n, p in params.items()}
    free = _free_names(free, spec_free, params)
    if bank is None:
        bank = ForwardBank(experiment, options or MeshOptions(), rtol=rtol, newton_tol=newton_tol)
    fm = bank.get(kin, effects, effect_options)
    measured = fm.measured()
    if noise is None:
        sigma, how = noise_level(experiment, measured)
    else:
        sigma, how = float(noise), noise_source or "given by the caller"
    messages = []

    def note(msg):
        messages.append(msg)
        if log:
            log(msg)

    space = Space(free, params, values)
    use_tangent = sensitivity == "tangent" or (sensitivity == "auto" and fm.tangent_supported())
    method = "tangent-linear" if use_tangent else "finite differences on frozen time grids"
    obj = Objective(fm, space, {k: v for k, v in values.items() if k not in free}, measured, sigma,
                    tangent=use_tangent, note=note, log=log,
                    update=Broyden() if not use_tangent and update == "broyden" else ExactJacobian(),
                    grid_span=grid_span, rough_gain_tol=rough_gain_tol)
    lo, hi = space.bounds()
    if seed is not None:          # at the start values to round-off: keyed by the start itself
        th_start, th_seed = np.clip(space.theta(values), lo, hi), np.clip(space.theta(dict(values, **seed.values)), lo, hi)
        obj.seed(seed, th_start if np.allclose(th_seed, th_start, rtol=0, atol=1e-12) else th_seed)
    theta0 = start_point(obj, values, alternatives, lo, hi)
    if optimize:
        opts = {"bounds": (lo, hi), "ftol": ftol, "xtol": xtol, "max_nfev": max_nfev, "verbose": verbose}
        sol = minimise(obj, theta0, opts, gain_tol)
        theta, success, message, active = sol.x, bool(sol.success), str(sol.message), sol.active_mask
        optimizer = sol.method
    else:
        theta, success, message = theta0, True, "evaluated at the given values (no optimisation)"
        optimizer = "none"
        active = np.zeros(len(free), int)
    theta, r, success, message = end_point(obj, theta, success, message)
    if own_grid and obj.own_grid(theta):   # an indenter's end point on a replayed grid: its own run
        r = obj.residuals(theta).copy()
    J = obj.exact_jacobian(theta)
    pred = obj.prediction
    if obj.unphysical:                # the optimum itself: the user must see it
        warnings.warn(obj.unphysical, UnphysicalStateWarning, stacklevel=2)
    final = obj.values(theta)
    chi2 = float(r @ r)
    n = obj.n
    at_bound = at_bounds(free, theta, lo, hi, active)
    crit = information_criteria(chi2, n, len(free))
    cov = covariance(J, free, at_bound, scale=max(1.0, crit["reduced_chi2"]),
                     sizes=[p.size for p in measured],
                     tare=[run.data.tare_sd / sigma for run in experiment.runs])
    stderr = cov.stderr(space, final)
    gain = gauss_newton_gain(J, r, np.array([not at_bound[n] for n in free], bool))
    ident = identifiability(free, J, cov.correlation, stderr, final, at_bound, cov.dead)
    note(f"end: {fmt_values(space.values(theta))}, rms/noise = {math.sqrt(chi2 / n):.3f} "
         f"({obj.summary()})")
    return FitResult(
        experiment=experiment, kinematics=kin, effects=tuple(effects), values=final, free=free,
        stderr=stderr, at_bound=at_bound, start={k: values[k] for k in free},
        correlation=cov.correlation, noise=sigma, noise_source=how, observable=fm.observable,
        unit=experiment.specimen.force_unit if fm.observable == "force" else "mm",
        times=[fm.sample_times(i) for i in range(len(experiment.runs))], measured=measured,
        prediction=pred, jacobian=J, space=space, chi2=chi2, n_points=n, aic=crit["aic"],
        bic=crit["bic"], identifiability=ident, stderr_scale=math.sqrt(cov.scale),
        success=success, message=message, nfev=obj.nfev,
        njev=obj.njev, wall_time=time.perf_counter() - t0, log=messages,
        grids=[None if g is None else g.copy() for g in fm.grids], sensitivity=method, bank=bank,
        options={k: dict(v) for k, v in effect_options.items() if k in effects and v}, gain=gain,
        optimizer=optimizer)


def _free_names(free, spec_free, params) -> tuple:
    """The free parameters: ``free`` (the CLI's --free), else the spec's [fit] free, else every
    non-fixed one; each named once and known."""
    origin = "--free" if free else "[fit] free"
    free = tuple(free or spec_free or default_free(params))
    twice = sorted({n for n in free if free.count(n) > 1})
    if twice:
        raise InputError(f"parameter {', '.join(map(repr, twice))} is named more than once",
                         where=origin, fix="name each free parameter once, e.g. --free E,k0")
    for n in free:
        if n not in params:
            near = closest(n, params)
            raise InputError(f"unknown free parameter {n!r}", where=origin,
                             fix=(f"did you mean {near!r}? " if near else "")
                             + "choose from " + ", ".join(params))
    return free


#: GAMMA_GOOD, GAMMA_POOR: the identifiability thresholds (ngcart.loop.covariance), importable here
__all__ = ["GAMMA_GOOD", "GAMMA_POOR", "FitResult", "check_data", "default_free", "fit", "noise_level",
           "structure", "write_record"]
