"""``viscoelastic``: flow-independent viscoelasticity of the solid matrix (two relaxation branches).

The paper lists intrinsic (flow-independent) viscoelasticity among the effects its model lacks.
Quasi-linear viscoelasticity of the drained solid with the reduced relaxation function

    G(t) = 1 + g1 exp(-t/tau1) + g2 exp(-t/tau2)

applied to the elastic stress of the base solid S_e (the second Piola-Kirchhoff stress of the
neo-Hookean matrix in finite strain, the Cauchy stress 2 mu eps + lam tr(eps) I in small strain;
with depth_modulus, E is the local E(x)):

    S(t) = S_e(t) + sum_i h_i(t),   h_i(t) = int_0^t g_i exp(-(t - s)/tau_i) dS_e/ds ds.

So the instantaneous solid stiffness is (1 + g1 + g2) times the elastic one and the equilibrium
stiffness is the elastic one (E stays the equilibrium modulus).  Time discretisation (Simo 1987,
Comput Methods Appl Mech Eng 60:153; FEBio's FEViscoElasticMaterial), exact when S_e varies
linearly over a step:

    h_i^n = exp(-dt/tau_i) h_i^{n-1} + g_i (1 - exp(-dt/tau_i)) tau_i/dt (S_e^n - S_e^{n-1}).

The residual gets int sum_i h_i^n : delta E dV (delta E = sym(F^T Grad v) or eps(v)).

Branches: two, (g1, tau1) and (g2, tau2); both g null 0 (g2 defaults to 0, so one branch is on
when the effect is added).  tau has no null (a branch is off when its g is 0).  Fibril and other
effect stresses are elastic (not relaxed).

Implementation: the internal variables are stored one step behind, in L2 fields of order 2k
(``FormContext.history_field``), so the update needs only the displacement history the device
keeps: while solving step n the form evaluates h^{n-1} from the stored h^{n-2} and
(u_{n-1}, u_{n-2}), then h^n from h^{n-1} and the trial u; after the step is accepted, h^{n-1}
is projected into the store.  The projection is exact for small strain on straight-sided
elements in plane strain (S_e is a polynomial of degree k there) and an O(h^{2k+1}) approximation
otherwise (axisymmetric hoop terms, finite strain).

Check (tests/test_effects_viscoelastic.py): a drained test (permeability 1e4 times the base) in
confined and unconfined compression against the closed-form relaxation of the solid alone,
F(t) = F_e * [t + sum_i g_i tau_i (1 - exp(-t/tau_i))]/t0 on the ramp (superposed after it).
"""
from __future__ import annotations

import math

from ngsolve import CF, GridFunction, IfPos, Id, InnerProduct, Inv, Parameter, Trace, exp, log

from ..kinematics import displacement_gradient
from ..parameters import Param
from .base import Effect, register

NBRANCH = 2


def elastic_stress(model, kin, ctx):
    """Stress of the base solid: S = mu (I - C^-1) + lam ln(J) C^-1 (finite, 2nd Piola-Kirchhoff,
    from psi = mu/2 (I1 - 3) - mu ln J + lam/2 (ln J)^2) or 2 mu eps + lam tr(eps) I (small)."""
    E, nu = model.modulus(ctx), model.P["nu"]
    mu, lam = E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))    # as ngcart.model.lame
    if kin.finite:
        Ci = Inv(kin.C)
        return mu * (Id(3) - Ci) + lam * log(kin.J) * Ci
    eps = kin.eps
    return 2 * mu * eps + lam * Trace(eps) * Id(3)


def _factor(x):
    """(1 - exp(-x))/x, accurate also for small x."""
    return IfPos(x - 1e-4, (1 - exp(-x)) / x, 1 - x / 2 + x * x / 6)


@register
class Viscoelastic(Effect):
    """Flow-independent viscoelastic solid, G(t) = 1 + g1 e^(-t/tau1) + g2 e^(-t/tau2) (QLV, Simo 1987).

    g1, g2: relative stiffness of the branches (null 0); tau1, tau2: relaxation times.
    """

    name = "viscoelastic"
    params = (
        Param("g1", 1.0, "dimensionless", (0.0, 100.0), null=0.0,
              description="viscoelastic branch 1: relative stiffness (instantaneous/elastic - 1)"),
        Param("tau1", 10.0, "time", (1e-6, 1e8), log=True,
              description="viscoelastic branch 1: relaxation time"),
        Param("g2", 0.0, "dimensionless", (0.0, 100.0), null=0.0,
              description="viscoelastic branch 2: relative stiffness (0: off)"),
        Param("tau2", 100.0, "time", (1e-6, 1e8), log=True,
              description="viscoelastic branch 2: relaxation time"),
    )
    linear = True

    def residual(self, fc):
        model, ctx, axi = fc.model, fc.ctx, fc.axisymmetric
        P = model.P
        kin, k1, k2 = fc.kin, fc.kin_hist[0], fc.kin_hist[1]
        Se, Se1, Se2 = (elastic_stress(model, k, ctx) for k in (kin, k1, k2))
        H = displacement_gradient(fc.v, axi)
        if kin.finite:
            dE = 0.5 * (kin.F.trans * H + H.trans * kin.F)
        else:
            dE = 0.5 * (H + H.trans)
        total = 0
        for i in range(1, NBRANCH + 1):
            g, tau = P[f"g{i}"], P[f"tau{i}"]
            x = fc.dt / tau
            A, B = exp(-x), g * _factor(x)
            stored = fc.history_field(9)                     # h_i^{n-2}
            Ap, Bp = Parameter(0.0), Parameter(0.0)          # factors of step n-1
            stored_cf = CF(tuple(stored[j] for j in range(9)), dims=(3, 3))
            h_prev = Ap * stored_cf + Bp * (Se1 - Se2)       # h_i^{n-1}
            h_now = A * h_prev + B * (Se - Se1)              # h_i^n (trial)
            total = total + InnerProduct(h_now, dE)
            fc.on_accept(_updater(stored, h_prev, Ap, Bp, fc.dt, g, tau))
            fc.on_reset(lambda Ap=Ap, Bp=Bp: (Ap.Set(0.0), Bp.Set(0.0)))
        return total


def _updater(stored, h_prev, Ap, Bp, dt, g, tau):
    """After step n: store h^{n-1} (needs u_{n-1}, u_{n-2}: called before the history shift),
    and remember step n's factors for h^n."""
    tmp = GridFunction(stored.space)
    flat = CF(tuple(h_prev[i, j] for i in range(3) for j in range(3)))

    def update():
        tmp.Set(flat)
        stored.vec.data = tmp.vec
        x = dt.Get() / tau.Get()
        Ap.Set(math.exp(-x))
        Bp.Set(g.Get() * (-math.expm1(-x) / x))
    return update
