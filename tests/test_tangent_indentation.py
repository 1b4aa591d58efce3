"""Tangent-linear force sensitivities of the indenter (augmented-Lagrangian contact, switched
seepage) against central finite differences on the same time grid.

The contact active set is frozen in each converged step, so the semi-smooth derivative is the
derivative wherever the set does not change under the perturbation; central differences with
a relative step 1e-4 and Newton converged to 1e-11 have truncation ~1e-8 and round-off ~1e-7
relative: the curves must agree to 1e-6 of the largest derivative in small strain and to 3e-4
in finite strain (see TOL).
"""
import numpy as np
import pytest

import geometries
from ngcart.experiment.protocol import LoadHistory
from ngcart.fem.indentation import IndentationProblem
from ngcart.fem.stepper import integrate
from ngcart.fem.tangent import TangentLinear
from ngcart.physics.model import Biphasic

pytestmark = pytest.mark.fem

NAMES = ("E", "k0", "nu")
#: small strain: measured 1e-10 .. 1.5e-9.  Finite strain: measured E 6.4e-5, nu 1.3e-4, k0 4.7e-6,
#: M 5.4e-6, largest at the end of the ramp: the force is only piecewise smooth in the stiffness
#: there (a perturbation moves the contact edge across collocation points), so the central
#: difference is not the one-sided derivative the frozen active set gives.
#: Fibrils (2026-12-25): E, nu, K ~1e-7, k0 3.2e-6 -- the tension-only switch, like the contact
#: edge in finite strain, makes the force only piecewise smooth.
TOL = {"small": 1e-6, "finite": 3e-4, "fibrils": 1e-4}


#: the effects' parameters checked besides NAMES (NGSolve's symbolic Diff of these plane-strain
#: forms, which the residual difference replaced, was off by 7-120 % for depth_s, and dR/dK by
#: 3.4 % at the residual)
EXTRA = {"strain_permeability": ("M",), "depth_modulus": ("depth_s",), "fibrils": ("K",)}


@pytest.mark.parametrize("kin, effects", [("small", ()), ("finite", ("strain_permeability",)),
                                          ("small", ("depth_modulus",)), ("small", ("fibrils",))])
def test_indenter_force_sensitivities_match_central_differences(kin, effects):
    mesh = geometries.indentation_strip(8.0, 1.5, maxh=0.4, fine_maxh=0.2, fine_zone=(-1.6, 1.6),
                                        fine_depth=0.5)
    values = dict(E=0.44, nu=0.125, k0=0.02943, **({"M": 3.0} if "strain_permeability" in effects else {}))
    model = Biphasic(kin, effects=effects, **values)
    prob = IndentationProblem(mesh, model, radius=5.0, thickness=1.5, order=1)
    hist = LoadHistory(np.array([0.0, 1.0, 3.0]), np.array([0.0, 0.1, 0.1]))
    names = NAMES + sum((EXTRA[e] for e in effects), ())
    tl = TangentLinear(prob, names)
    base = integrate(prob, hist, control="displacement", rtol=1e-2, newton_tol=1e-11, tangent=tl)
    for n in names:
        v0 = model.values[n]
        h = 1e-4 * v0
        sides = []
        for s in (h, -h):
            model.set(**{n: v0 + s})
            sides.append(integrate(prob, hist, control="displacement", times=base.time,
                                   newton_tol=1e-11).force)
        model.set(**{n: v0})
        fd = (sides[0] - sides[1]) / (2 * h)
        err = np.max(np.abs(fd - np.asarray(tl.force[n]))) / np.max(np.abs(fd))
        assert err < TOL["fibrils" if "fibrils" in effects else kin], f"{kin} d force/d{n}: {err:.2e}"
