"""The fit's objective (cache, failures, Jacobian strategies) and covariance, on a model without FEM."""
from types import SimpleNamespace

import numpy as np
import pytest

from ngcart.io.errors import SolverError
from ngcart.loop.covariance import at_bounds, covariance
from ngcart.loop.objective import Broyden, ExactJacobian, Objective
from ngcart.loop.sensitivity import Space

pytestmark = pytest.mark.unit

T = np.linspace(0.0, 4.0, 30)
PARAMS = {"a": SimpleNamespace(log=False, default=1.0, bounds=(0.0, 10.0)),
          "b": SimpleNamespace(log=True, default=1.0, bounds=(1e-3, 1e3))}


class Decay:
    """Two runs of a * exp(-t / b): predict(values) as a ForwardModel does; ``fail`` values raise."""

    def __init__(self, fail=None):
        self.model = SimpleNamespace(values={}, set=lambda **kw: None)
        self.fail, self.calls = fail, 0
        self.grids = [None, None]

    def predict(self, values, adapt=True, follow=False):
        self.calls += 1
        if self.fail is not None and self.fail(values):
            raise SolverError("injected")
        return [values["a"] * np.exp(-T / values["b"]), 0.5 * values["a"] * np.exp(-T / values["b"])]


def objective(fm, update=None, start=None):
    start = start or {"a": 1.0, "b": 1.0}
    space = Space(("a", "b"), PARAMS, start)
    measured = Decay().predict({"a": 2.0, "b": 0.7})
    notes = []
    return Objective(fm, space, {}, measured, 0.1, tangent=False, update=update, note=notes.append), notes


def test_broyden_update_satisfies_the_secant_condition():
    b = Broyden()
    J0, th0, r0 = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]]), np.zeros(2), np.zeros(3)
    b.remember(th0, r0, J0)
    th1, r1 = np.array([0.1, -0.2]), np.array([0.3, -0.1, 0.05])
    J1 = b.propose(th1, r1)
    assert np.allclose(J1 @ (th1 - th0), r1 - r0)
    assert b.updates == 1 and b.jac is J1
    assert b.propose(th1.copy(), r1) is None              # no step: compute it
    assert ExactJacobian().propose(th1, r1) is None


def test_residuals_are_cached_and_a_failure_is_non_finite():
    fm = Decay(fail=lambda v: v["a"] > 5)
    obj, notes = objective(fm)
    th = obj.space.theta({"a": 1.0, "b": 1.0})
    r = obj.residuals(th)
    assert obj.residuals(th.copy()) is obj.r and obj.nfev == 1 and fm.calls == 1
    assert np.allclose(r, obj.r) and obj.best[0] == pytest.approx(float(r @ r))
    bad = obj.space.theta({"a": 6.0, "b": 1.0})
    assert np.all(np.isnan(obj.residuals(bad)))
    assert obj.failures == 1 and obj.theta is None and obj.error == "injected"
    assert any("solver failed" in m for m in notes)


def test_exact_and_broyden_jacobians_reach_the_same_optimum():
    from scipy.optimize import least_squares
    ends = []
    for update in (ExactJacobian(), Broyden()):
        obj, _ = objective(Decay(), update)
        th0 = obj.space.theta({"a": 1.0, "b": 1.0})
        obj.residuals(th0)
        sol = least_squares(obj.residuals, th0, jac=obj.jacobian, method="trf", xtol=1e-12, ftol=1e-12)
        ends.append(obj.values(sol.x))
        assert obj.summary().startswith(f"{obj.nfev} evaluations")
    assert ends[0]["a"] == pytest.approx(2.0, rel=1e-6) and ends[0]["b"] == pytest.approx(0.7, rel=1e-6)
    assert ends[1]["a"] == pytest.approx(2.0, rel=1e-5) and ends[1]["b"] == pytest.approx(0.7, rel=1e-5)


