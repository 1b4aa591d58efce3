"""Time integration: observed order of BE and BDF2, step cut-back, error control and the step
after a rejection.

The references are the same spatial discretisation on a much finer uniform grid, so the
differences are pure time-discretisation errors.  Rates from dt = T/16 ... T/64 (pre-asymptotic
by ~0.1-0.2): assert BE in [0.8, 1.3] and BDF2 in [1.7, 2.4].
"""
import numpy as np
import pytest

from ngcart.fem import newton as newton_mod
from ngcart.fem.setups import MeshOptions, build_problem
from ngcart.fem.stepper import _reject_order, integrate
from ngcart.io.errors import SolverError
from ngcart.verification.cases import CASES

pytestmark = pytest.mark.fem


@pytest.fixture(scope="module")
def unconfined():
    case = CASES["unconfined-axisymmetric"](t0=2.0, hold=6.0)
    prob = build_problem(case.experiment.specimen, case.experiment.test, case.model,
                         MeshOptions(order=1, maxh=0.5))
    return case, prob


def _uniform(n, t0=2.0, t_end=8.0):
    """n steps per 2 s, landing on the ramp end."""
    return np.unique(np.r_[np.linspace(0, t0, n + 1), np.linspace(t0, t_end, 3 * n + 1)])


def _force_at_end(case, prob, grid, order):
    tr = integrate(prob, case.experiment.runs[0].history, control="displacement", order=order,
                   times=grid, newton_tol=1e-12)
    return tr.force[-1]


@pytest.mark.parametrize("order, lo, hi", [(1, 0.8, 1.3), (2, 1.7, 2.4)])
def test_observed_order_of_accuracy(unconfined, order, lo, hi):
    case, prob = unconfined
    ref = _force_at_end(case, prob, _uniform(512), 2)   # dt 16x below the finest tested
    ns = [8, 16, 32]
    errs = [abs(_force_at_end(case, prob, _uniform(n), order) - ref) for n in ns]
    rate = -np.polyfit(np.log(ns), np.log(errs), 1)[0]
    assert lo <= rate <= hi, f"order {order}: observed rate {rate:.2f}, errors {errs}"


def test_error_control_tightens_with_rtol(unconfined):
    """The adaptive error falls with rtol and stays below it (max error over the curve / peak).

    BDF2 steps scale like rtol^(1/3), the global error like rtol^(2/3): 100x tighter rtol should
    give ~20x less error (measured 10x, 2.2e-4 -> 2.3e-5); assert at least 5x."""
    case, prob = unconfined
    hist = case.experiment.runs[0].history
    ref = integrate(prob, hist, control="displacement", times=_uniform(512), newton_tol=1e-12)
    errs = {}
    for rtol in (1e-2, 1e-4):
        tr = integrate(prob, hist, control="displacement", rtol=rtol)
        fine = np.interp(tr.time, ref.time, ref.force)
        errs[rtol] = np.max(np.abs(tr.force - fine)) / np.max(np.abs(fine))
    assert errs[1e-4] < errs[1e-2] / 5
    assert errs[1e-2] < 1e-2 and errs[1e-4] < 1e-4


def _fail_large_steps(monkeypatch, prob, times, failure):
    """Make Newton.solve return (or raise) ``failure()`` at steps > 0.05 s, ``times`` times."""
    real = newton_mod.Newton.solve
    calls = {"failed": 0}

    def flaky(self, free, *, scales, key=None):
        if prob.dt.Get() > 0.05 and calls["failed"] < times:
            calls["failed"] += 1
            return failure()
        return real(self, free, scales=scales, key=key)

    monkeypatch.setattr(newton_mod.Newton, "solve", flaky)
    return calls


def test_newton_failure_cuts_the_step_back(unconfined, monkeypatch):
    """A Newton failure at a large step is retried with dt/4 and the run completes."""
    case, prob = unconfined
    calls = _fail_large_steps(monkeypatch, prob, 3, lambda: newton_mod.NewtonReport(
        converged=False, reason="injected failure"))
    tr = integrate(prob, case.experiment.runs[0].history, control="displacement", rtol=1e-3)
    assert calls["failed"] == 3 and tr.stats["cutbacks"] == 3
    assert tr.time[-1] == pytest.approx(8.0)


