"""A state carried along with a sliding indenter: the fields translated by s along x,

    f_s(X) = f(X - s e_x),

interpolated into the same finite-element space.  In steady sliding the solution is a wave
travelling with the indenter (u(X, t + dt) = u(X - v dt, t) on a strip that is uniform along
x), so the carried last state is the Newton start of a sliding step: the contact zone, its
pressure and the pore-pressure field under it are where the moved indenter needs them, which
the extrapolation in time of the fixed-frame states is not (it smears the zone between the
two positions).

The interpolant is nodal, for H1 fields of order <= 2: the value at every vertex, and for
the edge bubble its coefficient from the value at the edge's midpoint,
    c_e = (f(m_e) - (f(a) + f(b)) / 2) / b_e(m_e),
b_e(m_e) the bubble's own midpoint value (NGSolve's hierarchical quadratic, read off once).
Only free dofs are carried (Dirichlet values and dofs outside a field's region keep theirs);
a point whose source X - s lies outside the mesh keeps its value.
"""
from __future__ import annotations

import numpy as np
from ngsolve import BND, EDGE, VERTEX, VOL, GridFunction, NodeId


class Carrier:
    """Translate the fields ``components`` (indices into the compound space of ``gf``) of a
    state vector along x.  ``boundary``: the indices among them that live on a boundary
    (evaluated there, e.g. a contact pressure on the top surface).  :attr:`supported` is False
    when a field has dofs that are not vertex or single edge dofs (order > 2): :meth:`carry`
    then raises."""

    def __init__(self, gf, components, boundary=()):
        space = gf.space
        mesh = space.mesh
        self.mesh = mesh
        self._gf = GridFunction(space)           # scratch: evaluation of a given vector
        free = space.FreeDofs()
        points = np.array([v.point for v in mesh.vertices], dtype=float)
        self.points = points
        span = points[:, 0].max() - points[:, 0].min()
        self._xlim = (points[:, 0].min() + 1e-9 * span, points[:, 0].max() - 1e-9 * span)
        offsets = np.cumsum([0] + [c.ndof for c in space.components])
        self.fields = []
        self.supported = True
        for i in components:
            field = self._field(space.components[i], int(offsets[i]), free, i, i in boundary)
            if field is None:
                self.supported = False
                self.fields = []
                break
            self.fields.append(field)

    def _field(self, sub, offset, free, index, on_boundary):
        """The carried nodes of one field: the free dofs at vertices and edges, the vertex
        dofs at every carried edge's ends, the edges' midpoints and the bubbles' midpoint
        values; None when the field has other dofs (order > 2)."""
        mesh = self.mesh
        used = sum(1 for d in range(sub.ndof) if free[offset + d])
        vdofs, vxy, edofs, ends, mid = [], [], [], [], []
        for v in mesh.vertices:
            d = [offset + k for k in sub.GetDofNrs(NodeId(VERTEX, v.nr)) if k >= 0]
            if d and all(free[k] for k in d):
                vdofs.append(d)
                vxy.append(self.points[v.nr])
        for e in mesh.edges:
            d = [offset + k for k in sub.GetDofNrs(NodeId(EDGE, e.nr)) if k >= 0]
            if not d or not all(free[k] for k in d):
                continue
            # the interpolant's values at the ends: their vertex dofs (carried, or fixed)
            ab = [w.nr for w in e.vertices]
            end = [[offset + k for k in sub.GetDofNrs(NodeId(VERTEX, w)) if k >= 0] for w in ab]
            if any(len(q) != len(d) for q in end):
                return None
            edofs.append(d)
            ends.append(end)
            mid.append(0.5 * (self.points[ab[0]] + self.points[ab[1]]))
        if not vdofs:
            return None
        ncomp = len(vdofs[0])
        if used != ncomp * (len(vdofs) + len(edofs)) \
                or any(len(d) != ncomp for d in vdofs + edofs):
            return None                          # face or higher edge dofs: order > 2
        field = {"index": index, "vb": BND if on_boundary else VOL,
                 "vdofs": np.array(vdofs, dtype=np.int64).reshape(-1, ncomp),
                 "vxy": np.array(vxy, dtype=float).reshape(-1, 2),
                 "edofs": np.array(edofs, dtype=np.int64).reshape(-1, ncomp),
                 "ends": np.array(ends, dtype=np.int64).reshape(-1, 2, ncomp),
                 "mid": np.array(mid, dtype=float).reshape(-1, 2), "bubble": None}
        if edofs:
            vec = np.zeros(len(self._gf.vec))
            vec[field["edofs"][:, 0]] = 1.0
            self._gf.vec.FV().NumPy()[:] = vec
            field["bubble"] = self._values(field, *self._locate(field, field["mid"]))[:, 0]
            if np.any(np.abs(field["bubble"]) < 1e-12):
                return None
        return field

    def _locate(self, field, xy, s=0.0):
        """The mesh points of X - s e_x for the points ``xy`` (x kept inside the mesh's span)
        and which of them lie in the mesh."""
        src = xy.copy()
        src[:, 0] = np.clip(src[:, 0] - s, *self._xlim)
        pts = self.mesh(src[:, 0], src[:, 1], VOL_or_BND=field["vb"])
        return pts, pts["nr"] >= 0

    def _values(self, field, pts, found):
        """The field of the state in the scratch function at the mesh points ``pts`` (where
        ``found``; 0 elsewhere), (n, ncomp)."""
        out = np.zeros((len(pts), field["vdofs"].shape[1]))
        if np.any(found):
            vals = np.asarray(self._gf.components[field["index"]](pts[found]), dtype=float)
            out[found] = vals.reshape(int(np.sum(found)), -1)
        return out

    def carry(self, vec, s: float) -> np.ndarray:
        """The state ``vec`` (numpy, the compound space's dofs) with its fields translated by
        ``s`` (mm) along x; the other dofs as in ``vec``."""
        if not self.supported:
            raise ValueError("the carried predictor needs fields of order <= 2")
        vec = np.asarray(vec, dtype=float)
        out = vec.copy()
        self._gf.vec.FV().NumPy()[:] = vec        # the state every field is read from
        for f in self.fields:
            pts, found = self._locate(f, f["vxy"], s)
            at_v = self._values(f, pts, found)
            out[f["vdofs"]] = np.where(found[:, None], at_v, vec[f["vdofs"]])
            if f["bubble"] is None:
                continue
            pts, found = self._locate(f, f["mid"], s)
            at_m = self._values(f, pts, found)
            coeff = (at_m - 0.5 * (out[f["ends"][:, 0]] + out[f["ends"][:, 1]])) \
                / f["bubble"][:, None]
            out[f["edofs"]] = np.where(found[:, None], coeff, vec[f["edofs"]])
        return out
