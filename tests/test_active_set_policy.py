"""The iteration policy of the active-set Newton (ngcart.fem.active_set) on a small stand-in
with a known answer."""
from types import SimpleNamespace

import ngsolve as ngs
import numpy as np
import pytest

from ngcart.fem.active_set import ActiveSetNewton
from ngcart.fem.contact import SetCheck, SettledSet


class CubeRoot:
    """r(u) = int (u^3 - p) v dx on the unit square, solved for u = p^(1/3) everywhere.

    The frozen "active set" is the index k of p in ``targets``; ``cycle``: every re-selection
    moves to the next target (a cycle of three sets, as a contact point and its seal at a
    receding contact edge), else the set never changes.  The device interface is the one
    ActiveSetNewton calls (:class:`ngcart.fem.indentation.IndentationProblem`)."""

    targets = (1.0, 8.0, 27.0)

    def __init__(self, cycle: bool):
        mesh = ngs.Mesh(ngs.unit_square.GenerateMesh(maxh=0.5))
        fes = ngs.H1(mesh, order=1)
        self.gf = ngs.GridFunction(fes)
        self.gf.Set(5.0)
        self.p, self.theta = ngs.Parameter(self.targets[0]), ngs.Parameter(1.0)
        u, v = fes.TnT()
        self.a = ngs.BilinearForm(fes)
        self.a += (u * u * u - self.p) * v * ngs.dx
        self.free, self.ndof = fes.FreeDofs(), fes.ndof
        self.blocks = {"u": np.arange(fes.ndof)}
        self.solver, self.contact_tol = "umfpack", 1e-5
        self.stats = {"active_set_updates": 0, "degenerate_accepts": 0, "force_accepts": 0,
                      "replayed_sets": 0}
        self.model = SimpleNamespace(values={}, linear=False)
        self.jacobian_version = 0
        self.cycle, self.k = cycle, 0

    def assemble_jacobian(self, refresh=False):
        self.a.AssembleLinearization(self.gf.vec)
        return True

    @property
    def frozen_active_set(self):
        return np.array([self.k])

    def freeze_active_set(self):
        return self.frozen_active_set

    def reselect_active_set(self):
        if not self.cycle:
            return False
        self.k = (self.k + 1) % len(self.targets)
        self.p.Set(self.targets[self.k])
        return True

    def active_set_check(self, scales):
        return SetCheck(True, 0.0, self.frozen_active_set)

    def settled_active_set(self, violation):
        return SettledSet(np.array([float(self.k)]), np.packbits([True]), 1, violation)

    def seed_active_set(self, settled):
        self.k = int(settled.values[0])
        self.p.Set(self.targets[self.k])
        return True


class Degenerate(CubeRoot):
    """Every set is inconsistent, the next one in the cycle, with a violation per set: set 2
    is the least violating (4e-4, accepted as the cycle's best below 100 contact_tol); each
    set misplaces the contact force ``forces``."""

    violations = (3e-3, 2e-3, 4e-4)
    forces = (1e-3, 1e-3, 1e-3)

    def active_set_check(self, scales):
        self.checked = (self.k + 1) % 3
        return SetCheck(False, self.violations[self.k], np.array([self.checked]), self.forces[self.k])

    def freeze_active_set(self):
        """The set the last check found (the next in the cycle), frozen as the device does."""
        if getattr(self, "checked", None) is not None:
            self.k, self.checked = self.checked, None
            self.p.Set(self.targets[self.k])
        return self.frozen_active_set


def test_a_cycling_active_set_is_kept_and_the_solve_converges():
    """Without the cycle rule every iteration re-selects (corrections stay above SSN_SWITCH
    since the root jumps) and the solve fails after maxit iterations."""
    prob = CubeRoot(cycle=True)
    newton = ActiveSetNewton(prob, tol=1e-9)
    rep = newton.solve(prob.free, scales={"u": 1.0})
    assert rep.converged, rep.reason
    assert rep.iterations < newton.maxit
    u = prob.gf.vec.FV().NumPy()
    np.testing.assert_allclose(u, prob.targets[prob.k] ** (1 / 3), rtol=1e-8)


def test_the_last_factorisation_starts_the_next_solve_until_the_tangent_changes():
    prob = CubeRoot(cycle=False)
    newton = ActiveSetNewton(prob, tol=1e-9)
    scales = {"u": 1.0}
    assert newton.solve(prob.free, scales=scales).converged
    u = prob.gf.vec.FV().NumPy()
    u *= 1 + 1e-4                       # a nearby start: the chord with the old tangent serves
    rep = newton.solve(prob.free, scales=scales)
    assert rep.converged and rep.factorisations == 0
    np.testing.assert_allclose(u, 1.0, rtol=1e-8)
    u *= 1 + 1e-4
    prob.jacobian_version += 1          # the lagged tangent was re-assembled or forgotten
    rep = newton.solve(prob.free, scales=scales)
    assert rep.converged and rep.factorisations >= 1
    u *= 1 + 1e-4
    prob.theta.Set(0.5)                 # another step coefficient
    rep = newton.solve(prob.free, scales=scales)
    assert rep.converged and rep.factorisations >= 1