def test_a_replayed_grid_cuts_a_failing_step_only_when_allowed(unconfined, monkeypatch):
    """integrate(times=grid, grid_cutbacks=n): a grid step whose Newton solve fails (injected
    twice) is cut by 4 and the rest taken in further steps; every grid point stays in the
    trajectory and the end force agrees with the replay without failures to 1e-3 (the substeps'
    time error only); without cutbacks the same replay raises; cutbacks need a grid."""
    case, prob = unconfined
    hist, grid = case.experiment.runs[0].history, _uniform(8)
    plain = integrate(prob, hist, control="displacement", times=grid)
    _fail_large_steps(monkeypatch, prob, 2, lambda: newton_mod.NewtonReport(
        converged=False, reason="injected failure"))
    with pytest.raises(SolverError):
        integrate(prob, hist, control="displacement", times=grid)
    monkeypatch.undo()
    calls = _fail_large_steps(monkeypatch, prob, 2, lambda: newton_mod.NewtonReport(
        converged=False, reason="injected failure"))
    cut = integrate(prob, hist, control="displacement", times=grid, grid_cutbacks=2)
    assert calls["failed"] == 2 and cut.stats["cutbacks"] == 2
    assert np.all(np.isin(grid, cut.time)) and len(cut.time) > len(grid)
    assert cut.force[-1] == pytest.approx(plain.force[-1], rel=1e-3)
    with pytest.raises(ValueError, match="grid_cutbacks need a replayed time grid"):
        integrate(prob, hist, control="displacement", grid_cutbacks=1)


def test_persistent_failure_raises_a_clear_solver_error(unconfined, monkeypatch):
    case, prob = unconfined
    monkeypatch.setattr(newton_mod.Newton, "solve", lambda self, free, *, scales, key=None:
                        newton_mod.NewtonReport(converged=False, reason="injected failure"))
    with pytest.raises(SolverError, match="did not converge at t = 0 s.*injected failure"):
        integrate(prob, case.experiment.runs[0].history, control="displacement")


def test_failing_factorisation_is_a_step_failure(unconfined, monkeypatch):
    """A sparse solver that raises (singular matrix) counts as a Newton failure: the step is
    cut back and the run completes; persistently, it is a SolverError naming the solver."""
    from netgen.libngpy._meshing import NgException
    case, prob = unconfined

    def singular():
        raise NgException("UmfpackInverse: Numeric factorization failed.")
    calls = _fail_large_steps(monkeypatch, prob, 2, singular)
    tr = integrate(prob, case.experiment.runs[0].history, control="displacement", rtol=1e-3)
    assert calls["failed"] == 2 and tr.stats["cutbacks"] == 2 and tr.time[-1] == pytest.approx(8.0)

    def always(self, free, *, scales, key=None):
        raise NgException("UmfpackInverse: Numeric factorization failed.")
    monkeypatch.setattr(newton_mod.Newton, "solve", always)
    with pytest.raises(SolverError, match="linear solver failed: UmfpackInverse"):
        integrate(prob, case.experiment.runs[0].history, control="displacement")


def test_a_failure_names_pore_closure(unconfined, monkeypatch):
    """When the last accepted state is compacted below any solid volume fraction (J < 0.2), the
    SolverError says so, where, and what to change; an uncompacted state adds nothing."""
    from ngcart.fem.diagnostics import compaction, failure_hint
    case, prob = unconfined
    prob.reset()
    assert failure_hint(prob) == ""
    import ngsolve as ngs
    u = prob.gf.components[0]
    u.Set(ngs.CF((0, -0.9 * ngs.y * (1 - 0.5 * ngs.x))))   # J = 1 - 0.9 (1 - r/2), least at r = 0
    J, (r, z) = compaction(prob.mesh, u, True, True)
    assert J == pytest.approx(0.1, abs=0.1) and r < 0.5
    assert "J = det F = 0.1" in failure_hint(prob)
    prob.reset()
    monkeypatch.setattr(newton_mod.Newton, "solve", lambda self, free, *, scales, key=None:
                        newton_mod.NewtonReport(converged=False, reason="injected failure"))
    monkeypatch.setattr(type(prob), "failure_hint", lambda self: "; HINT", raising=False)
    with pytest.raises(SolverError, match=r"injected failure\); HINT; check"):
        integrate(prob, case.experiment.runs[0].history, control="displacement")


