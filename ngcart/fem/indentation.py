"""A rigid frictionless cylinder indenting, and sliding over, a plane-strain biphasic strip:
the device (spaces, forms, observables, stepping hooks) and its set-up from an experiment.

Unknowns (one compound space, forms built once; the volume physics is
:func:`ngcart.fem.forms.add_biphasic_terms`):
  u   VectorH1, order k+1   solid displacement (mm); u = 0 on the bottom (fixed, impermeable)
  p   H1, order k           pore pressure (MPa); no Dirichlet condition -- every free surface
                            drains through a seepage (Robin) condition
  lam H1(top), order k+1    contact pressure (contact="lagrange" only)
  d   NumberSpace           indenter depth (mm): the lowest point of the cylinder is at
                            y = thickness - d; prescribed (displacement control) or unknown with
                            the vertical contact force as constraint (force control)

The contact (gap, Gauss-Lobatto collocation, active set, sealed surface) is
:mod:`ngcart.fem.contact`; its Newton solver (active-set loop, Jacobian in parts)
:mod:`ngcart.fem.active_set`.

Drainage (the paper's FLOW subroutine): every free surface (top, left, right) has the
seepage condition  Q.n = c_s p  (outflow per reference area), i.e. the residual
    - theta int c_s p q dA
with c_s = ``seepage`` (1 mm^3/(N s) by default) except where the indenter touches, where
c_s = 0 (sealed, ``seal``: see :mod:`ngcart.fem.contact`).

``drainage="seepage"`` (default) integrates that term with a Gauss rule and switches it at the
Gauss points.  ``drainage="drained"`` imposes p = 0 instead: the same switched term, lumped at
the Gauss-Lobatto points of the pressure's order (for k = 1 the surface nodes; for k these are
the k + 1 points that fix a degree-k p on a segment) with c_s = DRAINED_FACTOR k0 / h_c, so p
vanishes at every free point to ~1/DRAINED_FACTOR of the pore pressures and a point is sealed
when it is in contact itself.  Why not a large ``seepage``: the segment that contains the
contact edge usually has two or more free Gauss points, and a large c_s forces the degree-k p
to vanish at all of them, i.e. on the whole segment: up to one element of the contact zone
drains (docs/validation_febio.md).

Observables: force (vertical contact force, N/mm, compression positive), delta (= d),
fluid_force (pore-pressure share W_p of the contact load: int_contact p (cof F N)_y dA),
contact_edges() (left/right end of the contact zone in current coordinates).
"""
from __future__ import annotations

import math

import ngsolve as ngs
import numpy as np
from ngsolve import (
    BND,
    CF,
    H1,
    SEGM,
    BilinearForm,
    BoundaryFromVolumeCF,
    Det,
    GridFunction,
    IfPos,
    IntegrationRule,
    Inv,
    NumberSpace,
    Parameter,
    Variation,
    VectorH1,
    ds,
    dx,
)

from ngcart.experiment.slide import STATIONARY, SlidePath
from ngcart.fem.active_set import (
    CYCLE_FORCE_FACTOR,
    CYCLE_TOL_FACTOR,
    ActiveSetNewton,
    SplitJacobian,
)
from ngcart.fem.carry import Carrier
from ngcart.fem.contact import (  # noqa: F401 (the contact's names, importable from here too)
    CONTACT_TOL,
    CONTACTS,
    PENALTY_FACTOR,
    SEALS,
    CylinderContact,
    lobatto_points,
    lobatto_rule,
    smallest_segment,
)
from ngcart.fem.device import P_WEIGHT, Device, load_solution_state, solution_state
from ngcart.fem.forms import FormContext, add_biphasic_terms
from ngcart.fem.jit.compiler import IntegrandCompiler
from ngcart.fem.newton import Newton
from ngcart.physics.kinematics import displacement_gradient

