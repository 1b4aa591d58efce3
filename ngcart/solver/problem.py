"""Mixed u-p Taylor-Hood discretisation of the biphasic model with a rigid frictionless platen.

Unknowns (one compound space, forms built once):
  u      VectorH1, order k+1    solid displacement (mm)
  p      H1, order k            pore pressure (MPa)
  lam    H1 on the platen, k+1  platen contact pressure = Lagrange multiplier of u_y = -delta (MPa)
  delta  NumberSpace            platen displacement, positive in compression (mm); prescribed
                                (displacement control) or unknown with  int lam dA = F  (force control)

Equations per time step (total Lagrangian when finite; time discretised by the BDF formula
  d/dt vol ~ (vol - c1 vol_{n-1} - c2 vol_{n-2}) / theta):
  stationarity of  int [psi(F) - p (vol - c1 vol1 - c2 vol2)] dV + int lam (u_y + delta) dA - F delta
  plus the Darcy residual  - theta int k J C^-1 Grad p . Grad q dV   (mass balance, Mow 1980).
Multiplying the mass balance by -theta keeps the linear system symmetric for constant k.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ngsolve as ngs
from ngsolve import BilinearForm, GridFunction, H1, InnerProduct, LinearForm, NumberSpace, \
    Parameter, Variation, VectorH1, ds, dx, y

from ..kinematics import kinematics, measure, scalar_gradient


@dataclass(frozen=True)
class Boundaries:
    """Boundary conditions by boundary name (NGSolve regex, '' for none)."""

    fix_x: str            # u_x = 0 (symmetry / confining wall / axis)
    fix_y: str            # u_y = 0 (fixed bottom)
    drained: str          # p = 0 (free-draining)
    platen: str = "top"   # rigid frictionless impermeable-or-porous platen (u_y = -delta)


class BiphasicProblem:
    """Spaces, forms and observables of one specimen with one model.

    ``force_factor`` converts the platen force of the computational domain to the specimen's
    (symmetry halves, column-to-specimen area); ``thickness`` defines the normalised depth.
    """

    def __init__(self, mesh, model, bnd: Boundaries, *, order: int = 2, axisymmetric: bool,
                 thickness: float, force_factor: float = 1.0, solver: str = "umfpack",
                 jit: bool = False):
        if order < 1:
            raise ValueError("order k must be >= 1 (Taylor-Hood P(k+1)-P(k))")
        self.mesh, self.model, self.bnd, self.order = mesh, model, bnd, order
        self.axisymmetric, self.thickness, self.force_factor = axisymmetric, thickness, force_factor
        self.solver = solver
        self.jit = jit      # compile the integrands to machine code (~10 s per form, 3-5x faster)
        V = VectorH1(mesh, order=order + 1, dirichletx=bnd.fix_x, dirichlety=bnd.fix_y)
        Q = H1(mesh, order=order, dirichlet=bnd.drained)
        L = H1(mesh, order=order + 1, definedon=mesh.Boundaries(bnd.platen))
        N = NumberSpace(mesh)
        self.X = V * Q * L * N
        self.V = V
        self.gf = GridFunction(self.X)
        self.u_hist = (GridFunction(V), GridFunction(V))
        # time-integration coefficients and loads (set every step, forms stay)
        self.theta, self.c1, self.c2 = Parameter(1.0), Parameter(1.0), Parameter(0.0)
        self.load = Parameter(0.0)          # platen force of the computational domain (force control)
        offs = np.cumsum([0] + [s.ndof for s in (V, Q, L, N)])
        self.blocks = {name: slice(offs[i], offs[i + 1]) for i, name in enumerate("upld")}
        self.delta_dof = int(offs[3])
        self._build_forms()

    # -- forms ------------------------------------------------------------------------------
    def _build_forms(self):
        model, axi = self.model, self.axisymmetric
        (u, p, lam, delta), (v, q, mu, eps_) = self.X.TnT()
        w = measure(axi)
        finite = model.finite
        kin = kinematics(u, axisymmetric=axi, finite=finite)
        kin1, kin2 = (kinematics(g, axisymmetric=axi, finite=finite) for g in self.u_hist)
        ctx = model.context(depth=(self.thickness - y) / self.thickness, axisymmetric=axi)
        self.ctx = ctx
        vol_hist = self.c1 * kin1.vol + self.c2 * kin2.vol
        energy = (model.solid_energy(kin, ctx) - p * kin.vol) * w
        k = model.permeability(kin, ctx)
        darcy = self.theta * k * InnerProduct(kin.darcy_tensor() * scalar_gradient(p),
                                              scalar_gradient(q)) * w
        platen = self.bnd.platen
        self.platen_measure = ngs.Integrate(w, self.mesh, ngs.BND,
                                            definedon=self.mesh.Boundaries(platen))
        a = BilinearForm(self.X)
        a += Variation(self._compiled(energy) * dx)
        a += self._compiled(vol_hist * q * w) * dx      # history part of -p (vol - vol_hist)
        a += self._compiled(-darcy) * dx
        a += Variation((lam * (u[1] + delta) - self.load / self.platen_measure * delta) * w
                       * ds(platen))
        self.a = a
        # observables as linear functionals of the solution vector
        f_force = LinearForm(self.X)
        f_force += mu * w * ds(platen)
        f_fluid = LinearForm(self.X)
        f_fluid += q * w * ds(platen)
        f_force.Assemble()
        f_fluid.Assemble()
        self._f_force, self._f_fluid = f_force.vec, f_fluid.vec
        self.kin = kin

    def _compiled(self, cf):
        return cf.Compile(realcompile=True, wait=True) if self.jit else cf.Compile()

    # -- degrees of freedom -----------------------------------------------------------------
    def free_dofs(self, force_control: bool):
        free = ngs.BitArray(self.X.FreeDofs())
        free[self.delta_dof] = force_control
        return free

    def set_delta(self, value: float):
        self.gf.vec[self.delta_dof] = value

    # -- observables ------------------------------------------------------------------------
    @property
    def delta(self) -> float:
        return self.gf.vec[self.delta_dof]

    @property
    def force(self) -> float:
        """Platen force of the specimen, positive in compression (N, or N/mm in plane strain)."""
        return self.force_factor * InnerProduct(self._f_force, self.gf.vec)

    @property
    def fluid_force(self) -> float:
        """Pore-pressure share of the platen force (same units as :attr:`force`)."""
        return self.force_factor * InnerProduct(self._f_fluid, self.gf.vec)

    @property
    def displacement(self):
        return self.gf.components[0]

    @property
    def pressure(self):
        return self.gf.components[1]

    def push_history(self):
        """After an accepted step: u_{n-2} <- u_{n-1} <- u_n."""
        u1, u2 = self.u_hist
        u2.vec.data = u1.vec
        u1.vec.data = self.gf.components[0].vec

    def set_history(self, u1_vec, u2_vec):
        self.u_hist[0].vec.FV().NumPy()[:] = u1_vec
        self.u_hist[1].vec.FV().NumPy()[:] = u2_vec

    @property
    def ndof(self) -> int:
        return self.X.ndof
