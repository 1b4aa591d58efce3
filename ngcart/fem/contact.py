"""Frictionless contact of a rigid cylinder with the top surface of a strip: the Gauss-Lobatto
rule, the gap, the active set and the sealed surface.

The cylinder of radius R has its centre at c(t) = (x_c(t), thickness + R - d), d the indenter
depth; x_c is a ``Parameter`` set from the slide path before every step.  With the current
position of a surface point  x = X + u  the normal gap is
    g(u, d) = |x - c| - R,     n = (x - c)/|x - c|
and the contact traction on the tissue is lam n, lam >= 0 (frictionless by construction).

``contact="lagrange"`` (default): augmented Lagrangian in the Alart-Curnier form.  lam lives
in H1(top) of the displacement's order and the conditions are collocated at the Gauss-Lobatto
points of every surface segment (the same rule integrates the contact virtual work):
    - int lam (n.v + n_y e) dA - F e                                 (u and depth equations)
    + int [lam/c - (lam/c - g) chi] mu dA = 0,  chi = [lam - c g > 0]  (contact conditions)
i.e. g = 0 where chi = 1 (active) and lam = 0 elsewhere, and the solution satisfies lam >= 0,
g >= 0, lam g = 0 at those points; it does not depend on c = beta E / h_c (beta =
``penalty_factor``, default 1 for this method, see PENALTY_FACTOR), which only steers the
active-set updates.  The system is solved by semi-smooth Newton written as a primal-dual
active-set loop (:class:`ngcart.fem.active_set.ActiveSetNewton`): chi (and the seal, below)
are frozen during an inner Newton solve (:meth:`CylinderContact.freeze_active_set`), which is
then smooth; chi is re-evaluated from the converged state and the solve repeated until it no
longer changes (:meth:`CylinderContact.active_set_check`).  A node that sits exactly at the
switch (lam ~ 0 and g ~ 0) is accepted when its violation is below ``contact_tol`` x its scale.

``contact="penalty"``: the stationarity of  int eps/2 <-g>_+^2 dA - F d  (Gauss points with
``contact_bonus_order`` extra orders), contact pressure eps <-g>_+, eps = beta E / h_c: the
penetration p_c/eps ~ h_c p_c/(beta E) is ~1e-3 of the depth.  The active set is implicit
(IfPos on the iterate, plain Newton with line search; beta default 100).  Kept for comparison:
it needs several times more Newton iterations (the active set changes one Gauss point at a
time).

The d-equation makes the vertical contact force  int lam (-n_y) dA  equal the load F under force
control; under displacement control d is prescribed and that integral is the reaction force.

Seal: the seepage of the top surface is switched off on the contact zone {lam > 0} of the step
(``seal="implicit"``, default; for the penalty {g < 0}); with the active-set loop it is updated
together with chi, so the sealed set is the contact set of the converged step.
``seal="predicted"`` freezes it at the predicted state of the step instead (the contact set
extrapolated from the previous steps); ``seal="none"`` does not switch.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from ngsolve import (
    BND,
    CF,
    SEGM,
    GridFunction,
    IfPos,
    IntegrationRule,
    Parameter,
    Variation,
    ds,
    sqrt,
    x,
    y,
)

#: default beta in c = beta E / h_c, per contact method.  "penalty": the penalty itself
#: (penetration ~1e-3 of the depth).  "lagrange": only the active-set parameter of
#: chi = [lam - c g > 0]; the solution does not depend on it, the iterations do: with beta 100
#: a trailing point that the moved indenter leaves by a predicted gap of 0.02-0.08 mm is dropped
#: at once although its pressure (0.05-0.4 MPa) says it stays; beta 1 weighs the two alike.
PENALTY_FACTOR = {"lagrange": 1.0, "penalty": 100.0}
#: accepted violation of the contact conditions at a node sitting at the switch (relative)
CONTACT_TOL = 1e-5
CONTACTS = ("lagrange", "penalty")
#: the contact solver's counters per run: set updates, accepts at a switch, of them cycles
#: accepted by their misplaced force, steps that took a replayed run's settled set
CONTACT_STATS = {"active_set_updates": 0, "degenerate_accepts": 0, "force_accepts": 0,
                 "replayed_sets": 0}
#: implicit: sealed on the contact set of the step; predicted: on the predicted contact set;
#: none: no switching (the top drains under the indenter too; for comparison only)
SEALS = ("implicit", "predicted", "none")


def lobatto_points(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Lobatto points and weights (m + 1 of them) on [0, 1], exact to degree 2m - 1."""
    from numpy.polynomial import legendre as L
    if m < 1:
        raise ValueError("m >= 1")
    c = np.zeros(m + 1)
    c[m] = 1.0
    inner = np.sort(L.legroots(L.legder(c))) if m > 1 else np.array([])
    t = np.concatenate(([-1.0], inner, [1.0]))
    w = 2.0 / (m * (m + 1) * L.legval(t, c) ** 2)
    return (t + 1) / 2, w / 2


