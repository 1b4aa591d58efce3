"""Tangent-linear (forward) parameter sensitivities along a trajectory.

At every accepted step the discrete residual R_n(x_n; u_{n-1}, u_{n-2}; theta) = 0 holds, so the
sensitivity s_n = dx_n/dtheta solves

    J_n s_n = -( dR_n/dtheta + c1 dR/du_{n-1} s_{n-1} + c2 dR/du_{n-2} s_{n-2} ),

with J_n the Newton tangent at the converged state: its factorisation is reused (one back
substitution per parameter and step).  dR/dtheta is the residual form of the model's integrands
differentiated symbolically with ``cf.Diff(parameter)`` (forms built once); the history terms
are the directional derivatives of the volumetric history c1 vol(u1) + c2 vol(u2) of the BDF
mass balance.  Effects whose terms carry internal variables (extra residuals or step energies,
e.g. viscoelasticity) are not supported: :func:`supported` says so and callers use finite
differences.  The accuracy is that of the Newton solution (1e-10 relative increments).
"""
from __future__ import annotations

import numpy as np
from ngsolve import BilinearForm, GridFunction, Parameter, Variation, dx

from ..effects.base import Effect
from ..kinematics import Kinematics, displacement_gradient
from .forms import biphasic_integrands


def supported(model, fc=None) -> bool:
    """True when every effect acts through energy/modulus/permeability hooks only (with the form
    context ``fc`` of a built problem: residual hooks that added no term, e.g. a check run on
    accept, do not count)."""
    terms = getattr(fc, "terms", None)
    return all((type(e).residual is Effect.residual or (terms is not None and not terms["residuals"]))
               and getattr(type(e), "step_energy", Effect.step_energy) is Effect.step_energy
               for e in model.effects)


class TangentLinear:
    """Sensitivities of the solution of ``problem`` to the model parameters ``names``."""

    def __init__(self, problem, names):
        if not supported(problem.model, problem.fc):
            raise ValueError("tangent-linear sensitivities need effects without internal "
                             "variables; use finite differences")
        self.problem, self.names = problem, tuple(names)
        fc, X = problem.fc, problem.X
        terms = getattr(fc, "terms", None) or biphasic_integrands(fc)
        self.forms = {}
        for name in self.names:
            P = problem.model.P[name]
            a = BilinearForm(X)
            a += Variation(terms["energy"].Diff(P).Compile() * dx)
            a += terms["darcy"].Diff(P).Compile() * dx
            self.forms[name] = a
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
            b = BilinearForm(X)
            b += hist.Compile() * dx
            self.hist_forms[name] = b
        self.sens = {n: problem.gf.vec.CreateVector() for n in self.names}
        self._rhs = problem.gf.vec.CreateVector()
        self._tmp = problem.gf.vec.CreateVector()
        self.reset()

    def reset(self):
        """Zero sensitivities (the initial state does not depend on the parameters)."""
        for n in self.names:
            self.sens[n][:] = 0.0
            for g in self.s_hist[n]:
                g.vec[:] = 0.0
        self.force, self.delta = {n: [0.0] for n in self.names}, {n: [0.0] for n in self.names}

    def step(self, inverse, free):
        """Advance every sensitivity by one accepted step (call before the history shifts)."""
        prob = self.problem
        x = prob.gf.vec
        mask = None
        grad = prob.force_gradient()          # d(force)/d(state) at the converged state
        for name in self.names:
            self.forms[name].Apply(x, self._rhs)
            self.hist_forms[name].Apply(x, self._tmp)      # no trial dependence: x is a dummy
            self._rhs.data += self._tmp
            r = self._rhs.FV().NumPy()
            if mask is None:
                mask = np.array([free[i] for i in range(len(free))], dtype=bool)
            r[~mask] = 0.0
            s = self.sens[name]
            s.data = -1.0 * (inverse * self._rhs)
            # the history of the sensitivities follows the history of u
            s1, s2 = self.s_hist[name]
            s2.vec.data = s1.vec
            s1.vec.FV().NumPy()[:] = s.FV().NumPy()[prob.blocks["u"]]
            self.force[name].append(float(np.dot(grad, s.FV().NumPy())))
            self.delta[name].append(float(s[prob.delta_dof]))