@pytest.mark.parametrize("strain", [0.05, 0.9])
def test_accepted_states_are_watched_for_pore_closure(strain):
    """Confined ramp (small strain, so J = 1 + tr eps = 1 - local compressive strain): 90 %
    converges but compacts below any solid volume fraction (J -> 0.1 at equilibrium): the run
    finishes with one UnphysicalStateWarning that names J and where, and its statistics hold
    the smallest J; 5 % warns of nothing: its smallest J (0.55, the drained surface layer during
    the 2 s ramp) lies between closure and the equilibrium value 1 - 0.05."""
    import warnings

    from ngcart.fem.diagnostics import PORE_CLOSURE_J
    from ngcart.io.errors import UnphysicalStateWarning
    case = CASES["confined-ramp"](eps0=strain, t0=2.0, hold=60.0)
    prob = build_problem(case.experiment.specimen, case.experiment.test, case.model,
                         MeshOptions(order=1, maxh=0.5))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        tr = integrate(prob, case.experiment.runs[0].history, control="displacement", rtol=1e-2)
    found = [w for w in caught if issubclass(w.category, UnphysicalStateWarning)]
    J, when = tr.stats["min_J"], tr.stats["min_J_time"]
    if strain > 0.5:
        assert len(found) == 1 and "J = det F" in str(found[0].message)
        assert J < PORE_CLOSURE_J and 0 < when <= tr.time[-1]
    else:
        assert not found
        assert PORE_CLOSURE_J < J <= 1 - strain + 1e-9


def test_no_step_below_the_minimum_is_tried(unconfined, monkeypatch):
    """Cut-backs stop at MIN_STEP_FRACTION x t_end: from dt0 = 1e-10 s (t_end 8 s, minimum
    8e-12 s) a persistent failure tries 1e-10 and 2.5e-11 s, then raises (not 8 cut-backs down
    to 1.5e-15 s)."""
    from ngcart.fem import stepper
    case, prob = unconfined
    tried = []

    def fail(self, free, *, scales, key=None):
        tried.append(prob.dt.Get())
        return newton_mod.NewtonReport(converged=False, reason="injected failure")
    monkeypatch.setattr(newton_mod.Newton, "solve", fail)
    with pytest.raises(SolverError, match="did not converge at t = 0 s"):
        integrate(prob, case.experiment.runs[0].history, control="displacement", dt0=1e-10)
    assert tried == pytest.approx([1e-10, 2.5e-11])
    assert min(tried) >= stepper.MIN_STEP_FRACTION * 8.0


def test_order_after_a_rejection():
    q, t = 2, 1.0
    assert _reject_order(q, 0.1, 4.0, t, None) == 3             # a first rejection: h^(q+1)
    assert _reject_order(q, 0.05, 3.0, t, (0.5, 0.1, 4.0)) == 3  # another t: a first one
    # the same t: the order the two estimates show, within [1, q + 1]
    assert _reject_order(q, 0.05, 2.0, t, (t, 0.1, 4.0)) == pytest.approx(1.0)
    assert _reject_order(q, 0.05, 4.0 / 2 ** 1.5, t, (t, 0.1, 4.0)) == pytest.approx(1.5)
    assert _reject_order(q, 0.05, 0.1, t, (t, 0.1, 4.0)) == 3   # faster than h^3: h^3
    assert _reject_order(q, 0.05, 5.0, t, (t, 0.1, 4.0)) == 1   # the error grew: h^1
