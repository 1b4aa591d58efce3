"""A rigid frictionless cylinder indenting, and sliding over, a plane-strain biphasic strip.

Unknowns (one compound space, forms built once; the volume physics is
:func:`ngcart.solver.forms.add_biphasic_terms`):
  u   VectorH1, order k+1   solid displacement (mm); u = 0 on the bottom (fixed, impermeable)
  p   H1, order k           pore pressure (MPa); no Dirichlet condition -- every free surface
                            drains through a seepage (Robin) condition
  d   NumberSpace           indenter depth (mm): the lowest point of the cylinder is at
                            y = thickness - d; prescribed (displacement control) or unknown with
                            the vertical contact force as constraint (force control)

Contact (frictionless rigid cylinder, exact circle).  The cylinder of radius R has its centre
at c(t) = (x_c(t), thickness + R - d); x_c is a ``Parameter`` set from the slide path before
every step.  With the current position of a surface point  x = X + u  the normal gap is
    g(u, d) = |x - c| - R,     n = (x - c)/|x - c|
and the contact traction on the tissue is lam n, lam >= 0 (frictionless by construction).

``contact="lagrange"`` (default): augmented Lagrangian in the Alart-Curnier form, solved
monolithically by semi-smooth Newton.  lam lives in H1(top) of the displacement's order and
the conditions are collocated at the Gauss-Lobatto points of every surface segment (the same
rule integrates the contact virtual work):
    - int lam (n.v + n_y e) dA - F e                           (u and depth equations)
    + int [lam/c - max(0, lam/c - g)] mu dA = 0                (<=> lam >= 0, g >= 0, lam g = 0)
so the solution satisfies the contact conditions exactly at those points and does not depend
on the augmentation parameter c = beta E / h_c (beta = ``penalty_factor``, default 100); c
only shapes the Newton path.  The active set {lam - c g > 0} is the contact state.

``contact="penalty"``: the stationarity of  int eps/2 <-g>_+^2 dA - F d  (Gauss points with
``contact_bonus_order`` extra orders), contact pressure eps <-g>_+, eps = beta E / h_c: the
penetration p_c/eps ~ h_c p_c/(beta E) is ~1e-3 of the depth.  Kept for comparison: its
Newton iterations are many more (the active set changes one Gauss point at a time).

The d-equation makes the vertical contact force  int lam (-n_y) dA  equal the load F under force
control; under displacement control d is prescribed and that integral is the reaction force.
NGSolve's exact linearisation of the IfPos terms is the semi-smooth Newton tangent.

Drainage (the paper's FLOW subroutine): every free surface (top, left, right) has the
seepage condition  Q.n = c_s p  (outflow per reference area), i.e. the residual
    - theta int c_s p q dA
with c_s = ``seepage`` (1 mm^3/(N s) by default) except where the indenter touches, where
c_s = 0 (sealed).  The switch is the contact indicator (active set) itself, evaluated either
implicitly at the current Newton iterate (``seal="implicit"``, default: the sealed set is
exactly the contact set of the converged step) or from the predicted state at the start of
the step (``seal="predicted"``: fixed during Newton, lagging by the predictor error).

Observables: force (vertical contact force, N/mm, compression positive), delta (= d),
fluid_force (pore-pressure share W_p of the contact load: int_contact p (cof F N)_y dA),
contact_edges() (left/right end of the contact zone in current coordinates).
"""
from __future__ import annotations

import math

import numpy as np
import ngsolve as ngs
from ngsolve import (BND, CF, SEGM, BilinearForm, BoundaryFromVolumeCF, Det, GridFunction, H1,
                     IfPos, IntegrationRule, Inv, NumberSpace, Parameter, Variation, VectorH1, ds,
                     sqrt, x, y)

from ..kinematics import displacement_gradient
from ..slide import STATIONARY, SlidePath
from .forms import FormContext, add_biphasic_terms

#: default beta in c (or eps) = beta E / h_c
PENALTY_FACTOR = 100.0
#: default seepage coefficient of a free-draining surface (mm^3/(N s)), paper Table 1
SEEPAGE = 1.0
#: while sliding, a step moves the indenter by at most this many surface elements (max_step)
SLIDE_CFL = 1.0
CONTACTS = ("lagrange", "penalty")


def lobatto_rule(m: int) -> IntegrationRule:
    """Gauss-Lobatto rule with m + 1 points on the reference segment [0, 1] (exact to 2m - 1)."""
    from numpy.polynomial import legendre as L
    if m < 1:
        raise ValueError("m >= 1")
    c = np.zeros(m + 1)
    c[m] = 1.0
    inner = np.sort(L.legroots(L.legder(c))) if m > 1 else np.array([])
    xs = np.concatenate(([-1.0], inner, [1.0]))
    w = 2.0 / (m * (m + 1) * L.legval(xs, c) ** 2)
    return IntegrationRule(points=[((t + 1) / 2,) for t in xs], weights=list(w / 2))


