"""The forward map of the measurement loop: parameter values -> predicted curves of all runs.

The observable is the platen force under displacement control and the platen displacement
under force control, evaluated at each run's sample times (its CSV times, or the solver's steps
when the run has no data).  Between time steps the solution is interpolated by a monotone cubic
(PCHIP); breakpoints of the load are time steps, so kinks are not smoothed.

Sensitivities are tangent-linear (ngcart.fem.tangent: one back-substitution per parameter
and step with the factorised Newton tangent) when the model's effects allow it, else finite
differences on a frozen time grid: the adaptive grid of the base run is replayed for every
perturbed run, and Newton is converged to ``newton_tol`` (1e-10 relative increment), so the
difference quotient carries truncation error O(step) but no step-control noise.  Forward
differences cost one run per parameter, central differences two.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from ngcart.fem.setups import MeshOptions, build_problem
from ngcart.fem.stepper import integrate


def interpolate_segments(t, y, ts, breakpoints) -> np.ndarray:
    """PCHIP of (t, y) at ``ts``, separately on every load segment between breakpoints (each a
    time step), so the interpolant keeps the kink at a breakpoint: one PCHIP across a ramp's end
    flattens the peak (zero slope at a local maximum), an error of ~0.5 % of the peak."""
    out = np.empty(len(ts))
    edges = np.asarray(breakpoints, float)
    seg = np.clip(np.searchsorted(edges, ts, side="left") - 1, 0, max(len(edges) - 2, 0))
    for k in np.unique(seg):
        a, b = edges[k], edges[min(k + 1, len(edges) - 1)]
        tol = 1e-12 * max(1.0, abs(b))
        inside = (t >= a - tol) & (t <= b + tol)
        sel = seg == k
        if np.count_nonzero(inside) >= 2:
            # a near-flat pair of slopes (e.g. 1e-310) overflows scipy's harmonic mean to inf,
            # which gives the correct zero slope there: not worth a warning
            with np.errstate(over="ignore", divide="ignore"):
                out[sel] = PchipInterpolator(t[inside], y[inside], extrapolate=True)(ts[sel])
        else:
            out[sel] = np.interp(ts[sel], t, y)
    return out


#: a tangent-linear replay cuts a grid step whose Newton solve fails back by 4 up to this many
#: times (ForwardModel.solve_run): at a receding contact edge a parameter change of a few per cent
#: makes a step of the base run's grid cycle in the active set, which a shorter step resolves
GRID_CUTBACKS = 3


class SettledSets:
    """The contact active sets the steps of the latest adaptive runs settled on
    (:attr:`ngcart.fem.stepper.Trajectory.settled`), per run and time grid: a replay of such a
    grid starts every step from its run's set (:func:`ngcart.fem.stepper.integrate`), so the
    perturbed runs of a difference quotient follow the base run's contact history.  One store
    serves every forward model of a bank (one mesh); the last ``size`` run grids are kept (a
    fit's end point may be a kept point several evaluations old: ngcart.loop.objective.POINTS
    evaluations of up to 8 runs; ~0.5 MB per run grid of 250 steps on the indenter's meshes)."""

    def __init__(self, size: int = 48):
        from collections import OrderedDict
        self.size, self._sets = size, OrderedDict()

    @staticmethod
    def _key(run, grid) -> tuple:
        import hashlib
        return (run.name, hashlib.sha1(np.ascontiguousarray(grid, dtype=float).tobytes()).hexdigest())

    def put(self, run, traj) -> None:
        if traj.settled is None:
            return
        key = self._key(run, traj.time)
        self._sets[key] = traj.settled
        self._sets.move_to_end(key)
        while len(self._sets) > self.size:
            self._sets.popitem(last=False)

    def get(self, run, grid):
        """The settled sets of ``grid``'s steps in ``run``, or None."""
        if grid is None:
            return None
        return self._sets.get(self._key(run, grid))


class ForwardModel:
    """``ForwardModel(experiment, model)``; ``predict(values)``, ``jacobian(values, names)``."""

    def __init__(self, experiment, model, options: MeshOptions = MeshOptions(), *,
                 rtol: float = 1e-4, newton_tol: float = 1e-10, jit: bool = False, executor=None,
                 journal=None, settled: SettledSets | None = None):
        self.experiment, self.model, self.options = experiment, model, options
        #: ngcart.loop.journal.SolveJournal: solves stored and replayed (a resumable loop), or None
        self.journal = journal
        #: the active sets of the adaptive runs' steps, which replays of their grids start from
        self.settled = settled if settled is not None else SettledSets()
        self.rtol, self.newton_tol = rtol, newton_tol
        self.jit = jit
        self._problem = None             # built on first use (not at all when workers solve the runs)
        self.control = experiment.test.control
        self.observable = "force" if self.control == "displacement" else "displacement"
        self.grids = [None] * len(experiment.runs)
        self.trajectories = [None] * len(experiment.runs)
        self.evaluations = 0
        self._tangents: dict = {}        # name set -> TangentLinear (forms built once)
        self._ahead: dict = {}           # solves done ahead (solve_ahead): key -> per-run results or error
        self.remote = None if executor is None or executor.workers < 2 or len(experiment.runs) < 2 \
            else RemoteRuns(executor, (experiment, model.kinematics, tuple(model.effect_names),
                                       dict(model.options or {}), options, rtol, newton_tol, jit),
                            range(len(experiment.runs)))

    @property
    def problem(self):
        """The discrete problem (mesh, spaces, forms) of the experiment, built on first use."""
        if self._problem is None:
            e = self.experiment
            self._problem = build_problem(e.specimen, e.test, self.model, self.options, jit=self.jit,
                                          runs=e.runs)
        return self._problem

    def subset(self, indices) -> "ForwardModel":
        """A forward model of the runs ``indices`` that shares this one's problem, model and
        tangent forms (so no mesh or form is built again); its time grids start from this one's."""
        import dataclasses
        view = ForwardModel.__new__(ForwardModel)
        view.experiment = dataclasses.replace(self.experiment,
                                              runs=tuple(self.experiment.runs[i] for i in indices))
        view.model, view.options, view.jit = self.model, self.options, self.jit
        view._problem = self.problem if self.remote is None else self._problem
        view.rtol, view.newton_tol = self.rtol, self.newton_tol
        view.control, view.observable = self.control, self.observable
        view.grids = [None if self.grids[i] is None else self.grids[i].copy() for i in indices]
        view.trajectories = [None] * len(indices)
        view.evaluations = 0
        view._tangents = self._tangents
        view._ahead = {}
        view.remote = None if self.remote is None else self.remote.subset(indices)
        view.journal = self.journal
        view.settled = self.settled
        return view

    # -- data ------------------------------------------------------------------------------
    def sample_times(self, i: int) -> np.ndarray:
        run = self.experiment.runs[i]
        if run.data is not None:
            return run.data.time
        traj = self.trajectories[i]
        return traj.time if traj is not None else np.array([])

    def measured(self) -> list:
        """The measured observable of every run (None for runs without data)."""
        out = []
        for run in self.experiment.runs:
            d = run.data
            out.append(None if d is None else (d.force if self.observable == "force"
                                               else d.displacement))
        return out

    # -- evaluation ------------------------------------------------------------------------
    def simulate(self, values: dict | None = None, *, adapt: bool = True, follow: bool = False) -> list:
        """Run every run; adapt=False replays the stored time grids (same steps as before),
        ``follow`` also the contact active sets their adaptive runs settled on (the perturbed
        runs of a difference quotient: :class:`SettledSets`)."""
        if values:
            self.model.set(**values)
        out = [traj for traj, _, _ in self._solve_all(adapt, None, follow)]
        self.evaluations += 1
        return out

    def solve_run(self, i: int, grid=None, names=None, settled=None):
        """(trajectory, observable at the sample times, Jacobian or None) of run ``i`` at the
        model's current values: ``grid`` replays a time grid (None adapts) from the active sets
        ``settled`` of its steps (if any), ``names`` adds the tangent-linear sensitivities to
        those parameters; such a replay may cut a grid step its Newton solve fails on
        (GRID_CUTBACKS, :func:`ngcart.fem.stepper.integrate`), a replay without them -- the
        perturbed run of a difference quotient -- may not.  Stores the grid and trajectory."""
        tl = None
        if names is not None:
            from ngcart.fem.tangent import TangentLinear
            names = tuple(names)
            if names not in self._tangents:
                self._tangents[names] = TangentLinear(self.problem, names)
            tl = self._tangents[names]
        cut = GRID_CUTBACKS if grid is not None and tl is not None else 0
        traj = self._integrate(i, grid, tl, settled=settled if grid is not None else None, grid_cutbacks=cut)
        if grid is None:
            self.grids[i] = traj.time
        self.trajectories[i] = traj
        pred = self._observe(traj, i)
        jac = None
        if tl is not None:
            jac = self._sensitivity_columns(traj, tl, names, i)
            if not names:
                jac = np.zeros((len(pred), 0))
        return traj, pred, jac

    def _integrate(self, i, grid, tangent, **kw):
        run = self.experiment.runs[i]
        self.problem.configure_run(run)                 # per-run device set-up (indenter path)
        return integrate(self.problem, run.history, control=self.control, rtol=self.rtol,
                         newton_tol=self.newton_tol, times=grid, tangent=tangent, **kw)

    def _sensitivity_columns(self, traj, tl, names, i):
        curves = tl.force if self.observable == "force" else tl.delta
        cols = [self._observe_curve(traj, np.asarray(curves[n]), i) for n in names]
        return np.column_stack(cols) if cols else None

    # -- sensitivities at a null by replay ---------------------------------------------------
    def replay_supported(self, other: "ForwardModel | None" = None) -> bool:
        """True when :meth:`null_columns` of ``other`` (the model whose records are replayed)
        serves this moved structure: a device that replays recorded states, a start that does
        not depend on the parameters, stored grids for every run, the same unknowns, and a
        recorded model without internal variables (ngcart.fem.tangent.StoredReplay)."""
        from ngcart.fem.setups import pre_swells
        from ngcart.fem.tangent import supported
        if any(g is None for g in self.grids) or pre_swells(self.experiment.test, self.model):
            return False
        prob = self.problem
        if not prob.supports_null_replay:
            return False
        return other is None or (other.problem.ndof == prob.ndof and other.problem.blocks == prob.blocks
                                 and supported(other.model, other.problem.fc))

    def record(self, values: dict) -> list:
        """Per run the (state, residual, contact set) of every step on the stored grids at
        ``values``, following the sets the grids' runs settled on, solved in this process (what
        :meth:`null_columns` replays)."""
        self.model.set(**values)
        out = []
        sets = self.settled_sets(self.grids)       # the steps' contact sets (active-set devices)
        for i in range(len(self.experiment.runs)):
            rec = []
            self._integrate(i, self.grids[i], None, record=rec, settled=sets[i])
            out.append(rec)
        return out

    def null_columns(self, values: dict, requests, records) -> list:
        """The sensitivities of moved structures at their nulls, which reproduce this model at
        ``values`` (``records()``: its :meth:`record`), by replaying its states on its grids:
        ``requests`` = [(moved forward model, its values at the null, names, value steps)];
        returns per request per run d prediction / d value, shape (n_samples_i, len(names)).
        Per run, each request's parameter terms are one residual replay of its structure
        (:class:`ngcart.fem.tangent.ParameterTerms`), then every term goes through this model's
        tangent, factorised once per step (:class:`ngcart.fem.tangent.StoredReplay`): no Newton
        iteration, one factorisation per step for all the requests.  With remote runs (every
        request's on the same executor) each run is one task that records its own states."""
        nrun = len(self.experiment.runs)
        if self.remote is not None and all(fm.remote is not None and fm.remote.executor is self.remote.executor
                                           for fm, _, _, _ in requests):
            sets = self.settled_sets(self.grids)
            moved = [(fm.remote.token, fm.remote.recipe, at, tuple(names), tuple(steps))
                     for fm, at, names, steps in requests]
            tasks = [(self.remote.token, self.remote.recipe, self.remote.indices[i], dict(self.model.values, **values),
                      self.grids[i], sets[i], moved) for i in range(nrun)]
            order = sorted(range(nrun), key=lambda i: -len(self.grids[i]))
            per_run = [None] * nrun
            for k, res in zip(order, self.remote.executor.map(null_remote_run, [tasks[i] for i in order])):
                per_run[k] = res
        else:
            recs = records()
            per_run = [self.null_run(i, self.grids[i], values, requests, recs[i]) for i in range(nrun)]
        return [[per_run[i][q] for i in range(nrun)] for q in range(len(requests))]

    def null_run(self, i: int, grid, values: dict, requests, records) -> list:
        """:meth:`null_columns` of run ``i`` (grid ``grid``, ``records`` its recorded steps):
        per request the array (n_samples_i, len(names))."""
        from ngcart.fem.tangent import ParameterTerms, StoredReplay
        out = [np.zeros((len(self.sample_times(i)), len(names))) for _, _, names, _ in requests]
        terms = {}
        for q, (fm, at, names, steps) in enumerate(requests):
            for j, (name, h) in enumerate(zip(names, steps)):
                fm.model.set(**dict(at, **{name: at[name] + h}))
                try:
                    pt = ParameterTerms(fm.problem, h, records)
                    fm._integrate(i, grid, pt, replay=records)
                finally:
                    fm.model.set(**at)
                terms[f"{q}:{j}"] = pt.terms
        if not terms:
            return out
        prop = StoredReplay(self.problem, terms)
        self.model.set(**values)
        traj = self._integrate(i, grid, prop, replay=records)
        cols = self._sensitivity_columns(traj, prop, prop.names, i)
        for k, key in enumerate(prop.names):
            q, j = (int(c) for c in key.split(":"))
            out[q][:, j] = cols[:, k]
        return out

    def _solve_all(self, adapt: bool, names, follow: bool = False) -> list:
        """solve_run of every run, here or on the remote workers (same results); with a journal,
        the solves it holds are read back instead (ngcart.loop.journal)."""
        grids = [None if (adapt or g is None) else g for g in self.grids]
        n = len(self.experiment.runs)
        if self._ahead and names is None and all(g is not None for g in grids):
            done = self._ahead.pop(self._ahead_key(follow), None)
            if isinstance(done, Exception):
                raise done
            if done is not None:
                self.trajectories = [traj for traj, _, _ in done]
                return done
        out = [None] * n
        keys = [None] * n
        if self.journal is not None:
            setup = self._setup()
            keys = [self.journal.key(setup, run, self.model.values, grids[i], names)
                    for i, run in enumerate(self.experiment.runs)]
            out = [self.journal.get(k) for k in keys]
        todo = [i for i in range(n) if out[i] is None]
        sets = self.settled_sets(grids) if follow else [None] * n
        if todo and self.remote is None:
            for i in todo:
                out[i] = self.solve_run(i, grids[i], names, sets[i])
                if self.journal is not None:          # stored at once: an interruption keeps it
                    self.journal.put(keys[i], out[i])
        elif todo:
            out = self.remote.solve(dict(self.model.values), grids, names, sets)
            if self.journal is not None:
                for i in todo:
                    self.journal.put(keys[i], out[i])
        for i, (traj, _, _) in enumerate(out):
            if grids[i] is None:
                self.grids[i] = traj.time
                self.settled.put(self.experiment.runs[i], traj)
            self.trajectories[i] = traj
        return out

    def settled_sets(self, grids) -> list:
        """Per run the active sets its replayed grid starts from (None: adapted, or none kept)."""
        return [self.settled.get(run, g) for run, g in zip(self.experiment.runs, grids)]

    def drop_ahead(self) -> None:
        """Forget the solves done ahead that were not read back."""
        self._ahead.clear()

    def _ahead_key(self, follow: bool) -> tuple:
        """What a replayed solve depends on here: the model's values, the grids, whether it
        follows their settled active sets."""
        return (tuple(sorted(self.model.values.items())),
                tuple(hash(np.asarray(g).tobytes()) for g in self.grids), follow)

    def _setup(self) -> str:
        """What every solve depends on besides its run and values (the journal's key)."""
        m, e = self.model, self.experiment
        return repr((m.kinematics, tuple(m.effect_names), repr(m.options), repr(self.options),
                     self.rtol, self.newton_tol, self.jit, self.control, repr(e.specimen),
                     repr(e.test)))

    def _observe(self, traj, i):
        return self._observe_curve(traj, traj.force if self.observable == "force" else traj.delta, i)

    def predict(self, values: dict | None = None, *, adapt: bool = True, follow: bool = False) -> list:
        """Predicted observable per run at its sample times (``adapt``, ``follow``: :meth:`simulate`)."""
        trajs = self.simulate(values, adapt=adapt, follow=follow)
        return [self._observe(tr, i) for i, tr in enumerate(trajs)]

    def tangent_supported(self) -> bool:
        # a pre-swollen start depends on the parameters: its sensitivity is not propagated
        from ngcart.fem.setups import pre_swells
        from ngcart.fem.tangent import supported
        if pre_swells(self.experiment.test, self.model):
            return False
        # effects without residual hooks need no built problem to answer
        return supported(self.model) or supported(self.model, self.problem.fc)

    def tangent_jacobian(self, values: dict, names, *, adapt: bool = True, follow: bool = False):
        """(prediction, [d prediction_i / d value]) by tangent-linear sensitivities.

        One forward run; per step and parameter one extra residual-derivative evaluation and one
        back-substitution with the step's factorised tangent (ngcart.fem.tangent).  The
        sensitivity curves are interpolated to the sample times like the prediction.  ``adapt``,
        ``follow``: :meth:`simulate`.
        """
        self.model.set(**values)
        out = self._solve_all(adapt, tuple(names), follow)
        self.evaluations += 1
        return [p for _, p, _ in out], [j for _, _, j in out]

    def replay(self, values: dict) -> list:
        """The prediction at ``values`` on the stored grids, where a grid step whose Newton
        solve fails may be cut (GRID_CUTBACKS) -- for a replay that is not a difference
        quotient's perturbed run (those may not cut: :meth:`solve_run`).  Structures without
        tangent-linear support replay without cuts."""
        if not self.tangent_supported():
            return self.predict(values, adapt=False)
        return self.tangent_jacobian(values, (), adapt=False)[0]   # no parameters: only the cuts

    def _observe_curve(self, traj, y, i):
        ts = self.sample_times(i)
        run = self.experiment.runs[i]
        if ts is traj.time or run.data is None:
            return y.copy()
        blocks = run.data.block_times
        if blocks is not None:      # block averages (ngcart.experiment.datafile): the model's mean per block
            return interpolate_segments(traj.time, y, blocks.ravel(),
                                        run.history.breakpoints).reshape(blocks.shape).mean(axis=1)
        return interpolate_segments(traj.time, y, ts, run.history.breakpoints)

    def jacobian(self, values: dict, names, *, log_names=(), rel_step: float = 1e-5,
                 central: bool = False, method: str = "auto"):
        """(prediction, [d prediction_i / d theta]) with theta = log(value) for ``log_names``.

        method "tangent" (tangent-linear, exact to the Newton tolerance), "fd" (finite
        differences: the base run adapts its grid, the perturbed runs replay it), or "auto"
        (tangent when every effect supports it).  Returns the prediction at ``values`` and per
        run an array of shape (n_samples_i, len(names)).
        """
        values = dict(self.model.values, **values)
        if method == "tangent" or (method == "auto" and self.tangent_supported()):
            base, jac = self.tangent_jacobian(values, names)
            scale = np.array([values[n] if n in log_names else 1.0 for n in names])
            return base, [j * scale for j in jac]
        base = self.predict(values, adapt=True)
        jac = [np.zeros((len(b), len(names))) for b in base]
        for j, name in enumerate(names):
            v0 = values[name]
            is_log = name in log_names
            step = rel_step * (1.0 if is_log else max(abs(v0), 1e-12))
            def at(s):
                v = v0 * np.exp(s) if is_log else v0 + s
                return self.predict(dict(values, **{name: v}), adapt=False, follow=True)
            plus = at(step)
            if central:
                minus = at(-step)
                cols = [(p - m) / (2 * step) for p, m in zip(plus, minus)]
            else:
                cols = [(p - b) / step for p, b in zip(plus, base)]
            for i, c in enumerate(cols):
                jac[i][:, j] = c
        self.model.set(**values)
        return base, jac


def solve_ahead(requests) -> int:
    """Solve the replayed runs of every (forward model, values) of ``requests`` -- each on its
    model's current grids -- as one batch of executor tasks, kept for :meth:`ForwardModel.predict`
    ``(values, adapt=False, follow=True)`` to read back (a solve that failed raises its error there).  Runs of
    different requests fill the workers together, where solving each request on its own would
    wait for its longest run.  Only forward models whose runs are solved remotely, all on one
    executor; returns the number of requests solved ahead.  The results are the solves' own
    (tasks are pure functions of their items): identical to solving each request when asked."""
    todo, tasks = [], []
    for fm, values in requests:
        if fm.remote is None or any(g is None for g in fm.grids) or fm.journal is not None:
            continue
        if todo and fm.remote.executor is not todo[0][0].remote.executor:
            continue
        old = dict(fm.model.values)
        fm.model.set(**values)
        full = dict(fm.model.values)
        key = fm._ahead_key(True)
        fm.model.set(**old)
        if key in fm._ahead:
            continue
        first = len(tasks)
        sets = fm.settled_sets(fm.grids)
        tasks += [(fm.remote.token, fm.remote.recipe, fm.remote.indices[k], full, fm.grids[k], None, sets[k])
                  for k in range(len(fm.remote.indices))]
        todo.append((fm, key, first))
    if not todo:
        return 0
    results = [None] * len(tasks)
    # the longest runs first (RemoteRuns' cost: steps last time)
    order = sorted(range(len(tasks)), key=lambda t: -len(tasks[t][4]))
    executor = todo[0][0].remote.executor
    for i, res, err in executor.as_completed(solve_remote_run, [tasks[t] for t in order]):
        results[order[i]] = err if err is not None else res
    for fm, key, first in todo:
        runs = results[first:first + len(fm.remote.indices)]
        err = next((r for r in runs if isinstance(r, BaseException)), None)
        fm._ahead[key] = err if err is not None else runs
    return len(todo)


class RemoteRuns:
    """The runs of a forward model solved as tasks of an executor (:mod:`ngcart.loop.executor`), each
    worker keeping its own forward model of the experiment (mesh, forms, compiled integrands,
    tangent forms) between evaluations.  ``recipe`` = (experiment, kinematics, effect names, effect
    options, mesh options, rtol, newton_tol, jit) builds it; ``indices``: this view's runs in the
    recipe's experiment.  The longest runs (most steps last time) are submitted first."""

    def __init__(self, executor, recipe, indices, token=None):
        import uuid
        self.executor, self.recipe, self.indices = executor, recipe, tuple(indices)
        self.token = token or uuid.uuid4().hex
        self.cost = [0] * len(self.indices)

    def subset(self, indices) -> "RemoteRuns":
        return RemoteRuns(self.executor, self.recipe, [self.indices[i] for i in indices], self.token)

    def solve(self, values: dict, grids, names, settled=None) -> list:
        order = sorted(range(len(self.indices)), key=lambda k: -self.cost[k])
        settled = settled or [None] * len(self.indices)
        tasks = [(self.token, self.recipe, self.indices[k], values, grids[k], names, settled[k])
                 for k in order]
        out = [None] * len(order)
        for k, res in zip(order, self.executor.map(solve_remote_run, tasks)):
            out[k] = res
            self.cost[k] = len(res[0].time)
        return out


def _worker_model(token, recipe) -> ForwardModel:
    """The worker's forward model of ``recipe`` (see :class:`RemoteRuns`), built once."""
    from ngcart.loop.executor import worker_cache

    def build():
        from ngcart.physics.model import Biphasic
        experiment, kin, effects, effect_options, options, rtol, newton_tol, jit = recipe
        model = Biphasic(kin, effects, options=effect_options or None)
        return ForwardModel(experiment, model, options, rtol=rtol, newton_tol=newton_tol, jit=jit)

    return worker_cache(("forward", token), build)


def solve_remote_run(task):
    """Executor task: (trajectory, prediction, Jacobian) of one run (see :class:`RemoteRuns`)."""
    token, recipe, i, values, grid, names, settled = task
    fm = _worker_model(token, recipe)
    fm.model.set(**values)
    return fm.solve_run(i, grid, names, settled)


def null_remote_run(task):
    """Executor task: :meth:`ForwardModel.null_run` of one run, whose states the worker records
    first (following the run's settled contact sets)."""
    token, recipe, i, values, grid, settled, moved = task
    fm = _worker_model(token, recipe)
    fm.model.set(**values)
    records = []
    fm._integrate(i, grid, None, record=records, settled=settled)
    requests = [(_worker_model(t, r), at, names, steps) for t, r, at, names, steps in moved]
    return fm.null_run(i, grid, values, requests, records)