def test_covariance_of_a_linear_model():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(40, 3))
    J[:, 2] = 0.0                                         # no influence
    at = at_bounds(("x", "y", "z"), np.array([0.5, 1.0, 0.3]), np.zeros(3), np.ones(3), np.zeros(3))
    assert at == {"x": False, "y": True, "z": False}
    cov = covariance(J, ("x", "y", "z"), at, scale=2.0)
    assert cov.inner == [0] and cov.dead == ["z"]
    assert cov.matrix[0, 0] == pytest.approx(2.0 / (J[:, 0] @ J[:, 0]))
    assert np.isnan(cov.matrix[1, 1]) and cov.correlation[0, 0] == pytest.approx(1.0)
    space = SimpleNamespace(dvalue_dtheta=lambda values: np.array([3.0, 1.0, 1.0]))
    se = cov.stderr(space, {})
    assert se["x"] == pytest.approx(3.0 * np.sqrt(cov.matrix[0, 0])) and se["y"] is None and se["z"] is None


class TangentDecay(Decay):
    """Decay with tangent-linear sensitivities (d prediction / d value, exact), as the FEM gives."""

    def tangent_jacobian(self, values, names, adapt=True, follow=False):
        self.calls += 1
        a, b = values["a"], values["b"]
        e = np.exp(-T / b)
        cols = {"a": e, "b": a * e * T / b ** 2}
        pred = [a * e, 0.5 * a * e]
        return pred, [np.column_stack([f * cols[n] for n in names]) for f in (1.0, 0.5)]

    def tangent_supported(self):
        return True


def tangent_objective(fm, start=None):
    space = Space(("a", "b"), PARAMS, start or {"a": 1.0, "b": 1.0})
    measured = Decay().predict({"a": 2.0, "b": 0.7})
    return Objective(fm, space, {}, measured, 0.1, tangent=True)


def test_a_point_evaluated_again_is_read_back_with_its_grids():
    fm = Decay()
    obj, _ = objective(fm)
    th1, th2 = obj.space.theta({"a": 1.0, "b": 1.0}), obj.space.theta({"a": 1.5, "b": 0.8})
    fm.grids = [np.array([0.0, 1.0]), None]
    r1 = obj.residuals(th1).copy()
    fm.grids = [np.array([0.0, 2.0]), None]
    obj.residuals(th2)
    r = obj.residuals(th1.copy())
    assert fm.calls == 2 and obj.nfev == 2 and obj.reused == 1
    assert np.array_equal(r, r1) and np.array_equal(fm.grids[0], [0.0, 1.0])
    assert "1 read back" in obj.summary()


def test_a_seeded_evaluation_is_not_solved_again_and_equals_the_solve():
    from ngcart.loop.objective import Evaluation
    values = {"a": 1.3, "b": 0.9}
    ref = tangent_objective(TangentDecay())
    th = ref.space.theta(values)
    r_ref, J_ref = ref.residuals(th).copy(), ref.jacobian(th)
    pred, jac = TangentDecay().tangent_jacobian(values, ("b", "a"))
    fm = TangentDecay()
    obj = tangent_objective(fm)
    assert obj.seed(Evaluation(values, ("b", "a"), pred, jac, [None, None]), th)
    r, J = obj.residuals(th), obj.jacobian(th)
    assert fm.calls == 0 and obj.nfev == 0
    assert np.allclose(r, r_ref, rtol=1e-14, atol=1e-14) and np.allclose(J, J_ref, rtol=1e-14)
    # an evaluation without every free parameter's column is not used
    assert not tangent_objective(TangentDecay()).seed(
        Evaluation(values, ("a",), pred, [j[:, 1:] for j in jac], [None, None]), th)


def test_the_gauss_newton_gain_is_the_chi2_drop_of_a_linear_model():
    from ngcart.loop.objective import gauss_newton_gain
    rng = np.random.default_rng(1)
    J, r = rng.normal(size=(50, 3)), rng.normal(size=50)
    step = np.linalg.lstsq(J, -r, rcond=None)[0]
    assert gauss_newton_gain(J, r, np.ones(3, bool)) == pytest.approx(r @ r - np.sum((r + J @ step) ** 2))
    held = np.array([True, False, True])      # the second parameter held at its bound
    step2 = np.linalg.lstsq(J[:, held], -r, rcond=None)[0]
    assert gauss_newton_gain(J, r, held) == pytest.approx(r @ r - np.sum((r + J[:, held] @ step2) ** 2))