def lobatto_rule(m: int) -> IntegrationRule:
    s, w = lobatto_points(m)
    return IntegrationRule(points=[(float(a),) for a in s], weights=[float(b) for b in w])


def smallest_segment(mesh, name: str) -> float:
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


@dataclass(frozen=True, eq=False)
class SettledSet:
    """The active set and seal a step settled on (:meth:`CylinderContact.settled_active_set`):
    ``values`` of the surface dofs of the state that froze them, the packed ``flags`` (``size``
    of them) and the ``violation`` they were accepted at (0: consistent)."""

    values: np.ndarray
    flags: np.ndarray
    size: int
    violation: float


@dataclass(frozen=True)
class SetCheck:
    """A state against its frozen contact sets (:meth:`CylinderContact.active_set_check`):
    ``consistent`` (the state selects the frozen sets), the largest nodal ``violation``
    (relative to the block scales), the ``flags`` the state selects, and the contact ``force``
    the violating points misplace as a fraction of the load's force scale (inf: not measured)."""

    consistent: bool
    violation: float
    flags: np.ndarray
    force: float = math.inf


class CylinderContact:
    """The contact part of the indentation device (a mixin of
    :class:`ngcart.fem.indentation.IndentationProblem`; see the module docstring).

    The device provides mesh, model, order, thickness, X, gf, delta_dof, top (the name of the
    contact surface), contact, seal, radius, h_contact, penalty_factor, path (the slide path),
    _compiled (the IntegrandCompiler), and calls :meth:`_init_contact` once its space exists.
    """

    # -- set-up -----------------------------------------------------------------------------
    def _init_contact(self, seep_rule):
        """Contact state and point sets; ``seep_rule``: the rule of the switched seepage (the
        sealed set is checked at exactly its points)."""
        self.state_act = GridFunction(self.X)    # state that defines the frozen active set
        self.state_seal = GridFunction(self.X)   # ... and the sealed set (seal="predicted")
        self.xc = Parameter(self.path(0.0))    # indenter centre x (mm)
        self.eps = Parameter(self._penalty_value())
        self._lam_floor = Parameter(1e-12 * self.model.values["E"])
        self._lobatto_xy, self._lobatto_w = self._surface_points(*lobatto_points(self.order + 1),
                                                                 unique=True)
        self._seal_xy, self._seal_w = self._surface_points(
            np.array([p[0] for p in seep_rule.points]), np.array(seep_rule.weights), unique=False)
        self.stats = dict(CONTACT_STATS)

    @property
    def _surface_dofs(self) -> np.ndarray:
        """The dofs of the contact surface (u, p and lam on the top, and the depth): all that
        the active set and the seal of a state depend on."""
        if not hasattr(self, "_surface_dofs_cache"):
            top = np.flatnonzero(np.asarray(self.X.GetDofs(self.mesh.Boundaries(self.top)), dtype=bool))
            self._surface_dofs_cache = np.union1d(top, [self.delta_dof]).astype(np.int64)
        return self._surface_dofs_cache

    def settled_active_set(self, violation: float) -> SettledSet:
        """The active set and seal frozen now (the state's surface dofs that define them, their
        flags) with the violation they were accepted at: what a replay of the step starts from
        (:meth:`seed_active_set`)."""
        return SettledSet(self.state_act.vec.FV().NumPy()[self._surface_dofs].copy(),
                          np.packbits(self._frozen), self._frozen.size, float(violation))

    def seed_active_set(self, settled: SettledSet) -> bool:
        """Freeze the active set and seal of ``settled`` (a step of another run on the same
        mesh) instead of those of the current state; False (nothing changed) when it does not
        give the recorded flags here."""
        dofs = self._surface_dofs
        if getattr(self, "_frozen", None) is None:
            self.freeze_active_set()            # the flags' layout (a replay solves nothing first)
        if settled.values.shape != dofs.shape or settled.size != self._frozen.size:
            return False
        x = self.gf.vec.FV().NumPy()
        keep, own = x[dofs].copy(), self._frozen
        x[dofs] = settled.values
        try:
            flags = self.freeze_active_set()
        finally:
            x[dofs] = keep
        if not np.array_equal(np.packbits(flags), settled.flags):
            self.state_act.vec.data = self.gf.vec      # as before: frozen at the current state
            self._frozen = own
            return False
        return True

    def _reset_contact(self):
        """Back to the start of a run: no frozen sets, the indenter at x_c(0)."""
        self.state_act.vec[:] = 0.0
        self.state_seal.vec[:] = 0.0
        self.xc.Set(self.path(0.0))
        self.eps.Set(self._penalty_value())
        self.stats = dict(CONTACT_STATS)

    def _contact_state(self) -> dict:
        return {"act": self.state_act.vec.FV().NumPy().copy(),
                "seal": self.state_seal.vec.FV().NumPy().copy(),
                "xc": self.xc.Get(), "eps": self.eps.Get(), "stats": dict(self.stats)}

    def _load_contact_state(self, state: dict):
        self.state_act.vec.FV().NumPy()[:] = state["act"]
        self.state_seal.vec.FV().NumPy()[:] = state["seal"]
        self.xc.Set(float(state["xc"]))
        self.eps.Set(float(state["eps"]))
        self.stats = {**CONTACT_STATS, **state["stats"]}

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
        """A CF that is > 0 exactly on the active set of the state (u, lam, d) at the
        collocation points (lam - c g > 0); between them it interpolates (and depends on c)."""
        g, _ = self.gap(u, d)
        if self.contact == "lagrange":
            return lam - self.eps * g
        return -g

    def _contact_arg(self, u, lam, d):
        """A CF > 0 on the contact zone, independent of c: lam > 0 (the interpolated contact
        pressure; it vanishes at the inactive collocation points) or, for the penalty, g < 0.
        It defines the sealed surface and the zone of the fluid load support."""
        if self.contact == "lagrange":
            return lam - self._lam_floor     # above round-off (lam = 1e-20 in inactive segments)
        g, _ = self.gap(u, d)
        return -g

    def _surface_points(self, s, w, unique: bool):
        """(points, weights): reference coordinates of the points with segment coordinates
        ``s`` on every top segment, sorted by x (shared end points once when ``unique``), and
        their quadrature weights ``w`` times the segment's length (summed at a shared point)."""
        coords = self.mesh.ngmesh.Coordinates()
        pts, wts = [], []
        for seg in self.mesh.ngmesh.Elements1D():
            if self.mesh.ngmesh.GetBCName(seg.index - 1) != self.top:
                continue
            a, b = (coords[p.nr - 1, :2] for p in seg.vertices)
            pts.extend(a + t * (b - a) for t in s)
            wts.extend(np.asarray(w) * float(np.hypot(*(b - a))))
        pts, wts = np.array(pts), np.array(wts)
        if unique:
            pts, inv = np.unique(np.round(pts, 12), axis=0, return_inverse=True)
            wts = np.bincount(inv.ravel(), weights=wts, minlength=len(pts))
        order = np.argsort(pts[:, 0], kind="stable")
        return pts[order], wts[order]

    # -- forms ------------------------------------------------------------------------------
    def _contact_terms(self, trial, test, f_load, dsg):
        """(contact integrator, CF > 0 on the step's contact zone): the contact virtual work
        and conditions (lagrange, at the Lobatto points, with chi frozen at ``state_act``) or
        the penalty energy (Gauss rule ``dsg``); f_load: the load per top length (force
        control).  Sets ``ds_contact``, the measure of the contact force."""
        u, _, lam, d = self._split(trial)
        v, _, mu, e = self._split(test)
        g, n = self.gap(u, d)
        if self.contact == "lagrange":
            self.ds_contact = ds(self.top, intrules={SEGM: lobatto_rule(self.order + 1)})
            c = self.eps
            ua, _, la, da = self._split(self.state_act.components)
            chi = IfPos(self._indicator_arg(ua, la, da), 1.0, 0.0)
            work = -lam * (n[0] * v[0] + n[1] * v[1] + n[1] * e) - f_load * e
            ncp = (lam / c - (lam / c - g) * chi) * mu
            return self._compiled(work + ncp) * self.ds_contact, self._contact_arg(ua, la, da)
        self.ds_contact = dsg
        energy = 0.5 * self.eps * IfPos(-g, g * g, 0) - f_load * d
        return Variation(self._compiled(energy) * dsg), -g

    def _seal_coefficient(self, implicit, c_free):
        """The seepage coefficient of the top: 0 on the sealed set, ``c_free`` elsewhere
        (``implicit``: the CF of :meth:`_contact_terms`, > 0 on the step's contact zone)."""
        if self.seal == "implicit":
            return IfPos(implicit, 0, c_free)
        if self.seal == "predicted":
            us, _, ls, dss = self._split(self.state_seal.components)
            return IfPos(self._contact_arg(us, ls, dss), 0, c_free)
        return c_free

    # -- the active set ---------------------------------------------------------------------
    def point_status(self, vec=None):
        """(lam, g, active) at the surface's Gauss-Lobatto points for the state ``vec``
        (default: the current solution)."""
        gf = self.gf
        if vec is not None:
            gf = self._scratch()
            gf.vec.data = vec
        xy = self._lobatto_xy
        pts = self.mesh(xy[:, 0], xy[:, 1], VOL_or_BND=BND)
        uv = np.asarray(gf.components[0](pts)).reshape(-1, 2)
        d = gf.vec[self.delta_dof]
        cy = self.thickness + self.radius - d
        g = np.hypot(xy[:, 0] + uv[:, 0] - self.xc.Get(), xy[:, 1] + uv[:, 1] - cy) - self.radius
        if self.contact == "lagrange":
            lam = np.asarray(gf.components[2](pts)).ravel()
            return lam, g, lam - self.eps.Get() * g > 0
        lam = self.eps.Get() * np.maximum(-g, 0.0)
        return lam, g, g < 0

    def _scratch(self):
        if not hasattr(self, "_gf_scratch"):
            self._gf_scratch = GridFunction(self.X)
        return self._gf_scratch

    def seal_status(self):
        """(lam, sealed) at the points of the switched seepage (contact="lagrange")."""
        if self.contact != "lagrange" or self.seal != "implicit":
            return np.zeros(0), np.zeros(0, dtype=bool)
        xy = self._seal_xy
        pts = self.mesh(xy[:, 0], xy[:, 1], VOL_or_BND=BND)
        lam = np.asarray(self.gf.components[2](pts)).ravel()
        return lam, lam > self._lam_floor.Get()

    def freeze_active_set(self):
        """Freeze chi and the implicit seal at the current state; returns the active flags
        (collocation points, then seal points)."""
        self.state_act.vec.data = self.gf.vec
        self._frozen = np.concatenate([self.point_status()[2], self.seal_status()[1]])
        return self._frozen

    @property
    def frozen_active_set(self) -> np.ndarray:
        """The flags of the last :meth:`freeze_active_set` (collocation points, then seal
        points)."""
        return self._frozen

    def reselect_active_set(self) -> bool:
        """Re-freeze the active set at the current iterate; True if it changed (counted)."""
        old = self._frozen
        new = self.freeze_active_set()
        changed = not np.array_equal(old, new)
        self.stats["active_set_updates"] += int(changed)
        return changed

    def active_set_check(self, scales) -> "SetCheck":
        """The current solution against the frozen sets: violation = max(tension on active
        points / l-scale, penetration on inactive points / u-scale, |lam| / l-scale at seal
        points that changed); force = the contact force those points misplace,
            (sum_active w <-lam>_+  +  sum_inactive w c <-g>_+  +  sum_changed seal w |lam|)
            / (l-scale x loaded_area),
        w the points' weights, c the gap's pressure scale (module doc): a fraction of the
        load's force scale, as the observable's error allowance of a step (rtol) is."""
        lam, g, active = self.point_status()
        lam_s, sealed = self.seal_status()
        n = active.size
        frozen, frozen_seal = self._frozen[:n], self._frozen[n:]
        tension = np.where(frozen, np.maximum(-lam, 0.0), 0.0)
        penetration = np.where(frozen, 0.0, np.maximum(-g, 0.0))
        flip = np.where(sealed != frozen_seal, np.abs(lam_s), 0.0)
        violation = max(np.max(tension, initial=0.0) / scales["l"],
                        np.max(penetration, initial=0.0) / scales["u"],
                        np.max(flip, initial=0.0) / scales["l"])
        misplaced = (self._lobatto_w @ (tension + self.eps.Get() * penetration)
                     + (self._seal_w @ flip if flip.size else 0.0))
        new = np.concatenate([active, sealed])
        return SetCheck(bool(np.array_equal(new, self._frozen)), float(violation), new,
                        float(misplaced) / (scales["l"] * self.loaded_area))

    def _touching(self) -> bool:
        return bool(np.any(self.point_status()[2]))

    def _touch(self):
        """Lower the indenter onto the current surface: the deepest collocation point (where
        the contact conditions live) penetrates by a hair."""
        g = self.point_status()[1]
        self.set_delta(self.delta + float(np.min(g)) + 1e-6 * self.h_contact)

    # -- the contact zone -------------------------------------------------------------------
    def surface_samples(self, samples: int | None = None):
        """Reference x, gap and current x on the top surface within reach of the cylinder."""
        xc, R = self.xc.Get(), self.radius
        xmin, xmax = self.surface_span
        lo, hi = max(xc - R, xmin), min(xc + R, xmax)
        n = samples or int(min(40000, max(200, 8 * (hi - lo) / self.h_contact)))
        xs = np.linspace(lo, hi, n)
        pts = self.mesh(xs, np.full_like(xs, self.thickness), VOL_or_BND=BND)
        uv = np.asarray(self.gf.components[0](pts)).reshape(-1, 2)
        cy = self.thickness + R - self.delta
        g = np.hypot(xs + uv[:, 0] - xc, self.thickness + uv[:, 1] - cy) - R
        return xs, g, xs + uv[:, 0]

    def contact_profile(self, samples: int | None = None):
        """(x_ref, x_current, contact pressure, pore pressure, active) along the top near the
        indenter; pressures in MPa, the contact pressure per reference length."""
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

    def contact_edges(self):
        """(x_left, x_right) of the contact zone in current coordinates, or None.

        The outermost active Gauss-Lobatto points, each moved outward by extrapolating lam^2
        (linear at a Hertz-type square-root edge) from the two outermost active points to
        zero, at most to the next (inactive) point."""
        lam, _, active = self.point_status()
        if not active.any():
            return None
        xy = self._lobatto_xy
        pts = self.mesh(xy[:, 0], xy[:, 1], VOL_or_BND=BND)
        xcur = xy[:, 0] + np.asarray(self.gf.components[0](pts)).reshape(-1, 2)[:, 0]
        idx = np.flatnonzero(active)
        i0, i1 = idx[0], idx[-1]

        def edge(i, inner, outer):
            if self.contact != "lagrange" or not (0 <= inner < xcur.size) or not active[inner]:
                return xcur[i]
            a2, b2 = max(lam[i], 0.0) ** 2, max(lam[inner], 0.0) ** 2
            if b2 <= a2:
                return xcur[i]
            reach = a2 / (b2 - a2) * (xcur[i] - xcur[inner])
            if 0 <= outer < xcur.size:
                limit = xcur[outer] - xcur[i]
                reach = np.sign(limit) * min(abs(reach), abs(limit))
            return xcur[i] + reach

        return float(edge(i0, i0 + 1, i0 - 1)), float(edge(i1, i1 - 1, i1 + 1))

    @property
    def surface_span(self) -> tuple[float, float]:
        """(x_min, x_max) of the top surface in the reference configuration, mm."""
        return float(self._lobatto_xy[0, 0]), float(self._lobatto_xy[-1, 0])
