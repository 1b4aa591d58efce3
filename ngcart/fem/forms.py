"""The volume terms of the biphasic model, shared by every loading device (platen, indenter).

Per time step (total Lagrangian when finite; the mass balance is discretised by a BDF formula
  d/dt vol ~ (vol - c1 vol_{n-1} - c2 vol_{n-2}) / theta  and multiplied by -theta):
  stationarity of   int [psi(F) - p vol] dV                       (solid + pressure coupling)
  plus residuals    int (c1 vol1 + c2 vol2) q dV                  (history part of -p (vol - vol_hist))
                  - theta int k J C^-1 Grad p . Grad q dV         (Darcy, Q = -k J C^-1 Grad p)
                  + each effect's own residual term.
With constant k the linearised system is symmetric (Mow et al. 1980, mixture theory with
incompressible constituents; total Lagrangian pull-back as in FEBio's biphasic solver).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from ngsolve import L2, GridFunction, InnerProduct, Parameter, Variation, dx, y

from ngcart.physics.kinematics import kinematics, measure, scalar_gradient


@dataclass
class FormContext:
    """Everything a term needs: symbols, step parameters, history, and the model context.

    dt: the current step size (s); theta, c1, c2: BDF coefficients; u_hist: displacements at
    t_{n-1}, t_{n-2}; kin / kin_prev: kinematics of the trial function and of u_{n-1}; ctx: the
    model context; solid: the drained solid's law (:class:`ngcart.physics.solid.SolidLaw`);
    state: the device's displacement GridFunction (the converged u_n when the state checks and
    accept callbacks run), or None.  Effects that carry internal variables ask for them with
    :meth:`history_field` and update them in a callback registered with :meth:`on_accept`.
    The device calls :meth:`check_state` (the effects' ``state_check`` hooks) on every
    converged step before it accepts it, then the accept callbacks; the reset callbacks when it
    returns to t = 0.
    """

    mesh: object
    model: object
    order: int
    axisymmetric: bool
    thickness: float
    u: object
    p: object
    v: object
    q: object
    u_hist: tuple
    dt: Parameter = field(default_factory=lambda: Parameter(1.0))
    theta: Parameter = field(default_factory=lambda: Parameter(1.0))
    c1: Parameter = field(default_factory=lambda: Parameter(1.0))
    c2: Parameter = field(default_factory=lambda: Parameter(0.0))
    accept_callbacks: list = field(default_factory=list)
    reset_callbacks: list = field(default_factory=list)
    #: the internal-variable fields of :meth:`history_field` (checkpoints store them)
    fields: list = field(default_factory=list)
    state: object = None
    #: the integrands of the model's terms once :meth:`integrands` built them, else None
    terms: dict | None = field(default=None, init=False)

    def __post_init__(self):
        axi, finite = self.axisymmetric, self.model.finite
        self.w = measure(axi)
        self.kin = kinematics(self.u, axisymmetric=axi, finite=finite)
        self.kin_hist = tuple(kinematics(g, axisymmetric=axi, finite=finite) for g in self.u_hist)
        self.ctx = self.model.context(depth=(self.thickness - y) / self.thickness, axisymmetric=axi)
        self.solid = self.model.solid_law(self.ctx)
        self.state_checks = [c for c in (e.state_check(self) for e in self.model.effects)
                             if c is not None]

    @property
    def kin_prev(self):
        return self.kin_hist[0]

    def integrands(self) -> dict:
        """:func:`biphasic_integrands` of this context, built once (the effects' hooks run once:
        the forms of the device and the tangent-linear sensitivities share them)."""
        if self.terms is None:
            self.terms = biphasic_integrands(self)
        return self.terms

    def history_field(self, components: int = 9) -> GridFunction:
        """A discontinuous field (L2, order 2k) for an internal variable; zeroed on reset."""
        gf = GridFunction(L2(self.mesh, order=2 * self.order, dim=components))
        self.reset_callbacks.append(lambda: gf.vec.FV().NumPy().fill(0.0))
        self.fields.append(gf)
        return gf

    def on_accept(self, fn):
        self.accept_callbacks.append(fn)

    def on_reset(self, fn):
        self.reset_callbacks.append(fn)

    def check_state(self):
        """Run the effects' state checks on the converged state (each raises SolverError when
        the state is not physical)."""
        for check in self.state_checks:
            check()


def biphasic_integrands(fc: FormContext) -> dict:
    """The integrands of the model's terms (per unit reference volume, times the weight w).

    energy: a (pseudo-)energy whose Variation gives the solid and coupling residuals;
    history: c1 vol1 + c2 vol2 times q (no trial function); darcy: -theta k J C^-1 Grad p . Grad q;
    residuals: the effects' extra residual integrands.  Used to build the residual form (whose
    differences in a parameter give the tangent-linear parameter terms, ngcart.fem.tangent).
    """
    model, kin, w, p, q = fc.model, fc.kin, fc.w, fc.p, fc.q
    vol_hist = fc.c1 * fc.kin_hist[0].vol + fc.c2 * fc.kin_hist[1].vol
    energy = fc.solid.energy(kin) - p * kin.vol
    for effect in model.effects:        # pseudo-energies of the step (e.g. viscoelastic stresses)
        extra = effect.step_energy(fc)
        if extra is not None:
            energy = energy + extra
    k = model.permeability(kin, fc.ctx)
    darcy = fc.theta * k * InnerProduct(kin.darcy_tensor() * scalar_gradient(p),
                                        scalar_gradient(q))
    residuals = [t * w for t in (e.residual(fc) for e in model.effects) if t is not None]
    return {"energy": energy * w, "history": vol_hist * q * w, "darcy": -darcy * w,
            "residuals": residuals}


def add_biphasic_terms(a, fc: FormContext, compiled):
    """Add the solid, coupling, Darcy and effect terms to the BilinearForm ``a``.

    ``compiled`` is an :class:`IntegrandCompiler`.
    """
    terms = fc.integrands()
    a += Variation(compiled(terms["energy"]) * dx)
    a += compiled(terms["history"], heavy=False) * dx       # no trial function: not in the tangent
    a += compiled(terms["darcy"]) * dx
    for term in terms["residuals"]:
        a += compiled(term) * dx
    return a
