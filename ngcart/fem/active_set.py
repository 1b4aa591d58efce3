"""The Newton solver of the indenter's collocated contact: a primal-dual active-set loop
around chord iterations on a Jacobian assembled in parts.

:class:`SplitJacobian` writes J = J_solid + theta J_darcy + J_surface into the residual form's
matrix, reusing the volume parts (lagged) and re-assembling the cheap surface part (contact,
switched seepage) every time.  :class:`ActiveSetNewton` freezes the contact active set
(:class:`ngcart.fem.contact.CylinderContact`), solves the then smooth system, re-evaluates the
set and repeats until it is unchanged.  Its convergence test is that of the plain Newton
(:class:`ngcart.fem.newton.Convergence`).
"""
from __future__ import annotations

import math
import time

import numpy as np

from ngcart.fem.newton import Newton, NewtonReport
from ngcart.fem.umfpack import factorise


class SplitJacobian:
    """The Newton tangent of the form ``a`` as J = J_solid + theta J_darcy + J_surface.

    ``solid``, ``darcy`` and ``surface`` are forms whose linearisations add up to ``a``'s
    (``darcy`` per unit theta, the Parameter ``theta``); ``model``: its parameter values
    decide when the lagged volume parts are stale; ``gf``: the state."""

    def __init__(self, a, solid, darcy, surface, theta, model, gf):
        self.a, self.solid, self.darcy, self.surface = a, solid, darcy, surface
        self.theta, self.model, self.gf = theta, model, gf
        self._jac = None
        #: counts the (re)assemblies and invalidations of the volume parts: a factorisation
        #: made at an earlier version does not hold the current lagged tangent
        self.version = 0

    def assemble(self, refresh: bool = False) -> bool:
        """Write the Newton tangent at the current state into ``a.mat``.

        The surface part (boundary elements only, cheap) is assembled every time; the volume
        parts are reused from the last ``refresh`` (lagged; exact for a linear model) and
        re-assembled when ``refresh`` is set, when none exist yet or when the model's
        parameters changed.  Returns True when the volume parts were (re)assembled here."""
        x = self.gf.vec
        if self._jac is None:
            self.a.AssembleLinearization(x)             # the full sparsity pattern
            cols = np.asarray(self.a.mat.CSR()[1]).astype(np.int64)
            ptr = np.asarray(self.a.mat.CSR()[2]).astype(np.int64)
            rows = np.repeat(np.arange(len(ptr) - 1), np.diff(ptr))
            self._jac = {"keys": rows.astype(np.int64) * self.gf.space.ndof + cols, "maps": {}}
        jac = self._jac
        key = tuple(self.model.values.values())
        fresh = refresh or "S" not in jac or jac.get("values") != key
        if fresh:
            theta = self.theta.Get()
            jac["S"] = self._assembled(self.solid, "S")
            self.theta.Set(1.0)
            try:
                jac["D"] = self._assembled(self.darcy, "D")
            finally:
                self.theta.Set(theta)
            jac["values"] = key
            self.version += 1
        B = self._assembled(self.surface, "B")
        maps = jac["maps"]
        vals = self.a.mat.AsVector().FV().NumPy()
        vals[:] = 0.0
        vals[maps["S"]] += jac["S"]
        vals[maps["D"]] += self.theta.Get() * jac["D"]
        vals[maps["B"]] += B
        return fresh

    def _assembled(self, form, name):
        """Assemble ``form``'s linearisation; its values (a copy) and, first time, its map
        into the full matrix's nonzeros."""
        form.AssembleLinearization(self.gf.vec)
        vals, cols, ptr = (np.asarray(v) for v in form.mat.CSR())
        maps = self._jac["maps"]
        if name not in maps:
            cols, ptr = cols.astype(np.int64), ptr.astype(np.int64)
            rows = np.repeat(np.arange(len(ptr) - 1), np.diff(ptr))
            keys = rows.astype(np.int64) * self.gf.space.ndof + cols
            pos = np.searchsorted(self._jac["keys"], keys)
            if not np.array_equal(self._jac["keys"][np.minimum(pos, len(self._jac["keys"]) - 1)],
                                  keys):
                raise RuntimeError(f"the {name} part of the Jacobian is not in the full pattern")
            maps[name] = pos
        return vals.copy()

    def invalidate(self):
        """Forget the lagged volume parts: the next :meth:`assemble` assembles them afresh."""
        if self._jac is not None:
            for k in ("S", "D", "values"):
                self._jac.pop(k, None)
        self.version += 1