def _stop_ends(measured):
    """tol -> (end theta, stderr widened by max(1, reduced chi^2), evaluations, result, scale)
    of the tangent-linear Decay fit to ``measured``, with scipy's tight tolerances (None) and
    the Gauss-Newton stop 0.01."""
    from ngcart.loop.optimiser import minimise
    space = Space(("a", "b"), PARAMS, {"a": 1.0, "b": 1.0})
    ends = {}
    for tol in (None, 0.01):
        obj = Objective(TangentDecay(), space, {}, measured, 0.1, tangent=True)
        lo, hi = obj.space.bounds()
        th0 = obj.space.theta({"a": 1.0, "b": 1.0})
        obj.residuals(th0)
        sol = minimise(obj, th0, {"bounds": (lo, hi), "ftol": 1e-12, "xtol": 1e-12, "max_nfev": 100,
                                  "verbose": 0}, tol)
        J = obj.jacobian(sol.x)
        r = obj.residuals(sol.x)
        s2 = max(1.0, float(r @ r) / (r.size - 2))
        ends[tol] = (sol.x, np.sqrt(s2 * np.diag(np.linalg.inv(J.T @ J))), obj.nfev, sol, s2)
    return ends


def test_the_gain_stop_ends_within_a_tenth_of_a_standard_error():
    """gain_tol 0.01: every parameter within sqrt(0.01) = 0.1 stderr of the optimum (here the exact
    one, to 1e-10), with fewer evaluations than scipy's tight tolerances."""
    ends = _stop_ends(Decay().predict({"a": 2.0, "b": 0.7}))
    x, se, n_exact, _, s2 = ends[None]
    y, _, n_stop, sol, _ = ends[0.01]
    assert s2 == 1.0
    assert np.all(np.abs(y - x) <= 0.1 * se) and n_stop < n_exact
    assert sol.success and "Gauss-Newton" in sol.message


def test_the_gain_stop_is_read_in_the_misfit_widened_standard_errors():
    """With a visible misfit (data of another form: a*exp(-t/b) + an offset and a wiggle, reduced
    chi^2 >> 1) the stop's tolerance scales with max(1, reduced chi^2), as the fit's standard
    errors do (ngcart.loop.covariance): the end lies within 0.1 of those widened stderr of the
    optimum, in fewer evaluations than scipy's tight tolerances."""
    ends = _stop_ends([m + 0.5 + 0.5 * np.sin(3 * T) for m in Decay().predict({"a": 2.0, "b": 0.7})])
    x, se, n_exact, _, s2 = ends[None]
    y, _, n_stop, sol, _ = ends[0.01]
    assert s2 > 10                                   # the misfit is visible
    assert np.all(np.abs(y - x) <= 0.1 * se) and n_stop < n_exact
    assert "Gauss-Newton" in sol.message


class RoughDecay(TangentDecay):
    """TangentDecay whose prediction carries a step-like roughness in the parameters (as the
    indenter's contact edge crossing nodes gives): a pattern along the data's own sensitivity
    times a pseudo-random level (seeded by ``salt``) that changes on a grid of 1e-3 in the
    values (~0.35 stderr in a); the sensitivities are the smooth model's."""

    def __init__(self, salt: int):
        super().__init__()
        self.salt = salt

    def tangent_jacobian(self, values, names, adapt=True, follow=False):
        pred, jac = super().tangent_jacobian(values, names, adapt, follow)
        cell = (self.salt, round(values["a"] / 1e-3), round(values["b"] / 1e-3))
        level = np.random.default_rng(abs(hash(cell)) % 2 ** 32).normal()
        return [p + f * 0.02 * level * np.exp(-T / 0.7) for f, p in zip((1.0, 0.5), pred)], jac