#: default seepage coefficient of a free-draining surface (mm^3/(N s)), paper Table 1
SEEPAGE = 1.0
#: while sliding, a step moves the indenter by at most this many surface elements (max_step).
#: From the carried predictor (PREDICTORS) a step of one element converges as well as half a
#: one; from the extrapolated predictor it fails Newton at the leading edge under
#: strain-dependent permeability (that start leaves the contact zone half behind), and 0.5 is
#: its limit (docs/speed.md)
SLIDE_CFL = 1.0
#: Newton's start of a sliding step: the last state carried along with the indenter
#: (ngcart.fem.carry; fields of order <= 2, else extrapolated), or the stepper's extrapolation
#: in time of the fixed-frame states
PREDICTORS = ("carried", "extrapolated")
#: seepage: Robin condition Q.n = c_s p (Gauss points); drained: p = 0 at the free points
DRAINAGES = ("seepage", "drained")
#: drained: c_s = DRAINED_FACTOR k0 / h_c, i.e. p at a free point ~ 1e-6 of the pore pressures
DRAINED_FACTOR = 1e6


class IndentationProblem(CylinderContact, Device):
    """Spaces, forms and observables of a strip under a rigid cylinder (see module docstring).

    mesh: 2D mesh with boundaries ``top`` (articular surface at y = thickness), ``bottom``,
    ``left``, ``right``; radius: indenter radius (mm); path: :class:`ngcart.experiment.slide.SlidePath`
    of the indenter centre (default stationary at x = 0); seepage: c_s of free surfaces;
    h_contact: surface element size under the indenter (default: smallest top segment);
    conditions / pre_swell: the experiment conditions (bath) and the free-swelling pre-step
    (ngcart.fem.swelling: the strip swells with the indenter lifted, then every run starts
    with the indenter touching the swollen surface at x_c(0)); predictor: Newton's start of a
    sliding step (PREDICTORS, :meth:`initial_guess`).
    """

    #: Newton starts from the linear extrapolation of the last two states (Device.start_order),
    #: not the BDF2 predictor's quadratic one: the contact edge crossing nodes and the fibrils'
    #: tension-only switch kink the state's path in time, and the quadratic extrapolation
    #: amplifies the kinks (docs/speed.md); the error estimate keeps the quadratic predictor
    start_order = 1

    def __init__(self, mesh, model, *, radius: float, thickness: float, order: int = 2,
                 contact: str = "lagrange", seepage: float = SEEPAGE,
                 penalty_factor: float | None = None, h_contact: float | None = None,
                 path: SlidePath | None = None, seal: str = "implicit", force_factor: float = 1.0,
                 solver: str | None = None, jit: bool = False, contact_bonus_order: int = 4,
                 slide_cfl: float = SLIDE_CFL, contact_tol: float = CONTACT_TOL,
                 drainage: str = "seepage", conditions: dict | None = None, pre_swell: bool = False,
                 top: str = "top", sides: str = "left|right", bottom: str = "bottom",
                 predictor: str = "carried"):
        if seal not in SEALS:
            raise ValueError(f"seal must be one of {SEALS}")
        if contact not in CONTACTS:
            raise ValueError(f"contact must be one of {CONTACTS}")
        if drainage not in DRAINAGES:
            raise ValueError(f"drainage must be one of {DRAINAGES}")
        if predictor not in PREDICTORS:
            raise ValueError(f"predictor must be one of {PREDICTORS}")
        super().__init__(mesh, model, order=order, axisymmetric=False, thickness=thickness,
                         force_factor=force_factor, solver=solver, conditions=conditions,
                         pre_swell=pre_swell)
        self.contact, self.drainage = contact, drainage
        self.radius, self.seal = float(radius), seal
        self._compiled = IntegrandCompiler(jit)     # jit: machine-code integrands
        self.top, self.sides = top, sides
        self.penalty_factor = float(PENALTY_FACTOR[contact] if penalty_factor is None
                                    else penalty_factor)
        self.slide_cfl, self.contact_tol = slide_cfl, contact_tol
        self.bonus = contact_bonus_order
        self.h_contact = float(h_contact) if h_contact else smallest_segment(mesh, top)
        self.path = path or STATIONARY
        self.predictor, self._carrier = predictor, None
        V = VectorH1(mesh, order=order + 1, dirichlet=bottom)
        Q = H1(mesh, order=order)
        # the depth on the top only: a global dof on every element would make its row dense
        N = NumberSpace(mesh, definedon=mesh.Boundaries(top))
        spaces = [V, Q]
        if contact == "lagrange":
            spaces.append(H1(mesh, order=order + 1, definedon=mesh.Boundaries(top)))
        spaces.append(N)
        self.X = ngs.FESpace(spaces)
        self.V = V
        self.gf = GridFunction(self.X)
        self.u_hist = (GridFunction(V), GridFunction(V))
        self.load = Parameter(0.0)             # indenter force of the computational domain (N/mm)
        if drainage == "drained":
            seepage = DRAINED_FACTOR * self.model.values["k0"] / self.h_contact
        self.c_free = Parameter(float(seepage))
        offs = np.cumsum([0] + [sp.ndof for sp in spaces])
        self.blocks = {"u": slice(offs[0], offs[1]), "p": slice(offs[1], offs[2])}
        self.blocks["l"] = slice(offs[2], offs[3]) if contact == "lagrange" else slice(offs[2], offs[2])
        self.blocks["d"] = slice(offs[-2], offs[-1])
        self.delta_dof = int(offs[-2])
        self.top_length = ngs.Integrate(CF(1), mesh, BND, definedon=mesh.Boundaries(top))
        self._force_control = False
        # Gauss rule of the fluid load support, and rule of the switched seepage (the same
        # Gauss rule, or the lumping points of drainage="drained"): the sealed set is checked
        # at exactly the seepage points
        self._seal_rule = IntegrationRule(SEGM, 2 * order + 2 + contact_bonus_order)
        self._seep_rule = lobatto_rule(order) if drainage == "drained" else self._seal_rule
        self._init_contact(self._seep_rule)
        self._build_forms()

    # -- forms ------------------------------------------------------------------------------
    def _build_forms(self):
        trial, test = self.X.TnT()
        u, p, _, _ = self._split(trial)
        v, q, _, _ = self._split(test)
        fc = FormContext(self.mesh, self.model, self.order, False, self.thickness,
                         u, p, v, q, self.u_hist, state=self.gf.components[0])
        self.fc = fc
        self.theta, self.c1, self.c2, self.dt = fc.theta, fc.c1, fc.c2, fc.dt
        a = BilinearForm(self.X)
        add_biphasic_terms(a, fc, self._compiled)
        # the Jacobian in parts (see assemble_jacobian): solid (theta-free), Darcy per unit
        # theta, and the surface terms that switch with the contact state
        terms = fc.terms
        self.a_solid, self.a_darcy, self.a_bnd = (BilinearForm(self.X) for _ in range(3))
        self.a_solid += Variation(self._compiled(terms["energy"]) * dx)
        for term in terms["residuals"]:
            self.a_solid += self._compiled(term) * dx
        self.a_darcy += self._compiled(terms["darcy"]) * dx
        dsg = ds(self.top, intrules={SEGM: self._seal_rule})
        self._dseep = ds(self.top, intrules={SEGM: self._seep_rule})
        contact, ind_implicit = self._contact_terms(trial, test, self.load / self.top_length, dsg)
        cs_top = self._seal_coefficient(ind_implicit, self.c_free)
        seep_top = self._compiled(-fc.theta * cs_top * p * q, heavy=False) * self._dseep
        for form in (a, self.a_bnd):
            form += contact
            form += seep_top
        if self.sides:
            seep_sides = self._compiled(-fc.theta * self.c_free * p * q, heavy=False) * ds(
                self.sides, intrules={SEGM: self._seep_rule})
            a += seep_sides
            self.a_darcy += seep_sides
        self.a = a
        self.split_jacobian = SplitJacobian(a, self.a_solid, self.a_darcy, self.a_bnd, self.theta,
                                            self.model, self.gf)
        # observables on the solution
        uh, ph, lh, dh = self._split(self.gf.components)
        gh, nh = self.gap(uh, dh)
        self._active = IfPos(self._contact_arg(uh, lh, dh), 1.0, 0.0)
        self._pc = lh if self.contact == "lagrange" else self.eps * IfPos(-gh, -gh, 0.0)
        self._fz = self._pc * (-nh[1])
        H = BoundaryFromVolumeCF(displacement_gradient(uh, False))
        if self.model.finite:
            F = ngs.Id(3) + H
            cofN_y = (Det(F) * Inv(F).trans * CF((0, 1, 0)))[1]
        else:
            cofN_y = CF(1.0)
        self._wp = self._active * ph * cofN_y
        self._dsg = dsg

    def _integrate(self, cf, measure) -> float:
        return ngs.Integrate(cf * measure, self.mesh)

    def assemble_jacobian(self, refresh: bool = False) -> bool:
        """Write the Newton tangent at the current state into ``self.a.mat``
        (:meth:`ngcart.fem.active_set.SplitJacobian.assemble`); True when the volume parts were
        (re)assembled at this state."""
        return self.split_jacobian.assemble(refresh)

    @property
    def jacobian_version(self) -> int:
        """Changes whenever the lagged volume tangent is re-assembled or forgotten
        (:attr:`ngcart.fem.active_set.SplitJacobian.version`)."""
        return self.split_jacobian.version

    def invalidate_jacobian(self):
        """Forget the lagged volume tangent: the next factorisation assembles it afresh (called
        at checkpoints, so that a resumed run repeats the uninterrupted one exactly)."""
        self.split_jacobian.invalidate()

    def make_newton(self, tol: float):
        """The nonlinear solver the stepper uses for this device."""
        if self.contact == "lagrange":
            return ActiveSetNewton(self, tol=tol)
        return Newton(self, tol=tol, linear=False)     # the tangent changes with the contact

    def newton_options(self, rtol: float, *, cuts_grid: bool = False) -> dict:
        """A cycling contact active set is accepted at its least nodal violation up to
        max(CYCLE_TOL_FACTOR x contact_tol, rtol) (:meth:`ActiveSetNewton.solve`); in a grid
        replay that would cut the step (``cuts_grid``), else at its least misplaced contact force
        up to CYCLE_FORCE_FACTOR x rtol of the load's force scale: the step's own error
        allowance.  (An adaptive run retries the step shorter instead, and a difference
        quotient's perturbed run must settle as its base did.)"""
        options = {"cycle_tol": max(CYCLE_TOL_FACTOR * self.contact_tol, rtol)}
        if cuts_grid:
            options["cycle_force_tol"] = CYCLE_FORCE_FACTOR * rtol
        return options

    #: recorded states replay with their recorded contact sets; the tangent is factorised at
    #: every replayed step (it changes with the set and, through the gap, with the state)
    supports_null_replay = True

    # -- degrees of freedom -----------------------------------------------------------------
    def free_dofs(self, force_control: bool):
        self._force_control = bool(force_control)
        return super().free_dofs(force_control)

    def prepare(self, t: float):
        """Before every step attempt at time t (the state holds the predictor): move the
        indenter to x_c(t); under force control make sure the predicted state touches (the
        depth equation is singular without contact); freeze the predicted seal set."""
        self.xc.Set(self.path(t))
        if self._force_control and not self._touching():
            self._touch()
        if self.seal == "predicted":
            self.state_seal.vec.data = self.gf.vec

    def initial_guess(self, t: float, x, tn: float, xpred):
        """While sliding (predictor "carried"): the accepted state x at t carried by the
        indenter's move x_c(tn) - x_c(t) (:class:`ngcart.fem.carry.Carrier`), the depth as
        extrapolated; else the stepper's extrapolation ``xpred``."""
        s = float(self.path(tn)) - float(self.path(t))
        if self.predictor != "carried" or s == 0.0:
            return xpred
        if self._carrier is None:
            fields = (0, 1, 2) if self.contact == "lagrange" else (0, 1)
            self._carrier = Carrier(self.gf, fields, boundary=(2,) if self.contact == "lagrange" else ())
        if not self._carrier.supported:
            return xpred
        out = self._carrier.carry(x, s)
        out[self.blocks["d"]] = xpred[self.blocks["d"]]
        return out

    # -- time step control ------------------------------------------------------------------
    def slide_step(self, speed: float) -> float:
        """The step (s) in which the indenter, sliding at ``speed`` (mm/s), moves slide_cfl
        surface elements: slide_cfl h_c / v."""
        return self.slide_cfl * self.h_contact / speed

    def max_step(self, t: float) -> float:
        """Largest step from t: while sliding the indenter moves at most slide_cfl surface
        elements (h_c) per step, and steps land on the slide's reversals."""
        v = abs(self.path.velocity(t * (1 + 1e-12) + 1e-15))
        out = math.inf
        if v > 0:
            out = self.slide_step(v)
        kinks = self.path.kinks
        nxt = kinks[kinks > t * (1 + 1e-12) + 1e-12]
        if nxt.size:
            rest = float(nxt[0] - t)
            if rest < out:
                out = rest
            elif rest < 1.5 * out:             # no sliver step before a reversal
                out = rest / 2
        return out

    def time_error_weights(self, t: float) -> tuple[float, float]:
        """Weights (observable, pore-pressure field) of the stepper's local-error estimate for
        the step ending at t.  While the indenter slides, the pressure field is carried along
        with it; its extrapolation in the fixed frame then measures that advection, which
        :meth:`max_step` limits already (the contact moves at most slide_cfl h_c per step), so
        only the observable (the depth under force control) is estimated."""
        if abs(self.path.velocity(t * (1 - 1e-12))) > 0:
            return 1.0, 0.0
        return 1.0, P_WEIGHT

    @property
    def loaded_area(self) -> float:
        """Estimated contact length: the chord at a depth of 10 % of the thickness (mm)."""
        return 2 * math.sqrt(2 * self.radius * 0.1 * self.thickness) * self.force_factor

    # -- observables ------------------------------------------------------------------------
    @property
    def force(self) -> float:
        """Vertical indenter force, positive in compression (N/mm)."""
        return self.force_factor * self._integrate(self._fz, self.ds_contact)

    def force_gradient(self) -> np.ndarray:
        """d(force)/d(state) at the current solution (the tangent-linear force sensitivity is
        its product with the state's sensitivity): the linearisation of
        force_factor int p_c (-n_y) dA, p_c the contact pressure (lam, or eps <-g>_+)."""
        if getattr(self, "_force_form", None) is None:
            u, _, lam, d = self._split(self.X.TrialFunction())
            g, n = self.gap(u, d)
            pc = lam if self.contact == "lagrange" else self.eps * IfPos(-g, -g, 0.0)
            self._force_form = BilinearForm(self.X)
            self._force_form += Variation(self._compiled(pc * (-n[1]), heavy=False) * self.ds_contact)
            self._force_grad = self.gf.vec.CreateVector()
        self._force_form.Apply(self.gf.vec, self._force_grad)
        return self.force_factor * self._force_grad.FV().NumPy()

    @property
    def fluid_force(self) -> float:
        """Pore-pressure share W_p of the indenter force (N/mm)."""
        return self.force_factor * self._integrate(self._wp, self._dsg)

    @property
    def contact_length(self) -> float:
        """Length of the contact (active) set on the reference surface (mm)."""
        return self._integrate(self._active, self._dsg)

    # -- state ------------------------------------------------------------------------------
    def _restore_position(self):
        self.gf.vec[self.delta_dof] = self._delta0      # touching the swollen surface at x_c(0)

    def _reset_device(self):
        """The indenter back at x_c(0), just touching, no frozen contact sets."""
        self._reset_contact()

    def state_dict(self) -> dict:
        """Everything that evolves during a run (for checkpoints)."""
        return {**solution_state(self), **self._contact_state()}

    def load_state(self, state: dict):
        load_solution_state(self, state)
        self._load_contact_state(state)
        self.invalidate_jacobian()

    def set_path(self, path: SlidePath | None):
        """Use this horizontal path of the indenter centre for the next runs."""
        self.path = path or STATIONARY
        self.xc.Set(self.path(0.0))

    def configure_run(self, run):
        """Per-run set-up (called by the drivers before integrating a run): its slide path,
        its conditions and, when due, the pre-step; the indenter then touches the (swollen)
        surface at the path's start."""
        self.set_path(getattr(run, "slide", None))
        self.configure_conditions(run)
        if self._x0 is not None:
            self._delta0 = self._surface_depth(self._x0)

    # -- the free-swelling pre-step (ngcart.fem.swelling) --------------------------------
    #: the indenter's lift during the pre-step, in thicknesses (clear of any swollen surface)
    SWELL_LIFT = 4.0

    def swelling_program(self, t_end: float):
        """The pre-step's (history, control, scales): the indenter lifted SWELL_LIFT thicknesses
        in the grid's first step, then held clear of the surface (displacement control, no
        contact) until t_end."""
        from ngcart.experiment.protocol import from_program
        from ngcart.fem import swelling
        lift, t1 = -self.SWELL_LIFT * self.thickness, swelling.FIRST_STEP * t_end
        hist = from_program([{"ramp": f"{lift!r} mm", "over": f"{t1!r} s"},
                             {"hold": f"{t_end - t1!r} s"}], "displacement")
        return hist, "displacement", swelling.scales(self)

    def _surface_depth(self, vec=None) -> float:
        """The indenter depth d at which its lowest point touches the surface at x_c(0) of the
        state ``vec`` (default: the current one): minus the surface's rise there (mm)."""
        gf = self.gf
        if vec is not None:
            gf = self._scratch()
            gf.vec.FV().NumPy()[:] = vec
        pt = self.mesh(self.path(0.0), self.thickness, VOL_or_BND=BND)
        return -float(np.asarray(gf.components[0](pt)).ravel()[1])

    def swelling_position(self) -> float:
        """The surface under x_c(0) during the pre-step, as an indenter depth (mm, negative:
        the surface rises)."""
        return self._surface_depth()


