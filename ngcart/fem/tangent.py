"""Tangent-linear (forward) parameter sensitivities along a trajectory.

At every accepted step the discrete residual R_n(x_n; u_{n-1}, u_{n-2}; theta) = 0 holds, so the
sensitivity s_n = dx_n/dtheta solves

    J_n s_n = -( dR_n/dtheta + c1 dR/du_{n-1} s_{n-1} + c2 dR/du_{n-2} s_{n-2} ),

with J_n the Newton tangent at the converged state: its factorisation is reused (one back
substitution per parameter and step).  dR/dtheta is a residual difference in the parameter at
the converged state (:class:`TangentLinear`); the history terms
are the directional derivatives of the volumetric history c1 vol(u1) + c2 vol(u2) of the BDF
mass balance.  Effects whose terms carry internal variables (extra residuals or step energies,
e.g. viscoelasticity) are not supported: :func:`supported` says so and callers use finite
differences.  The accuracy is that of the Newton solution (1e-10 relative increments) and of
the residual difference that gives dR/dtheta (:class:`TangentLinear`).

The null replay (:class:`ParameterTerms`, then :class:`StoredReplay`) gives the sensitivities
of moved structures at their nulls -- which reproduce a recorded model -- along that model's
recorded states, with no Newton iteration (the score tests of ngcart.loop.moves).
"""
from __future__ import annotations

import numpy as np
from ngsolve import BilinearForm, GridFunction, Parameter, dx

from ngcart.physics.effects.base import Effect
from ngcart.physics.kinematics import Kinematics, displacement_gradient


def supported(model, fc=None) -> bool:
    """True when every effect acts through solid/permeability hooks (and state checks) only
    (with the form context ``fc`` of a built problem: residual hooks that added no term, e.g. a
    version-1 check run on accept, do not count)."""
    terms = fc.terms if fc is not None else None
    return all((type(e).residual is Effect.residual or (terms is not None and not terms["residuals"]))
               and getattr(type(e), "step_energy", Effect.step_energy) is Effect.step_energy
               for e in model.effects)


class _Propagator:
    """The recursion J_n s_n = -(rhs_n + c1 dR/du_{n-1} s_{n-1} + c2 dR/du_{n-2} s_{n-2}) for
    the parameters ``names``; subclasses give the parameter term rhs_n (:meth:`_param_rhs`)."""

    def __init__(self, problem, names):
        self.problem, self.names = problem, tuple(names)
        fc = problem.fc
        # d/de [c1 vol(u1 + e1 s1) + c2 vol(u2 + e2 s2)] q w at e = 0: directional history terms
        self.s_hist = {n: (GridFunction(problem.V), GridFunction(problem.V)) for n in self.names}
        self.hist_forms = {}
        axi, finite = problem.axisymmetric, problem.model.finite
        e1, e2 = Parameter(0.0), Parameter(0.0)
        u1, u2 = problem.u_hist
        q, w = fc.q, fc.w
        for name, (s1, s2) in self.s_hist.items():
            # H is linear in u: H(u + e s) = H(u) + e H(s)
            k1 = Kinematics(displacement_gradient(u1, axi) + e1 * displacement_gradient(s1, axi), finite)
            k2 = Kinematics(displacement_gradient(u2, axi) + e2 * displacement_gradient(s2, axi), finite)
            hist = (fc.c1 * k1.vol.Diff(e1) + fc.c2 * k2.vol.Diff(e2)) * q * w
            b = BilinearForm(problem.X)
            b += hist.Compile() * dx
            self.hist_forms[name] = b
        self.sens = {n: problem.gf.vec.CreateVector() for n in self.names}
        self._rhs = problem.gf.vec.CreateVector()
        self._tmp = problem.gf.vec.CreateVector()
        self._mask = None
        self.reset()

    def reset(self):
        """Zero sensitivities (the initial state does not depend on the parameters)."""
        for n in self.names:
            self.sens[n][:] = 0.0
            for g in self.s_hist[n]:
                g.vec[:] = 0.0
        self.force, self.delta = {n: [0.0] for n in self.names}, {n: [0.0] for n in self.names}

    def _param_rhs(self, name, x):
        """Write dR_n/d(parameter ``name``) at the state ``x`` into ``self._rhs``."""
        raise NotImplementedError

    def step(self, inverse, free):
        """Advance every sensitivity by one accepted step (call before the history shifts)."""
        if not self.names:              # a replay that only wants the cut steps (ForwardModel.replay)
            return
        prob = self.problem
        x = prob.gf.vec
        if self._mask is None or self._mask[0] is not free:
            self._mask = (free, np.array([free[i] for i in range(len(free))], dtype=bool))
        mask = self._mask[1]
        grad = prob.force_gradient()          # d(force)/d(state) at the converged state
        ublk = prob.blocks["u"]
        for name in self.names:
            self._param_rhs(name, x)
            self.hist_forms[name].Apply(x, self._tmp)      # no trial dependence: x is a dummy
            self._rhs.data += self._tmp
            r = self._rhs.FV().NumPy()
            r[~mask] = 0.0
            s = self.sens[name]
            s.data = -1.0 * (inverse * self._rhs)
            # the history of the sensitivities follows the history of u
            s1, s2 = self.s_hist[name]
            s2.vec.data = s1.vec
            sn = s.FV().NumPy()
            s1.vec.FV().NumPy()[:] = sn[ublk]
            self.force[name].append(float(np.dot(grad, sn)))
            self.delta[name].append(float(sn[prob.delta_dof]))