def test_on_a_rough_chi2_the_fit_stops_where_the_steps_miss_their_prediction():
    """A chi^2 rough at the 0.1-stderr scale: the Gauss-Newton gain need not fall below gain_tol
    0.01, and a trust region shrinks on the roughness (scipy's trf to its xtol: 173 evaluations
    on these six patterns, measured); the rough stop (ROUGH_GAIN_TOL) ends where a step tried
    missed its linear prediction by more than the gain left: within sqrt(0.1) stderr of where
    the fit ends without it, never later, and the fit (ngcart.loop.secant, with the stop) takes
    under half of trf's evaluations (measured 39; 45 without the stop).  A fit's own bound
    (``rough_gain_tol`` 1, a coarse level's kind) ends within sqrt(1) stderr, never later."""
    from scipy.optimize import least_squares

    from ngcart.loop import objective as mod
    from ngcart.loop.optimiser import minimise
    measured = Decay().predict({"a": 2.0, "b": 0.7})
    space = Space(("a", "b"), PARAMS, {"a": 1.0, "b": 1.0})
    tols = (0.0, mod.ROUGH_GAIN_TOL, 1.0)
    counts, fired, trf = dict.fromkeys(tols, 0), 0, 0
    for salt in range(6):
        ends, used = {}, {}
        for rough in tols:
            obj = Objective(RoughDecay(salt), space, {}, measured, 0.1, tangent=True,
                            rough_gain_tol=rough if rough != mod.ROUGH_GAIN_TOL else None)
            lo, hi = obj.space.bounds()
            th0 = obj.space.theta({"a": 1.0, "b": 1.0})
            obj.residuals(th0)
            sol = minimise(obj, th0, {"bounds": (lo, hi), "ftol": 1e-8, "xtol": 1e-8,
                                      "max_nfev": 60, "verbose": 0}, 0.01)
            J = obj.jacobian(sol.x)
            ends[rough] = (sol.x, np.sqrt(np.diag(np.linalg.inv(J.T @ J))))
            used[rough] = obj.nfev
            counts[rough] += obj.nfev
            fired += rough == mod.ROUGH_GAIN_TOL and "rough" in (sol.message or "")
        x0, se = ends[0.0]
        for rough in tols[1:]:
            assert np.all(np.abs(ends[rough][0] - x0) <= np.sqrt(rough) * se)
            assert used[rough] <= used[0.0]
        ref = Objective(RoughDecay(salt), space, {}, measured, 0.1, tangent=True)
        lo, hi = ref.space.bounds()
        least_squares(ref.residuals, ref.space.theta({"a": 1.0, "b": 1.0}), jac=ref.jacobian,
                      bounds=(lo, hi), method="trf", xtol=1e-8, ftol=1e-8, gtol=1e-10, max_nfev=60)
        trf += ref.nfev
    assert fired >= 2
    assert counts[mod.ROUGH_GAIN_TOL] < 0.5 * trf
    print("evaluations by rough bound", counts, "trf", trf)


class Gridded(Decay):
    """Decay that records whether each evaluation adapted its grids (adaptive runs set them)."""

    def __init__(self, fail=None):
        super().__init__(fail)
        self.adapted = []

    def predict(self, values, adapt=True, follow=False):
        self.adapted.append(adapt)
        if adapt:
            self.grids = [T.copy(), T.copy()]
        return super().predict(values, adapt)


def test_points_within_the_grid_span_replay_the_grids_and_a_failed_replay_adapts():
    fm = Gridded(fail=lambda v: v["a"] == 1.02)
    space = Space(("a", "b"), PARAMS, {"a": 1.0, "b": 1.0})
    obj = Objective(fm, space, {}, Decay().predict({"a": 2.0, "b": 0.7}), 0.1, tangent=False,
                    grid_span=0.05)
    for a in (1.0, 1.03, 1.2, 1.21):               # theta of a = a / 1.0: 1.03 and 1.21 are within 0.05
        obj.residuals(space.theta({"a": a, "b": 1.0}))
    assert fm.adapted == [True, False, True, False] and obj.replayed == 2
    fm.fail = lambda v: v["a"] == 1.22 and fm.adapted[-1] is False     # fails on the replayed grid only
    assert np.all(np.isfinite(obj.residuals(space.theta({"a": 1.22, "b": 1.0}))))
    assert fm.adapted[-2:] == [False, True] and obj.failures == 0
