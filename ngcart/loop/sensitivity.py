"""Forward models per model structure, the fit's parameter space, and the sensitivities.

Sensitivities (:func:`sensitivities`) are **tangent-linear** when every effect of the model
supports it (:mod:`ngcart.fem.tangent`: one back-substitution with the factorised Newton
tangent per parameter and step, computed in the same run as the prediction), else **finite
differences on a frozen time grid** (:func:`fd_jacobian`): the base run adapts its time steps,
every perturbed run replays exactly those steps, and Newton converges to ``newton_tol`` = 1e-10
(relative increment), so the difference quotient has truncation error O(step) and no
step-control noise.  With the default relative step 1e-6 the derivative noise is ~1e-4 of the
signal or less; ``tests/test_sensitivity.py`` checks both against each other, forward against
central differences over a step study, and both against the closed-form derivative of the
confined-compression solution.

Parameter space theta (what scipy sees):  theta = ln(value) for ``Param.log`` parameters (they
span decades: E, k0), else theta = value / scale with a fixed scale (|start value|, else
|Param.default|, else 1).  The step in theta is ``rel_step`` in both cases, i.e. a relative
step of the value, or of its typical size when the value sits at its null 0.
"""
from __future__ import annotations

import math

import numpy as np

from ngcart.fem.setups import MeshOptions
from ngcart.io.errors import SolverError
from ngcart.loop.forward import ForwardModel, SettledSets
from ngcart.physics.model import Biphasic


def structure_key(kinematics: str, effects=(), options: dict | None = None) -> tuple:
    """A hashable key of a model structure: kinematics, effect names and their options."""
    import json
    opts = tuple(sorted((name, json.dumps(o, sort_keys=True, default=str))
                        for name, o in (options or {}).items() if o and name in effects))
    return (kinematics, tuple(effects), opts)


class ForwardBank:
    """One :class:`ForwardModel` per model structure (kinematics, effects and their options, e.g.
    forms), built once and reused.

    Forms are built once per structure; fits and sensitivities only change parameter values.
    :meth:`subset` gives a bank over some of the runs whose forward models share the parent's
    problems (no new meshes or forms), e.g. for leave-one-run-out fits.  ``executor`` (see
    :mod:`ngcart.loop.executor`): the runs of every forward model are solved as its tasks, in worker
    processes that keep their own forward models (identical results).
    """

    def __init__(self, experiment, options: MeshOptions = MeshOptions(), *, rtol: float = 1e-4,
                 newton_tol: float = 1e-10, jit: bool = False, resolution: dict | None = None,
                 executor=None, journal=None):
        self.experiment, self.options = experiment, options
        #: ngcart.loop.journal.SolveJournal shared by every forward model (a resumable loop), or None
        self.journal = journal
        self.rtol, self.newton_tol, self.jit = rtol, newton_tol, jit
        #: how the resolution was chosen (ngcart.fem.resolution.Chosen.summary()), for the reports
        self.resolution = resolution
        #: where the runs are solved (ngcart.loop.executor; None: in this process)
        self.executor = executor
        self._models: dict = {}
        #: the adaptive runs' settled contact sets, shared by every structure (one mesh)
        self.settled = SettledSets()
        self._parent: ForwardBank | None = None
        self._indices: tuple = ()

    def get(self, kinematics: str, effects=(), options: dict | None = None) -> ForwardModel:
        key = structure_key(kinematics, effects, options)
        if key not in self._models:
            if self._parent is not None:
                fm = self._parent.get(kinematics, effects, options).subset(self._indices)
            else:
                model = Biphasic(kinematics, tuple(effects), options=options)
                self._fix_mesh(model)
                fm = ForwardModel(self.experiment, model, self.options, rtol=self.rtol,
                                  newton_tol=self.newton_tol, jit=self.jit, executor=self.executor,
                                  journal=self.journal, settled=self.settled)
            self._models[key] = fm
        return self._models[key]

    def _fix_mesh(self, model) -> None:
        """One mesh for every structure: an unconfined mesh graded from the first structure's
        default values (ngcart.fem.setups.edge_grading), so that the null of a move reproduces the
        fitted model exactly and the score's difference quotients compare like with like."""
        if self.experiment.test.kind != "unconfined-compression" or self.options.edge_grading:
            return
        import dataclasses

        from ngcart.fem.setups import edge_grading
        e = self.experiment
        self.options = dataclasses.replace(
            self.options, edge_grading=edge_grading(e.specimen, e.test, model, self.options, e.runs))

    def subset(self, indices) -> "ForwardBank":
        """A bank over the runs ``indices`` of this one (sharing its problems)."""
        root = self if self._parent is None else self._parent
        indices = tuple(self._indices[i] for i in indices) if self._parent is not None else tuple(indices)
        import dataclasses
        runs = tuple(root.experiment.runs[i] for i in indices)
        sub = ForwardBank(dataclasses.replace(root.experiment, runs=runs), root.options, rtol=root.rtol,
                          newton_tol=root.newton_tol, jit=root.jit, resolution=root.resolution,
                          executor=root.executor, journal=root.journal)
        sub._parent, sub._indices = root, indices
        sub.settled = root.settled
        return sub

    def __len__(self):
        return len(self._models)

    @property
    def evaluations(self) -> int:
        return sum(fm.evaluations for fm in self._models.values())