class TangentLinear(_Propagator):
    """Sensitivities of the solution of ``problem`` to the model parameters ``names``.

    dR_n/dtheta by a central residual difference at the converged state, (R(x_n; theta + h) -
    R(x_n; theta - h)) / 2h with h = PARAM_STEP x max(|theta|, |default|) (two residual
    evaluations per parameter and step; truncation ~h^2, round-off ~1e-12 relative).  Not
    NGSolve's symbolic ``cf.Diff(parameter)``: on the indenter's plane-strain forms with a
    depth-dependent modulus the derivative of the energy (matrix - p vol) differed from the sum
    of its terms' derivatives, dR/dE by 2.6 %, the force sensitivities to the depth parameters
    by 7-120 % of their peak (NGSolve 6.2.2608; tests/test_tangent_indentation.py)."""

    #: relative parameter step of the central residual difference
    PARAM_STEP = 1e-4

    def __init__(self, problem, names):
        if not supported(problem.model, problem.fc):
            raise ValueError("tangent-linear sensitivities need effects without internal "
                             "variables; use finite differences")
        cat = problem.model.catalog
        self._scale = {n: abs(cat[n].default) or 1.0 for n in names}
        self._r = problem.gf.vec.CreateVector()
        super().__init__(problem, names)

    def _param_rhs(self, name, x):
        P = self.problem.model.P[name]
        v = P.Get()
        h = self.PARAM_STEP * max(abs(v), self._scale[name])
        try:
            P.Set(v + h)
            self.problem.a.Apply(x, self._rhs)
            P.Set(v - h)
            self.problem.a.Apply(x, self._r)
        finally:
            P.Set(v)
        r = self._rhs.FV().NumPy()
        r -= self._r.FV().NumPy()
        r /= 2 * h


class ParameterTerms:
    """Pass one of the null replay: along states recorded from the model a null reproduces
    (``replay``: per step (state x_n, residual R(x_n), contact set) of that model,
    ``integrate(..., record=...)``), the parameter term of every step,

        dR_n/d value = (R(x_n; null + step) - R_null(x_n)) / step,

    one residual evaluation of the moved structure (its model sits at null + ``step`` for the
    whole replay, so internal variables, e.g. a viscoelastic branch's stress history, evolve
    along the recorded states as they would to first order in ``step``): exact for a residual
    affine in the parameter (a branch amplitude, a modulus), O(step) otherwise.  No
    factorisation and no solve: :class:`StoredReplay` takes the terms of many moves through one
    factorised tangent per step.  The stepper's ``tangent`` in a replay (``integrate(...,
    replay=..., tangent=...)``)."""

    def __init__(self, problem, step: float, replay):
        self.problem, self.value_step, self.replay = problem, float(step), replay
        self._r = problem.gf.vec.CreateVector()
        self.reset()

    def reset(self):
        self.terms, self._k = [], 0

    def factorisation(self, newton, free, key):
        return None                         # nothing is solved in this pass

    def step(self, inverse, free):
        self.problem.a.Apply(self.problem.gf.vec, self._r)
        r = self._r.FV().NumPy().copy()
        r -= self.replay[self._k][1]
        r /= self.value_step
        self.terms.append(r)
        self._k += 1


class StoredReplay(_Propagator):
    """Pass two of the null replay: the sensitivities to every parameter term in ``terms``
    (name -> the per-step terms of :class:`ParameterTerms`) along the recorded states of this
    problem's model -- the model the nulls reproduce, whose tangent J_n is theirs at the null --
    with the tangent factorised once per step at the recorded state (and contact set) and
    shared by all.  Cost per step: one factorisation, and per term one history form and one
    back-substitution; no Newton iteration (a difference quotient re-solves every step of
    every move).  The recorded model must carry no internal variables (:func:`supported`):
    their history would couple the steps beyond the displacement history propagated here."""

    def __init__(self, problem, terms: dict):
        if not supported(problem.model, problem.fc):
            raise ValueError("a null replay needs a recorded model without internal variables")
        self.terms = terms
        super().__init__(problem, tuple(terms))

    def factorisation(self, newton, free, key):
        """The tangent of the replayed step at the recorded state (``key``: the stepper's cache
        key, which serves where the tangent depends on the step coefficients only)."""
        return newton.jacobian(free, key)[0]

    def reset(self):
        super().reset()
        self._k = 0

    def _param_rhs(self, name, x):
        self._rhs.FV().NumPy()[:] = self.terms[name][self._k]

    def step(self, inverse, free):
        super().step(inverse, free)
        self._k += 1
