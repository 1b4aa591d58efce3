"""The structured secant trust-region minimiser (ngcart.loop.secant) against closed forms and
scipy's trust-region reflective method."""
import numpy as np
import pytest
from scipy.optimize import least_squares

from ngcart.loop.secant import minimise_structured, secant_update, trust_region_step

pytestmark = pytest.mark.unit


def _model(g, H, s):
    return 2 * g @ s + s @ H @ s


@pytest.mark.parametrize("seed", range(6))
def test_the_trust_region_step_is_the_model_minimum_in_the_ball(seed):
    """Against a brute-force search of the 2-D ball (its boundary at 20000 angles, and the
    interior Newton step where H is positive definite): the step is feasible and no sampled
    point has a lower model value (to 1e-6 of the model's scale), for definite and indefinite H."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(2, 2))
    H = A @ A.T if seed % 2 == 0 else A + A.T          # even seeds definite, odd ones indefinite
    g = rng.normal(size=2)
    for radius in (0.05, 0.5, 5.0):
        s = trust_region_step(g, H, radius)
        assert np.linalg.norm(s) <= radius * (1 + 1e-9)
        phi = np.linspace(0, 2 * np.pi, 20000)
        ring = radius * np.column_stack([np.cos(phi), np.sin(phi)])
        values = 2 * ring @ g + np.einsum("ij,jk,ik->i", ring, H, ring)
        best = values.min()
        if np.all(np.linalg.eigvalsh(H) > 0):
            newton = -np.linalg.solve(H, g)
            if np.linalg.norm(newton) <= radius:
                best = min(best, _model(g, H, newton))
        scale = abs(best) + np.linalg.norm(g) * radius
        assert _model(g, H, s) <= best + 1e-6 * scale


def test_the_secant_update_meets_the_secant_condition_and_stays_symmetric():
    rng = np.random.default_rng(3)
    J0, J1 = rng.normal(size=(20, 3)), rng.normal(size=(20, 3))
    r0, r1 = rng.normal(size=20), rng.normal(size=20)
    s = rng.normal(size=3)
    y = J1.T @ r1 - J0.T @ r0
    if y @ s < 0:                    # the update needs curvature along the step
        s = -s
        y = J1.T @ r1 - J0.T @ r0
    S = secant_update(np.zeros((3, 3)), s, J0, r0, J1, r1)
    assert np.allclose(S, S.T)
    assert np.allclose(S @ s, (J1 - J0).T @ r1)


class Quadratic:
    """Dennis and Schnabel's large-residual example (Numerical Methods for Unconstrained
    Optimization, ex. 10.2.4): r(x) = (x + 1, lam x^2 + x - 1), stationary at x = 0 for every lam
    with residual (1, -1); Gauss-Newton converges there only linearly (slower as lam grows to 1)."""

    tangent = True

    def __init__(self, lam, fail_above=None):
        self.lam, self.fail_above, self.nfev, self.stop_reason = lam, fail_above, 0, None

    def r(self, x):
        return np.array([x[0] + 1, self.lam * x[0] ** 2 + x[0] - 1])

    def residuals(self, x):
        self.nfev += 1
        if self.fail_above is not None and x[0] > self.fail_above:
            return np.full(2, np.nan)
        return self.r(x)

    def exact_jacobian(self, x):
        return np.array([[1.0], [2 * self.lam * x[0] + 1]])

    def converged(self, x, lo, hi, gain_tol):
        if abs(float(self.exact_jacobian(x)[:, 0] @ self.r(x))) < 1e-10:
            self.stop_reason = "gradient below 1e-10"
            return True
        return False


@pytest.mark.parametrize("lam", [0.5, 0.9])
def test_on_a_large_residual_problem_the_secant_term_converges_where_gauss_newton_crawls(lam):
    """From x = 1 to a gradient of 1e-10: the structured method reaches x = 0 (closed form) in at
    most 20 evaluations (measured 7 at lam 0.5); scipy's trf, Gauss-Newton in a trust region,
    needs more than twice as many (measured 26 at lam 0.5, 100 without converging at lam 1)."""
    inf = np.array([np.inf])
    obj = Quadratic(lam)
    res = minimise_structured(obj, np.array([1.0]), -inf, inf, gain_tol=1.0, ftol=1e-15,
                              xtol=1e-15, max_nfev=200)
    assert res.success and res.message == "gradient below 1e-10" and abs(res.x[0]) < 1e-8
    assert obj.nfev <= 20
    ref = Quadratic(lam)
    least_squares(ref.residuals, np.array([1.0]), jac=ref.exact_jacobian, method="trf",
                  xtol=1e-15, ftol=1e-15, gtol=1e-10, max_nfev=200)
    assert ref.nfev > 2 * obj.nfev


def test_a_bound_holds_the_step_and_a_failed_trial_shrinks_it():
    """With x >= 0.5 the minimum is the bound (f rises from it), reported held (active_mask -1);
    trial points above 1.5 fail (non-finite residuals): the radius shrinks and the fit goes on."""
    obj = Quadratic(0.5, fail_above=1.5)
    res = minimise_structured(obj, np.array([1.0]), np.array([0.5]), np.array([10.0]), gain_tol=1.0,
                              ftol=1e-12, xtol=1e-12, max_nfev=100)
    assert res.x[0] == pytest.approx(0.5) and res.active_mask[0] == -1
    obj = Quadratic(0.5, fail_above=1.5)
    res = minimise_structured(obj, np.array([1.4]), np.array([-np.inf]), np.array([np.inf]),
                              gain_tol=1.0, ftol=1e-15, xtol=1e-15, max_nfev=100)
    assert res.success and abs(res.x[0]) < 1e-8
