"""A rigid frictionless cylinder indenting, and sliding over, a plane-strain biphasic strip.

Unknowns (one compound space, forms built once; the volume physics is
:func:`ngcart.solver.forms.add_biphasic_terms`):
  u   VectorH1, order k+1   solid displacement (mm); u = 0 on the bottom (fixed, impermeable)
  p   H1, order k           pore pressure (MPa); no Dirichlet condition -- every free surface
                            drains through a seepage (Robin) condition
  d   NumberSpace           indenter depth (mm): the lowest point of the cylinder is at
                            y = thickness - d; prescribed (displacement control) or unknown with
                            the vertical contact force as constraint (force control)

Contact (penalty, frictionless, exact circle).  The cylinder of radius R has its centre at
c(t) = (x_c(t), thickness + R - d); x_c is a ``Parameter`` set from the slide path before every
step.  With the current position of a surface point  x = X + u  the normal gap is
    g(u, d) = |x - c| - R
and the contact adds the stationarity of
    int_top  eps/2 <-g>_+^2 dA  -  F d                    (F: load per mm, force control)
to the biphasic functional, so the contact traction is eps <-g>_+ along n = (x - c)/|x - c|
(frictionless by construction) and the d-equation is  int eps <-g>_+ (-n_y) dA = F.  NGSolve's
exact linearisation of this term is the semi-smooth Newton tangent of the active set.  The
penalty is eps = beta * E / h_c (E: the model's Young's modulus, h_c: surface element size
under the indenter, beta = ``penalty_factor``, default 100): the penetration p_c/eps is
h_c p_c/(beta E), about 1e-3 of the indentation depth, and the peak force changes by < 1 % when
beta is raised 10x (tests/test_indentation.py).

Drainage (the paper's FLOW subroutine): every free surface (top, left, right) has the
seepage condition  Q.n = c_s p  (outflow per reference area), i.e. the residual
    - theta int c_s p q dA
with c_s = ``seepage`` (1 mm^3/(N s) by default) except where the indenter touches, where
c_s = 0 (sealed).  The switch is the same contact indicator as the penalty, evaluated either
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
from ngsolve import (BND, CF, BilinearForm, BoundaryFromVolumeCF, GridFunction, H1, IfPos,
                     Inv, Det, NumberSpace, Parameter, Variation, VectorH1, ds, sqrt, x, y)

from ..kinematics import Kinematics, displacement_gradient, scalar_gradient
from ..slide import STATIONARY, SlidePath
from .forms import FormContext, add_biphasic_terms

#: default beta in eps = beta E / h_c
PENALTY_FACTOR = 100.0
#: default seepage coefficient of a free-draining surface (mm^3/(N s)), paper Table 1
SEEPAGE = 1.0
#: a sliding step moves the contact edge by at most this fraction of h_c (see max_step)
SLIDE_CFL = 1.0


class IndentationProblem:
    """Spaces, forms and observables of a strip under a rigid cylinder (see module docstring).

    mesh: 2D mesh with boundaries ``top`` (articular surface at y = thickness), ``bottom``,
    ``left``, ``right``; radius: indenter radius (mm); path: :class:`ngcart.slide.SlidePath`
    of the indenter centre (default stationary at x = 0); seepage: c_s of free surfaces;
    h_contact: surface element size under the indenter (default: smallest top segment).
    """

    def __init__(self, mesh, model, *, radius: float, thickness: float, order: int = 2,
                 seepage: float = SEEPAGE, penalty_factor: float = PENALTY_FACTOR,
                 h_contact: float | None = None, path: SlidePath | None = None,
                 seal: str = "implicit", force_factor: float = 1.0, solver: str = "umfpack",
                 jit: bool = False, contact_bonus_order: int = 4, slide_cfl: float = SLIDE_CFL,
                 top: str = "top", sides: str = "left|right", bottom: str = "bottom"):
        if order < 1:
            raise ValueError("order k must be >= 1 (Taylor-Hood P(k+1)-P(k))")
        if seal not in ("implicit", "predicted"):
            raise ValueError("seal must be 'implicit' or 'predicted'")
        self.mesh, self.model, self.order = mesh, model, order
        self.axisymmetric, self.thickness, self.force_factor = False, thickness, force_factor
        self.radius, self.seal, self.solver, self.jit = float(radius), seal, solver, jit
        self.top, self.sides = top, sides
        self.penalty_factor = float(penalty_factor)
        self.slide_cfl = slide_cfl
        self.bonus = contact_bonus_order
        self.h_contact = float(h_contact) if h_contact else _smallest_segment(mesh, top)
        self.path = path or STATIONARY
        V = VectorH1(mesh, order=order + 1, dirichlet=bottom)
        Q = H1(mesh, order=order)
        N = NumberSpace(mesh)
        self.X = V * Q * N
        self.V = V
        self.gf = GridFunction(self.X)
        self.u_hist = (GridFunction(V), GridFunction(V))
        self.u_seal = GridFunction(V)          # predicted state for seal="predicted"
        self.d_seal = Parameter(0.0)
        self.load = Parameter(0.0)             # indenter force of the computational domain (N/mm)
        self.xc = Parameter(self.path(0.0))    # indenter centre x (mm)
        self.c_free = Parameter(float(seepage))
        self.eps = Parameter(self._penalty_value())
        offs = np.cumsum([0] + [s.ndof for s in (V, Q, N)])
        self.blocks = {"u": slice(offs[0], offs[1]), "p": slice(offs[1], offs[2]),
                       "l": slice(offs[2], offs[2]), "d": slice(offs[2], offs[3])}
        self.delta_dof = int(offs[2])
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

    # -- forms ------------------------------------------------------------------------------
    def _build_forms(self):
        (u, p, d), (v, q, e) = self.X.TnT()
        fc = FormContext(self.mesh, self.model, self.order, False, self.thickness,
                         u, p, v, q, self.u_hist)
        self.fc = fc
        self.theta, self.c1, self.c2, self.dt = fc.theta, fc.c1, fc.c2, fc.dt
        a = BilinearForm(self.X)
        add_biphasic_terms(a, fc, self._compiled)
        g, _ = self.gap(u, d)
        dsc = ds(self.top, bonus_intorder=self.bonus)
        contact = 0.5 * self.eps * IfPos(-g, g * g, 0) - self.load / self.top_length * d
        a += Variation(self._compiled(contact) * dsc)
        if self.seal == "implicit":
            g_seal = g
        else:
            g_seal, _ = self.gap(self.u_seal, self.d_seal)
        cs_top = IfPos(-g_seal, 0, self.c_free)
        a += self._compiled(-fc.theta * cs_top * p * q) * dsc
        if self.sides:
            a += self._compiled(-fc.theta * self.c_free * p * q) * ds(self.sides)
        self.a = a
        # observables on the solution
        uh, ph, dh = self.gf.components
        gh, nh = self.gap(uh, dh)
        self._g, self._n = gh, nh
        self._active = IfPos(-gh, 1.0, 0.0)
        self._pc = self.eps * IfPos(-gh, -gh, 0.0)             # contact pressure per ref. area
        self._fz = self._pc * (-nh[1])
        H = BoundaryFromVolumeCF(displacement_gradient(uh, False))
        if self.model.finite:
            F = ngs.Id(3) + H
            cofN_y = (Det(F) * Inv(F).trans * CF((0, 1, 0)))[1]
        else:
            cofN_y = CF(1.0)
        self._wp = self._active * ph * cofN_y

    def _compiled(self, cf):
        return cf.Compile(realcompile=True, wait=True) if self.jit else cf.Compile()

    def _top_integral(self, cf) -> float:
        return ngs.Integrate(cf, self.mesh, BND, definedon=self.mesh.Boundaries(self.top),
                             order=2 * (self.order + 1) + self.bonus)

    # -- degrees of freedom -----------------------------------------------------------------
    def free_dofs(self, force_control: bool):
        self._force_control = bool(force_control)
        free = ngs.BitArray(self.X.FreeDofs())
        free[self.delta_dof] = force_control
        return free

    def set_delta(self, value: float):
        self.gf.vec[self.delta_dof] = value

    def prepare(self, t: float):
        """Before every step attempt at time t (the state holds the predictor): move the
        indenter to x_c(t); under force control make sure the predicted state touches (the
        depth equation is singular without contact); refresh the predicted seal set."""
        self.xc.Set(self.path(t))
        if self._force_control and self.load.Get() > 0 and self._top_integral(self._fz) <= 0:
            self._touch(self.load.Get())
        if self.seal == "predicted":
            self.u_seal.vec.data = self.gf.components[0].vec
            self.d_seal.Set(self.delta)

    def _touch(self, F: float):
        """Set the depth so that the current displacement meets the load F (bisection)."""
        lo = self.delta
        hi = lo + max(self.h_contact, 1e-3 * self.thickness)
        for _ in range(60):
            self.set_delta(hi)
            if self._top_integral(self._fz) >= F:
                break
            lo, hi = hi, hi + 2 * (hi - lo)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            self.set_delta(mid)
            if self._top_integral(self._fz) >= F:
                hi = mid
            else:
                lo = mid
            if hi - lo < 1e-12 * max(1.0, hi):
                break
        self.set_delta(hi)

    def max_step(self, t: float) -> float:
        """Largest step from t: the contact edge may move at most slide_cfl * h_c per step
        while the indenter slides, and steps land on the slide's reversals."""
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
        return self.force_factor * self._top_integral(self._fz)

    @property
    def fluid_force(self) -> float:
        """Pore-pressure share W_p of the indenter force (N/mm)."""
        return self.force_factor * self._top_integral(self._wp)

    @property
    def displacement(self):
        return self.gf.components[0]

    @property
    def pressure(self):
        return self.gf.components[1]

    def contact_edges(self, samples: int | None = None):
        """(x_left, x_right) of the contact zone in current coordinates, or None without contact.

        The gap is sampled on the top surface (spacing h_c/8 over the reach of the cylinder)
        and its sign changes are located by linear interpolation."""
        xs, g, xcur = self.surface_samples(samples)
        inside = g < 0
        if not inside.any():
            return None
        i0, i1 = np.flatnonzero(inside)[[0, -1]]

        def root(i, j):
            if j < 0 or j >= xs.size:
                return xcur[i]
            s = g[i] / (g[i] - g[j])
            return xcur[i] + s * (xcur[j] - xcur[i])

        return root(i0, i0 - 1), root(i1, i1 + 1)

    def surface_samples(self, samples: int | None = None):
        """Reference x, gap and current x on the top surface near the indenter."""
        xc, R = self.xc.Get(), self.radius
        half = min(R, 0.5 * self._mesh_length())
        lo, hi = max(xc - half, self._xmin), min(xc + half, self._xmax)
        n = samples or int(min(20000, max(200, 8 * (hi - lo) / self.h_contact)))
        xs = np.linspace(lo, hi, n)
        pts = self.mesh(xs, np.full_like(xs, self.thickness), VOL_or_BND=BND)
        uh = self.gf.components[0]
        uv = np.asarray(uh(pts)).reshape(-1, 2)
        d = self.delta
        cy = self.thickness + R - d
        px, py = xs + uv[:, 0] - xc, self.thickness + uv[:, 1] - cy
        g = np.hypot(px, py) - R
        return xs, g, xs + uv[:, 0]

    def contact_pressure(self, samples: int | None = None):
        """(x_current, p_contact, p_fluid) along the top surface near the indenter (MPa)."""
        xs, g, xcur = self.surface_samples(samples)
        pts = self.mesh(xs, np.full_like(xs, self.thickness), VOL_or_BND=BND)
        pf = np.asarray(self.gf.components[1](pts)).ravel()
        pc = self.eps.Get() * np.maximum(-g, 0.0)
        return xcur, pc, np.where(g < 0, pf, 0.0)

    @property
    def _xmin(self):
        return float(self.mesh.ngmesh.Coordinates()[:, 0].min())

    @property
    def _xmax(self):
        return float(self.mesh.ngmesh.Coordinates()[:, 0].max())

    def _mesh_length(self):
        return self._xmax - self._xmin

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
        self.u_seal.vec[:] = 0.0
        self.d_seal.Set(0.0)
        self.xc.Set(self.path(0.0))
        self.eps.Set(self._penalty_value())
        for fn in self.fc.reset_callbacks:
            fn()

    def set_path(self, path: SlidePath | None):
        """Use this horizontal path of the indenter centre for the next runs."""
        self.path = path or STATIONARY
        self.xc.Set(self.path(0.0))

    def configure_run(self, run):
        """Per-run set-up (the stepper's caller passes the experiment run): its slide path."""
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