class IndentationProblem:
    """Spaces, forms and observables of a strip under a rigid cylinder (see module docstring).

    mesh: 2D mesh with boundaries ``top`` (articular surface at y = thickness), ``bottom``,
    ``left``, ``right``; radius: indenter radius (mm); path: :class:`ngcart.slide.SlidePath`
    of the indenter centre (default stationary at x = 0); seepage: c_s of free surfaces;
    h_contact: surface element size under the indenter (default: smallest top segment).
    """

    def __init__(self, mesh, model, *, radius: float, thickness: float, order: int = 2,
                 contact: str = "lagrange", seepage: float = SEEPAGE,
                 penalty_factor: float = PENALTY_FACTOR, h_contact: float | None = None,
                 path: SlidePath | None = None, seal: str = "implicit", force_factor: float = 1.0,
                 solver: str = "umfpack", jit: bool = False, contact_bonus_order: int = 4,
                 slide_cfl: float = SLIDE_CFL, top: str = "top", sides: str = "left|right",
                 bottom: str = "bottom", multiplier_order: int | None = None):
        if order < 1:
            raise ValueError("order k must be >= 1 (Taylor-Hood P(k+1)-P(k))")
        if seal not in ("implicit", "predicted"):
            raise ValueError("seal must be 'implicit' or 'predicted'")
        if contact not in CONTACTS:
            raise ValueError(f"contact must be one of {CONTACTS}")
        self.mesh, self.model, self.order, self.contact = mesh, model, order, contact
        self.axisymmetric, self.thickness, self.force_factor = False, thickness, force_factor
        self.radius, self.seal, self.solver, self.jit = float(radius), seal, solver, jit
        self.top, self.sides = top, sides
        self.penalty_factor = float(penalty_factor)
        self.slide_cfl = slide_cfl
        self.bonus = contact_bonus_order
        self.h_contact = float(h_contact) if h_contact else _smallest_segment(mesh, top)
        self.path = path or STATIONARY
        self.lam_order = multiplier_order or order + 1
        V = VectorH1(mesh, order=order + 1, dirichlet=bottom)
        Q = H1(mesh, order=order)
        N = NumberSpace(mesh)
        spaces = [V, Q]
        if contact == "lagrange":
            spaces.append(H1(mesh, order=self.lam_order, definedon=mesh.Boundaries(top)))
        spaces.append(N)
        self.X = ngs.FESpace(spaces)
        self.V = V
        self.gf = GridFunction(self.X)
        self.u_hist = (GridFunction(V), GridFunction(V))
        self.state_seal = GridFunction(self.X)   # predicted state for seal="predicted"
        self.load = Parameter(0.0)             # indenter force of the computational domain (N/mm)
        self.xc = Parameter(self.path(0.0))    # indenter centre x (mm)
        self.c_free = Parameter(float(seepage))
        self.eps = Parameter(self._penalty_value())
        offs = np.cumsum([0] + [sp.ndof for sp in spaces])
        self.blocks = {"u": slice(offs[0], offs[1]), "p": slice(offs[1], offs[2])}
        self.blocks["l"] = slice(offs[2], offs[3]) if contact == "lagrange" else slice(offs[2], offs[2])
        self.blocks["d"] = slice(offs[-2], offs[-1])
        self.delta_dof = int(offs[-2])
        self.top_length = ngs.Integrate(CF(1), mesh, BND, definedon=mesh.Boundaries(top))
        self._force_control = False
        self._build_forms()

    # -- geometry of the contact ------------------------------------------------------------
    def _penalty_value(self) -> float:
        return self.penalty_factor * self.model.values["E"] / self.h_contact

    def gap(self, u, d, xc=None):
        """(g, n): normal gap and unit normal (indenter centre -> surface point) as CFs."""
        xc = self.xc if xc is None else xc
        rx = x + u[0] - xc
        ry = y + u[1] - (self.thickness + self.radius - d)
        dist = sqrt(rx * rx + ry * ry)
        return dist - self.radius, CF((rx / dist, ry / dist))

    def _split(self, fields):
        """(u, p, lam or None, d) of a trial/test tuple or of GridFunction components."""
        if self.contact == "lagrange":
            return fields[0], fields[1], fields[2], fields[3]
        return fields[0], fields[1], None, fields[2]

    def _indicator_arg(self, u, lam, d):
        """A CF that is > 0 exactly on the contact (active) set."""
        g, _ = self.gap(u, d)
        if self.contact == "lagrange":
            return lam - self.eps * g
        return -g

    # -- forms ------------------------------------------------------------------------------
    def _build_forms(self):
        trial, test = self.X.TnT()
        u, p, lam, d = self._split(trial)
        v, q, mu, e = self._split(test)
        fc = FormContext(self.mesh, self.model, self.order, False, self.thickness,
                         u, p, v, q, self.u_hist)
        self.fc = fc
        self.theta, self.c1, self.c2, self.dt = fc.theta, fc.c1, fc.c2, fc.dt
        a = BilinearForm(self.X)
        add_biphasic_terms(a, fc, self._compiled)
        g, n = self.gap(u, d)
        dsg = ds(self.top, bonus_intorder=self.bonus)
        f_load = self.load / self.top_length
        if self.contact == "lagrange":
            self.ds_contact = ds(self.top, intrules={SEGM: lobatto_rule(self.lam_order)})
            c = self.eps
            work = -lam * (n[0] * v[0] + n[1] * v[1] + n[1] * e) - f_load * e
            ncp = (lam / c - IfPos(lam - c * g, lam / c - g, 0)) * mu
            a += self._compiled(work + ncp) * self.ds_contact
        else:
            self.ds_contact = dsg
            energy = 0.5 * self.eps * IfPos(-g, g * g, 0) - f_load * d
            a += Variation(self._compiled(energy) * dsg)
        if self.seal == "implicit":
            ind = self._indicator_arg(u, lam, d)
        else:
            us, _, ls, dss = self._split(self.state_seal.components)
            ind = self._indicator_arg(us, ls, dss)
        cs_top = IfPos(ind, 0, self.c_free)
        a += self._compiled(-fc.theta * cs_top * p * q) * dsg
        if self.sides:
            a += self._compiled(-fc.theta * self.c_free * p * q) * ds(self.sides)
        self.a = a
        # observables on the solution
        uh, ph, lh, dh = self._split(self.gf.components)
        gh, nh = self.gap(uh, dh)
        self._active = IfPos(self._indicator_arg(uh, lh, dh), 1.0, 0.0)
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

    def _compiled(self, cf):
        return cf.Compile(realcompile=True, wait=True) if self.jit else cf.Compile()

    def _integrate(self, cf, measure) -> float:
        return ngs.Integrate(cf * measure, self.mesh)

    # -- degrees of freedom -----------------------------------------------------------------
    def free_dofs(self, force_control: bool):
        self._force_control = bool(force_control)
        free = ngs.BitArray(self.X.FreeDofs())
        free[self.delta_dof] = force_control
        return free

    def set_delta(self, value: float):
        self.gf.vec[self.delta_dof] = value

    def prepare(self, t: float):
        """Before every step attempt at time t (the state holds the predictor, the load is set):
        move the indenter to x_c(t); under force control make sure the predicted state
        touches (the depth equation is singular without contact); store the predicted state
        for seal="predicted"."""
        self.xc.Set(self.path(t))
        if self._force_control and self.load.Get() > 0 and not self._touching():
            self._touch()
        if self.seal == "predicted":
            self.state_seal.vec.data = self.gf.vec

    def _touching(self) -> bool:
        return self._integrate(self._active, self.ds_contact) > 0

    def _touch(self):
        """Lower the indenter onto the current surface: the deepest point penetrates by a hair."""
        xs, g, _ = self.surface_samples()
        self.set_delta(self.delta + float(np.min(g)) + 1e-6 * self.h_contact)

    def max_step(self, t: float) -> float:
        """Largest step from t: while sliding the indenter moves at most slide_cfl surface
        elements (h_c) per step, and steps land on the slide's reversals."""
        v = abs(self.path.velocity(t * (1 + 1e-12) + 1e-15))
        out = math.inf
        if v > 0:
            out = self.slide_cfl * self.h_contact / v
        kinks = self.path.kinks
        nxt = kinks[kinks > t * (1 + 1e-12) + 1e-12]
        if nxt.size:
            rest = float(nxt[0] - t)
            if rest < out:
                out = rest
            elif rest < 1.5 * out:             # no sliver step before a reversal
                out = rest / 2
        return out

    @property
    def loaded_area(self) -> float:
        """Estimated contact length: the chord at a depth of 10 % of the thickness (mm)."""
        return 2 * math.sqrt(2 * self.radius * 0.1 * self.thickness) * self.force_factor

    # -- observables ------------------------------------------------------------------------
    @property
    def delta(self) -> float:
        return self.gf.vec[self.delta_dof]

    @property
    def force(self) -> float:
        """Vertical indenter force, positive in compression (N/mm)."""
        return self.force_factor * self._integrate(self._fz, self.ds_contact)

    @property
    def fluid_force(self) -> float:
        """Pore-pressure share W_p of the indenter force (N/mm)."""
        return self.force_factor * self._integrate(self._wp, self._dsg)

    @property
    def contact_length(self) -> float:
        """Length of the contact (active) set on the reference surface (mm)."""
        return self._integrate(self._active, self._dsg)

    @property
    def displacement(self):
        return self.gf.components[0]

    @property
    def pressure(self):
        return self.gf.components[1]

    def surface_samples(self, samples: int | None = None):
        """Reference x, gap and current x on the top surface within reach of the cylinder."""
        xc, R = self.xc.Get(), self.radius
        lo, hi = max(xc - R, self._xmin), min(xc + R, self._xmax)
        n = samples or int(min(40000, max(200, 8 * (hi - lo) / self.h_contact)))
        xs = np.linspace(lo, hi, n)
        pts = self.mesh(xs, np.full_like(xs, self.thickness), VOL_or_BND=BND)
        uv = np.asarray(self.gf.components[0](pts)).reshape(-1, 2)
        cy = self.thickness + R - self.delta
        g = np.hypot(xs + uv[:, 0] - xc, self.thickness + uv[:, 1] - cy) - R
        return xs, g, xs + uv[:, 0]

    def contact_profile(self, samples: int | None = None):
        """(x_ref, x_current, contact pressure, pore pressure, active) along the top near the
        indenter; the contact pressure is per reference length (MPa)."""
        xs, g, xcur = self.surface_samples(samples)
        pts = self.mesh(xs, np.full_like(xs, self.thickness), VOL_or_BND=BND)
        pf = np.asarray(self.gf.components[1](pts)).ravel()
        if self.contact == "lagrange":
            lam = np.asarray(self.gf.components[2](pts)).ravel()
            active = lam - self.eps.Get() * g > 0
            pc = np.where(active, np.maximum(lam, 0.0), 0.0)
        else:
            active = g < 0
            pc = self.eps.Get() * np.maximum(-g, 0.0)
        return xs, xcur, pc, pf, active

    def contact_edges(self, samples: int | None = None):
        """(x_left, x_right) of the contact zone in current coordinates, or None.

        The ends of the active set on a fine sampling of the surface; under the Lagrange
        formulation each end is refined by extrapolating lam^2 (linear at a Hertz-type
        square-root edge) from the last two sampled points inside the zone to zero."""
        xs, xcur, pc, _, active = self.contact_profile(samples)
        if not active.any():
            return None
        i0, i1 = np.flatnonzero(active)[[0, -1]]

        def edge(i, j):                    # i: last inside, j: neighbour further inside
            if j < 0 or j >= xs.size or self.contact != "lagrange" or not active[j]:
                return xcur[i]
            a2, b2 = pc[i] ** 2, pc[j] ** 2
            if b2 <= a2:
                return xcur[i]
            s = a2 / (b2 - a2)
            step = xcur[i] - xcur[j]
            return xcur[i] + min(s, 1.0) * step

        return edge(i0, i0 + 1), edge(i1, i1 - 1)

    @property
    def _xmin(self):
        return float(self.mesh.ngmesh.Coordinates()[:, 0].min())

    @property
    def _xmax(self):
        return float(self.mesh.ngmesh.Coordinates()[:, 0].max())

    # -- state ------------------------------------------------------------------------------
    def accept(self):
        """After an accepted step: update internal variables, then u_{n-2} <- u_{n-1} <- u_n."""
        for fn in self.fc.accept_callbacks:
            fn()
        u1, u2 = self.u_hist
        u2.vec.data = u1.vec
        u1.vec.data = self.gf.components[0].vec

    def reset(self):
        """Back to the undeformed, unloaded state at t = 0 (indenter at x_c(0), just touching)."""
        self.gf.vec[:] = 0.0
        for g in self.u_hist:
            g.vec[:] = 0.0
        self.state_seal.vec[:] = 0.0
        self.xc.Set(self.path(0.0))
        self.eps.Set(self._penalty_value())
        for fn in self.fc.reset_callbacks:
            fn()

    def set_path(self, path: SlidePath | None):
        """Use this horizontal path of the indenter centre for the next runs."""
        self.path = path or STATIONARY
        self.xc.Set(self.path(0.0))

    def configure_run(self, run):
        """Per-run set-up (called by the drivers before integrating a run): its slide path."""
        self.set_path(getattr(run, "slide", None))

    @property
    def ndof(self) -> int:
        return self.X.ndof


def _smallest_segment(mesh, name: str) -> float:
    """Length of the shortest boundary segment named ``name``."""
    coords = mesh.ngmesh.Coordinates()
    best = math.inf
    for seg in mesh.ngmesh.Elements1D():
        if mesh.ngmesh.GetBCName(seg.index - 1) != name:
            continue
        a, b = (p.nr - 1 for p in seg.vertices)
        best = min(best, float(np.hypot(*(coords[a, :2] - coords[b, :2]))))
    if not math.isfinite(best):
        raise ValueError(f"the mesh has no boundary named {name!r}")
    return best