def test_a_replayed_step_starts_from_its_settled_set_and_accepts_it_at_its_violation():
    """A step of a replayed grid starts from the set the recording run's step settled on and
    accepts it at once at the violation that run accepted (no active-set update), where the
    predictor's set would go round the cycle first; a seeded set that now violates more than
    it did is not taken on trust."""
    prob = Degenerate(cycle=True)
    newton = ActiveSetNewton(prob, tol=1e-9, max_updates=6)
    rep = newton.solve(prob.free, scales={"u": 1.0})
    assert rep.converged and rep.settled is not None
    settled = rep.settled
    assert int(settled.values[0]) == 2 and settled.violation == 4e-4      # the cycle's best
    cold_updates = prob.stats["active_set_updates"]
    assert cold_updates >= 2
    prob2 = Degenerate(cycle=True)
    rep2 = ActiveSetNewton(prob2, tol=1e-9, max_updates=6).solve(prob2.free, scales={"u": 1.0},
                                                                 start_set=settled)
    assert rep2.converged and prob2.k == 2
    assert prob2.stats["active_set_updates"] == 0 and prob2.stats["replayed_sets"] == 1
    np.testing.assert_allclose(prob2.gf.vec.FV().NumPy(), 3.0, rtol=1e-8)
    # recorded as consistent (violation 0) but 4e-4 now: the outer loop goes on
    prob3 = Degenerate(cycle=True)
    ActiveSetNewton(prob3, tol=1e-9, max_updates=6).solve(
        prob3.free, scales={"u": 1.0}, start_set=SettledSet(settled.values, settled.flags, 1, 0.0))
    assert prob3.stats["active_set_updates"] >= 1 and prob3.stats["replayed_sets"] == 0


class Stubborn(Degenerate):
    """A cycle whose best set still violates by 2e-3 (above 100 contact_tol = 1e-3)."""

    violations = (5e-3, 4e-3, 2e-3)


def test_a_cycle_is_accepted_at_its_least_violation_up_to_cycle_tol():
    """The cycle's least-violating state is accepted up to ``cycle_tol`` (default 100
    contact_tol): 2e-3 fails at the default and is accepted at cycle_tol 3e-3, the state
    being that set's solution; the indenter passes max(100 contact_tol, rtol) per run."""
    from ngcart.fem.active_set import CYCLE_FORCE_FACTOR, CYCLE_TOL_FACTOR
    from ngcart.fem.indentation import IndentationProblem
    strict = Stubborn(cycle=True)
    rep = ActiveSetNewton(strict, tol=1e-9, max_updates=6).solve(strict.free, scales={"u": 1.0})
    assert not rep.converged and "least violation 2.00e-03" in rep.reason
    loose = Stubborn(cycle=True)
    rep = ActiveSetNewton(loose, tol=1e-9, max_updates=6).solve(loose.free, scales={"u": 1.0},
                                                                cycle_tol=3e-3)
    assert rep.converged and rep.settled.violation == 2e-3 and loose.k == 2
    np.testing.assert_allclose(loose.gf.vec.FV().NumPy(), 3.0, rtol=1e-8)
    dev = SimpleNamespace(contact_tol=1e-5)
    for rtol, expected in ((3e-3, 3e-3), (1e-3, 1e-3), (1e-4, CYCLE_TOL_FACTOR * 1e-5)):
        assert IndentationProblem.newton_options(dev, rtol) == {"cycle_tol": pytest.approx(expected)}
        assert IndentationProblem.newton_options(dev, rtol, cuts_grid=True) == {
            "cycle_tol": pytest.approx(expected), "cycle_force_tol": pytest.approx(CYCLE_FORCE_FACTOR * rtol)}


class Lopsided(Stubborn):
    """The same cycle, its set 1 misplacing the least contact force (not its least violating)."""

    forces = (2e-3, 5e-4, 8e-4)


def test_a_cycle_is_accepted_at_its_least_misplaced_force_up_to_cycle_force_tol():
    """Where the least nodal violation (2e-3) is above cycle_tol, the state that misplaces the
    least contact force is accepted up to ``cycle_force_tol``: set 1 (5e-4) at 6e-4, that set's
    solution, counted; not at 4e-4, and not without the tolerance."""
    for tol in (None, 4e-4):
        prob = Lopsided(cycle=True)
        rep = ActiveSetNewton(prob, tol=1e-9, max_updates=6).solve(prob.free, scales={"u": 1.0},
                                                                   cycle_force_tol=tol)
        assert not rep.converged and prob.stats["force_accepts"] == 0
    prob = Lopsided(cycle=True)
    rep = ActiveSetNewton(prob, tol=1e-9, max_updates=6).solve(prob.free, scales={"u": 1.0},
                                                               cycle_force_tol=6e-4)
    assert rep.converged and prob.k == 1 and rep.settled.violation == 4e-3
    assert prob.stats["force_accepts"] == 1 and prob.stats["degenerate_accepts"] == 1
    np.testing.assert_allclose(prob.gf.vec.FV().NumPy(), 2.0, rtol=1e-8)


def test_the_round_off_floor_does_not_loosen_with_the_newton_tolerance():
    """Convergence.stagnated accepts a correction that stopped shrinking only below STAGNATION x
    min(tol, FLOOR_TOL): at tol 1e-9 (the stepper's) and 1e-10 (the fits') below 1e3 x tol as
    before, but at a loose tol 1e-5 below 1e-6 of the scale, not 1e-2 (bench (i) with
    --newton-tol 1e-5 accepted non-contracting corrections up to 1e-2 and moved W_p/W at the peak
    by 1.3e-3; with the floor capped it stays within 1e-5 of the 1e-9 run, measured)."""
    from ngcart.fem.newton import Convergence
    assert Convergence(1e-9).stagnated(5e-7, 6e-7)
    assert not Convergence(1e-9).stagnated(5e-7, 1e-5)          # still contracting
    assert Convergence(1e-10).stagnated(5e-8, 6e-8) and not Convergence(1e-10).stagnated(5e-7, 6e-7)
    loose = Convergence(1e-5)
    assert not loose.stagnated(5e-4, 6e-4) and not loose.stagnated(5e-6, 6e-6)
    assert loose.stagnated(5e-7, 6e-7)