# ----------------------------------------------------------------------------- set-up

def contact_halfwidth_estimate(specimen, test, model, runs=()) -> float:
    """A generous estimate of the contact half-width (mm) for sizing the refined zone:
    the chord of the cylinder at the peak depth (displacement control) or the drained Hertz
    half-width at the peak load (force control), capped at the chord at 30 % of the thickness."""
    R, h = specimen.extra["indenter_radius"], specimen.thickness
    cap = math.sqrt(2 * R * 0.3 * h)
    peaks = [float(np.max(np.abs(r.history.values))) for r in runs] or [0.1 * h]
    peak = max(peaks)
    if test.control == "displacement":
        return min(math.sqrt(2 * R * min(peak, h)), cap)
    vals = model.values
    E_star = vals["E"] / (1 - vals["nu"] ** 2)
    return min(math.sqrt(4 * peak * R / (math.pi * E_star)), cap)


def build_indentation(specimen, test, model, *, maxh=None, order=2, runs=(), jit=False,
                      quads=False, **device) -> IndentationProblem:
    """Mesh and device for ``test.kind == "indentation"`` (plane strain).

    The strip [-L/2, L/2] x [0, h] (L = specimen width) is refined to ``maxh`` (default h/30)
    in a band of depth h/3 under the indenter's whole path (the union of the runs' slide
    extents, widened by 1.5x the estimated contact half-width), and meshed at
    min(6 maxh, h/3) elsewhere; element order k: Taylor-Hood P(k+1)-P(k)."""
    import geometries
    from ngcart.io.errors import InputError
    if specimen.geometry != "plane-strain":
        raise InputError("indentation is modelled in plane strain (a cylinder on a strip)",
                         where="[specimen] geometry", fix='use geometry = "plane-strain"')
    h, L = specimen.thickness, specimen.width
    R = specimen.extra["indenter_radius"]
    hf = maxh or h / 30
    hc = max(hf, min(6 * hf, h / 3))
    a = contact_halfwidth_estimate(specimen, test, model, runs)
    lo, hi = 0.0, 0.0
    for r in runs:
        path = getattr(r, "slide", None)
        if path is not None:
            e0, e1 = path.extent
            lo, hi = min(lo, e0), max(hi, e1)
    w = 1.5 * a + 2 * hf
    zone = (max(-L / 2, lo - w), min(L / 2, hi + w))
    if hi + a > L / 2 or lo - a < -L / 2:
        raise InputError(f"the indenter's path [{lo:g}, {hi:g}] mm with a contact half-width of "
                         f"~{a:.2g} mm runs off the {L:g} mm strip", where="[[runs]] slide",
                         fix="use a longer strip (the paper's sliding model is 25 mm long) or a "
                             "shorter stroke")
    from ngcart.fem.meshsize import check_size, triangle_dofs
    fine = (zone[1] - zone[0]) * min(h, h / 3)
    check_size(triangle_dofs(fine / hf ** 2 + (L * h - fine) / hc ** 2, order))
    mesh = geometries.indentation_strip(L, h, maxh=hc, fine_maxh=hf, fine_zone=zone,
                                        fine_depth=min(h, h / 3), quads=quads)
    if hasattr(test, "option"):                 # [test] seepage, drainage, contact, penalty_factor
        for key in ("seepage", "drainage", "contact", "penalty_factor"):
            device.setdefault(key, test.option(key))
    return IndentationProblem(mesh, model, radius=R, thickness=h, order=order, jit=jit, **device)