#: a cycling active set is accepted at a least violation up to this many times contact_tol
CYCLE_TOL_FACTOR = 100.0
#: ... or at a least misplaced contact force up to this many times the run's rtol (a fraction
#: of the load's force scale: ngcart.fem.contact.SetCheck.force)
CYCLE_FORCE_FACTOR = 1.0


class ActiveSetNewton(Newton):
    """Semi-smooth Newton for the collocated contact conditions, as a primal-dual active-set
    loop: the active set chi is frozen at the start state, the (then smooth) system is solved,
    chi is re-evaluated from the solution, and so on until it is unchanged; a node at the
    switch is accepted when its violation is below ``problem.contact_tol`` (relative to the
    block scales).  A repeated active set (cycle) ends the loop with the least-violating state
    if that is below ``cycle_tol`` (default CYCLE_TOL_FACTOR x contact_tol), else with the
    state that misplaces the least contact force if that is below ``cycle_force_tol`` (a
    fraction of the load's force scale); the stepper passes the device's
    :meth:`newton_options`, which sets both from the run's time tolerance.

    The inner solves are chord (modified Newton) iterations with the tangent of
    :meth:`ngcart.fem.indentation.IndentationProblem.assemble_jacobian` (:class:`SplitJacobian`): one factorisation per solve, the volume parts
    lagged (re-assembled only when the contraction of the corrections exceeds ``rho_refresh``,
    i.e. when the lag shows); the factorisation is refreshed in place (the solver's symbolic
    analysis is reused).  Convergence: scaled max-norm correction < tol, as in :class:`Newton`.
    """

    #: contraction of successive corrections above which the lagged volume tangent is renewed
    RHO_REFRESH = 0.05
    #: a full step with a fresh tangent is taken once although the next correction grows by
    #: up to this factor (the fibres' tension-only switch crossed; damped if it repeats)
    THETA_OVERSHOOT = 4.0
    #: scaled correction above which the active set is re-evaluated after a Newton iteration
    SSN_SWITCH = 1e-3

    def __init__(self, problem, *, tol: float = 1e-9, maxit: int = 25, max_updates: int = 12,
                 solver: str | None = None, **kw):
        # UMFPACK by default: PARDISO's solve phase (iterative refinement on these contact
        # saddle-point matrices) is several times slower, and the chord iterations pay it at
        # every solve (docs/notes/speed_history.md)
        solver = solver or problem.solver or "umfpack"
        super().__init__(problem, tol=tol, maxit=maxit, solver=solver, linear=False, **kw)
        self.max_updates = max_updates
        self._inv = None
        self._exact = False
        self._tangent_at = None   # _tangent_key of the factorisation in _inv
        self.refreshes = 0
        self.trace = None         # a list: every iteration's correction, contraction, renewals

    # -- linear algebra ---------------------------------------------------------------------
    def _factor(self, free, *, refresh=False, exact=False):
        """Factorise the tangent at the current state (in place when the pattern is known)."""
        prob = self.problem
        a = prob.a
        t0 = time.perf_counter()
        if exact:
            a.AssembleLinearization(prob.gf.vec)
            fresh = True
        else:
            fresh = prob.assemble_jacobian(refresh=refresh)
        self.refreshes += int(fresh)
        t1 = time.perf_counter()
        if self._inv is not None and self._inv[0] is free and self._inv[2] is a.mat:
            inv = self._inv[1]
            inv.Update()
        else:
            # (PARDISO without iterative refinement solves 3x faster but then stalls the chord
            # iterations on some contact states: measured 30 step cut-backs in a 20 s run)
            inv = factorise(a.mat, free, self.solver)
            self._inv = (free, inv, a.mat)
        self.timers.assembly += t1 - t0
        self.timers.factorisation += time.perf_counter() - t1
        self.total_factorisations += 1
        self._exact = fresh
        return inv

    def _tangent_key(self, free):
        """What the factorised tangent depends on besides the (lagged) state: the free dofs,
        the step coefficient theta, the frozen active set, the parameter values and the version
        of the lagged volume parts."""
        prob = self.problem
        return (id(free), prob.theta.Get(), prob.frozen_active_set.tobytes(),
                tuple(prob.model.values.values()), prob.jacobian_version)

    def _tangent(self, free, *, refresh=False):
        """:meth:`_factor`, remembering what the factorisation holds (:meth:`_tangent_key`)."""
        inv = self._factor(free, refresh=refresh)
        self._tangent_at = self._tangent_key(free)
        return inv

    def _factorise(self, free, key):          # the base class's hook (unused by solve below)
        return self._factor(free)

    def jacobian(self, free, key):
        """The exact tangent at the current state and frozen set, factorised (a replayed
        step's: :class:`ngcart.fem.tangent.StoredReplay`); never cached, the contact set and the
        state decide it."""
        self._tangent_at = None                # not a chord tangent of the next solve
        return self._factor(free, exact=True), True

    @property
    def last_inverse(self):
        """The factorised tangent at the converged state (re-assembled exactly if the last one
        was lagged): the tangent-linear sensitivities need the exact tangent."""
        if not self._exact and self._inv is not None:
            self._factor(self._inv[0], exact=True)
        return self._inv[1] if self._inv is not None else None

    # -- iteration --------------------------------------------------------------------------
    def _inner(self, free, scales, *, reselect: bool = True) -> NewtonReport:
        """Chord iterations with the natural monotonicity test (Deuflhard): after the update
        x <- x - alpha du the next correction du' = J^-1 r(x) with the same factorised J is
        computed at once; theta = |du'|/|du| is the contraction.  theta < 1 accepts the update
        and du' is the next correction (no extra residual or solve); theta > RHO_REFRESH renews
        the tangent (volume parts re-assembled at the current iterate); theta >= 1 with a fresh
        tangent halves the step, except once in a row for theta < THETA_OVERSHOOT: the tangent
        is exact on either side of the fibres' tension-only switch (e_a = 0 at Gauss points),
        and a correction that crosses it grows the next one without being a wrong direction
        (semi-smooth Newton; Deuflhard's damping is meant for a smooth nonlinearity).  The
        first iteration of a step reuses the last step's factorisation when the step
        coefficient, the frozen set and the parameters are the same (:meth:`_tangent_key`).
        ``reselect`` False keeps the frozen set throughout (a seeded set, see :meth:`solve`).
        Converged when the correction just applied was below tol, or
        when the one about to be applied is below tol (it is applied without a new residual:
        with contraction theta the error left is ~ theta |du'| < tol)."""
        prob = self.problem
        x, xn, free_np, rep, rnorm = self._start(free)
        rep.residuals.append(rnorm)
        if not math.isfinite(rnorm):
            rep.reason = "residual is not finite"
            return rep
        trace = self.trace
        if self._inv is not None and self._inv[0] is free \
                and self._tangent_at == self._tangent_key(free):
            # the last step's factorisation, at the same step coefficient and frozen set:
            # a chord iteration (the monotonicity test below renews it if it does not serve)
            inv, self._exact = self._inv[1], False
        else:
            inv = self._tangent(free)
            rep.factorisations += 1
        dun = self._solve_du(inv)
        corr = self._corr(scales)
        visited, cycling = {prob.frozen_active_set.tobytes()}, False
        over = False
        it = 0
        while it < self.maxit:
            if not np.all(np.isfinite(dun)):
                rep.reason = "singular or ill-conditioned tangent (correction not finite)"
                return rep
            rep.corrections.append(corr)
            if trace is not None:
                trace.append(("corr", corr, self._exact))
            x0, du0, alpha = xn.copy(), dun.copy(), 1.0
            r0 = self.res.FV().NumPy().copy()
            while True:
                it += 1
                xn[:] = x0 - alpha * du0
                rnorm = self.residual(x, free_np)
                if not math.isfinite(rnorm):
                    theta = math.inf
                else:
                    dun = self._solve_du(inv)
                    theta = self._corr(scales) / max(corr, 1e-300)
                if theta < 1.0 or corr < 100 * self.tol or alpha < 1.0 / 64 or it >= self.maxit:
                    break
                if self._exact and alpha == 1.0 and theta < self.THETA_OVERSHOOT and not over:
                    over = True             # one non-monotone full step (see the docstring)
                    break
                if not self._exact:
                    # the lagged tangent is not good enough here: renew it at x0 and redo
                    xn[:] = x0
                    self.res.FV().NumPy()[:] = r0
                    inv = self._tangent(free, refresh=True)
                    rep.factorisations += 1
                    du0 = self._solve_du(inv).copy()
                    corr = self._corr(scales)
                    if trace is not None:
                        trace.append(("renew", corr))
                    continue
                alpha /= 2
                if trace is not None:
                    trace.append(("damp", alpha, theta))
            if theta < 1.0:
                over = False
            rep.residuals.append(rnorm)
            rep.iterations = it
            if not math.isfinite(rnorm):
                rep.reason = "residual is not finite"
                return rep
            new = self._corr(scales)
            if trace is not None:
                trace.append(("theta", theta, alpha))
            conv = self.convergence
            if conv.accepts(corr, alpha) or conv.accepts(new, alpha):
                if not conv.accepts(corr):
                    xn -= dun                   # the last (tiny) correction, without a residual
                rep.converged = True
                return rep
            # linear convergence at rate theta: the error left after applying du' is about
            # theta/(1 - theta) |du'|
            if alpha == 1.0 and theta < self.RHO_REFRESH and new * theta / (1 - theta) < 0.1 * self.tol:
                xn -= dun
                rep.converged = True
                rep.reason = "linear convergence predicted below tolerance"
                return rep
            # floor: corrections no longer shrink within the floor of Convergence.stagnated, with an
            # exact tangent (round-off, or tension-only fibrils with e ~ 0 at a Gauss point
            # flipping between iterates)
            if self._exact and conv.stagnated(new, corr):
                rep.converged = True
                rep.reason = "stagnated at round-off level"
                return rep
            # semi-smooth phase: while the corrections are large, re-evaluate the active set
            # after every iteration (classical semi-smooth Newton); once they are small it stays
            # frozen and the iteration is smooth (the outer loop checks the final set, the
            # frozen set; a set seen before in this solve is a cycle (typically a point at the
            # receding contact edge and its seal flipping each other): the set is then kept
            # and the iteration goes on smoothly, and the outer loop judges the result
            refresh = theta > self.RHO_REFRESH or alpha < 1.0
            changed = (reselect and corr > self.SSN_SWITCH and not cycling
                       and prob.reselect_active_set())
            if changed:
                sig = prob.frozen_active_set.tobytes()
                cycling = sig in visited
                visited.add(sig)
                self.residual(x, free_np)       # the residual depends on the frozen set
            if changed or refresh:
                inv = self._tangent(free, refresh=refresh)
                rep.factorisations += 1
                dun = self._solve_du(inv)
                new = self._corr(scales)
            corr = new
        rep.reason = f"no convergence in {self.maxit} iterations (last correction {corr:.2e})"
        return rep

    def solve(self, free, *, scales: dict, key=None, sensitivities: bool = False,
              start_set=None, cycle_tol: float | None = None,
              cycle_force_tol: float | None = None) -> NewtonReport:
        """Solve the step; ``start_set``: the :class:`ngcart.fem.contact.SettledSet` of this
        step in an earlier run on the same time grid, frozen first instead of the predictor's
        set, solved with it kept frozen, and accepted at the violation that run accepted it at
        (else the outer loop goes on from that solution; a replayed grid then follows
        its run's contact history: the perturbed runs of a difference quotient differ from the
        base only by the parameter, not by a switch point settled another way).  The report's
        ``settled`` is the set this step settled on.  A cycling set is accepted at its least
        nodal violation if that is below ``cycle_tol`` (class doc), else at its least misplaced
        contact force (:attr:`ngcart.fem.contact.SetCheck.force`) if that is below
        ``cycle_force_tol`` (None: not)."""
        prob = self.problem
        cycle_tol = CYCLE_TOL_FACTOR * prob.contact_tol if cycle_tol is None else cycle_tol
        total = NewtonReport(converged=False)
        frozen = prob.freeze_active_set()
        seeded = start_set is not None and prob.seed_active_set(start_set)
        if seeded:
            frozen = prob.frozen_active_set
        seen = {frozen.tobytes()}
        best = least_force = None      # (measure, state, settled set) of the cycle's states
        for k in range(self.max_updates + 1):
            # a seeded set is solved as it is first (the semi-smooth phase would replace it
            # from the predictor's iterates before its own solution is known)
            rep = self._inner(free, scales, reselect=not (seeded and k == 0))
            total.iterations += rep.iterations
            total.residuals += rep.residuals
            total.corrections += rep.corrections
            total.factorisations += rep.factorisations
            if not rep.converged:
                total.reason = f"inner Newton after {k} active-set updates: {rep.reason}"
                return total
            check = prob.active_set_check(scales)
            violation = check.violation
            replayed = (seeded and k == 0 and not check.consistent
                        and violation <= start_set.violation + prob.contact_tol)
            if check.consistent or violation <= prob.contact_tol or replayed:
                total.converged = True
                total.settled = prob.settled_active_set(0.0 if check.consistent else violation)
                if not check.consistent:
                    prob.stats["degenerate_accepts"] += 1
                prob.stats["replayed_sets"] += int(seeded and k == 0)
                return total
            nearer = best is None or violation < best[0]
            lighter = cycle_force_tol is not None and (least_force is None
                                                       or check.force < least_force[0])
            if nearer or lighter:
                state = (prob.gf.vec.FV().NumPy().copy(), prob.settled_active_set(violation))
                best = (violation, *state) if nearer else best
                least_force = (check.force, *state) if lighter else least_force
            sig = check.flags.tobytes()
            if sig in seen:
                break
            seen.add(sig)
            prob.stats["active_set_updates"] += 1
            prob.freeze_active_set()
        accept = None
        if best is not None and best[0] <= cycle_tol:
            accept = best
        elif cycle_force_tol is not None and least_force is not None \
                and least_force[0] <= cycle_force_tol:
            accept = least_force
            prob.stats["force_accepts"] += 1
        if accept is not None:
            prob.gf.vec.FV().NumPy()[:] = accept[1]
            # frozen again as that state was solved with (not as it would re-select): the
            # step's tangent (sensitivities, the next step's chord) must be that state's
            prob.seed_active_set(accept[2])
            prob.stats["degenerate_accepts"] += 1
            total.converged = True
            total.settled = accept[2]
            return total
        total.reason = (f"contact active set did not settle (cycle or {self.max_updates} updates; "
                        f"least violation {best[0] if best else float('nan'):.2e})")
        return total