class Space:
    """The map between named parameter values and the optimiser's vector theta (see module doc)."""

    def __init__(self, names, params: dict, start: dict, *, linear: bool = False):
        self.names = tuple(names)
        self.params = {n: params[n] for n in self.names}
        self.log = () if linear else tuple(n for n in self.names if params[n].log)
        self.scale = {}
        for n in self.names:
            p = params[n]
            s = abs(start[n]) or abs(p.default) or 1.0
            self.scale[n] = 1.0 if n in self.log else s

    def theta(self, values: dict) -> np.ndarray:
        return np.array([math.log(values[n]) if n in self.log else values[n] / self.scale[n]
                         for n in self.names])

    def values(self, theta) -> dict:
        out = {}
        for n, t in zip(self.names, theta):
            lo, hi = self.params[n].bounds
            v = math.exp(t) if n in self.log else t * self.scale[n]
            out[n] = min(max(v, lo), hi)          # round-off at a bound
        return out

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = [], []
        for n in self.names:
            a, b = self.params[n].bounds
            if n in self.log:
                lo.append(math.log(a) if a > 0 else -np.inf)
                hi.append(math.log(b) if b < np.inf else np.inf)
            else:
                lo.append(a / self.scale[n])
                hi.append(b / self.scale[n])
        return np.array(lo), np.array(hi)

    def dvalue_dtheta(self, values: dict) -> np.ndarray:
        """d value / d theta per parameter (value for log parameters, scale otherwise)."""
        return np.array([values[n] if n in self.log else self.scale[n] for n in self.names])


def fd_jacobian(fm: ForwardModel, values: dict, space: Space, *, base=None, rel_step: float = 1e-6,
                central: bool = False, log=None):
    """(base prediction, per-run d prediction / d theta) on the frozen grids of ``fm``.

    ``base``: the prediction at ``values`` from an adaptive run whose grids ``fm`` still holds
    (saves one run); otherwise the grids are adapted here.  A step that would leave a parameter's
    bounds is taken backwards; a perturbed run the solver cannot do is retried backwards.
    """
    values = dict(fm.model.values, **values)
    if base is None:
        base = fm.predict(values, adapt=True)
    jac = [np.zeros((len(b), len(space.names))) for b in base]
    theta0 = space.theta(values)
    lo, hi = space.bounds()
    for j, name in enumerate(space.names):
        h = rel_step
        signs = _signs(theta0[j], h, hi[j])

        def at(s):
            th = theta0.copy()
            th[j] += s
            return fm.predict(dict(values, **space.values(th)), adapt=False, follow=True)

        cols = None
        for sign in signs:
            try:
                if central and theta0[j] - h >= lo[j] and theta0[j] + h <= hi[j]:
                    plus, minus = at(h), at(-h)
                    cols = [(p - m) / (2 * h) for p, m in zip(plus, minus)]
                else:
                    pert = at(sign * h)
                    cols = [(p - b) / (sign * h) for p, b in zip(pert, base)]
                break
            except SolverError as e:
                if log:
                    log(f"sensitivity of {name}: perturbed run failed ({e}); trying the other side")
        if cols is None:
            fm.model.set(**values)
            raise SolverError(f"cannot compute the sensitivity to {name} at {values[name]:.6g}: "
                              "the solver fails on both sides of the value")
        for i, c in enumerate(cols):
            jac[i][:, j] = c
    fm.model.set(**values)
    return base, jac



def _signs(theta, h, hi) -> tuple:
    """The sides of a forward difference at ``theta``, first choice first: backwards at the
    upper bound."""
    return (1, -1) if theta + h <= hi else (-1,)


def fd_points(values: dict, space: Space, *, rel_step: float = 1e-6) -> list[dict]:
    """The values of the perturbed runs :func:`fd_jacobian` solves first (forward differences,
    one per parameter; what a diagnosis may solve ahead, :func:`ngcart.loop.forward.solve_ahead`)."""
    theta0 = space.theta(values)
    _, hi = space.bounds()
    out = []
    for j in range(len(space.names)):
        th = theta0.copy()
        th[j] += _signs(theta0[j], rel_step, hi[j])[0] * rel_step
        out.append(dict(values, **space.values(th)))
    return out


def sensitivities(fm: ForwardModel, values: dict, space: Space, *, method: str = "auto",
                  adapt: bool = True, follow: bool = False, base=None, rel_step: float = 1e-6,
                  log=None):
    """(prediction, per-run d prediction / d theta, method used).

    method: "tangent", "fd" or "auto" (tangent-linear when the model supports it).  adapt: the
    tangent run adapts its grid (else it replays ``fm.grids``, ``follow``ing the contact active
    sets they settled on: ForwardModel.simulate); ``base``: see fd_jacobian.
    """
    values = dict(fm.model.values, **values)
    if method == "tangent" or (method == "auto" and fm.tangent_supported()):
        pred, jac = fm.tangent_jacobian(values, space.names, adapt=adapt, follow=follow)
        dv = space.dvalue_dtheta(values)
        return pred, [j * dv for j in jac], "tangent-linear"
    if base is None and not adapt:
        base = fm.predict(values, adapt=False, follow=follow)
    pred, jac = fd_jacobian(fm, values, space, base=base, rel_step=rel_step, log=log)
    return pred, jac, "finite differences"
