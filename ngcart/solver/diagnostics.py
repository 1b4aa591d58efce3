"""What a failed step leaves behind: physical reasons a device can name when Newton gives up.

``compaction(mesh, u, axisymmetric)`` finds the most compacted element, J = det F (element mean;
finite strain; 1 + tr H in small strain).  A mixture of solid volume fraction phi_s cannot be
compacted below J = phi_s (the pores are closed; cartilage: phi_s ~ 0.15-0.25, Mow et al.
1980), and the biphasic model without a barrier does not know that: as J approaches 0 the
solid's tangent degenerates and the Newton iterations stall at round-off (measured: condition B
of the paper under the sliding indenter, J = 0.009 at 0.1 mm depth under the first reversal).
:func:`failure_hint` turns that into what the user should change.
"""
from __future__ import annotations

import numpy as np
import ngsolve as ngs

from ..kinematics import Kinematics, displacement_gradient

#: J below this is reported as pore closure (a typical solid volume fraction of cartilage)
PORE_CLOSURE_J = 0.2


def compaction(mesh, u, axisymmetric: bool, finite: bool = True) -> tuple[float, tuple[float, float]]:
    """(smallest element-mean J, (x, y) of that element's centroid)."""
    J = Kinematics(displacement_gradient(u, axisymmetric), finite).J
    gf = ngs.GridFunction(ngs.L2(mesh, order=0))
    gf.Set(J)
    vals = gf.vec.FV().NumPy()
    i = int(np.argmin(vals))
    el = mesh[ngs.ElementId(ngs.VOL, i)]
    xy = np.mean([mesh[v].point for v in el.vertices], axis=0)
    return float(vals[i]), (float(xy[0]), float(xy[1]))


def failure_hint(problem) -> str:
    """A sentence on the state Newton stalled at, or "" when nothing physical stands out."""
    u = problem.gf.components[0]
    J, (x, y) = compaction(problem.mesh, u, problem.axisymmetric, problem.model.finite)
    if J >= PORE_CLOSURE_J:
        return ""
    return (f"; the solid is compacted to J = det F = {J:.3g} at (x, y) = ({x:.3g}, {y:.3g}) mm, "
            f"below any solid volume fraction (pores closed, J < {PORE_CLOSURE_J}): the model "
            f"lets the fluid out faster than the solid can bear the load there - add the "
            f"compaction effect on permeability (strain_permeability), stiffen the surface "
            f"layer, or lower the load")
