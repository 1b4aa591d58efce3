"""Newton's start of an indentation step: the carried predictor of a sliding indenter
(ngcart.fem.carry) -- exact translation of the fields it carries, the fall-back for fields it
cannot carry, and that it changes Newton's start only, not the solution -- and the linear
extrapolation in time (Device.start_order)."""
import ngsolve as ngs
import numpy as np
import pytest
from ngsolve import BND, x, y

import geometries
from ngcart.experiment.protocol import LoadHistory
from ngcart.experiment.slide import SlidePath
from ngcart.fem.carry import Carrier
from ngcart.fem.indentation import IndentationProblem
from ngcart.fem.stepper import integrate
from ngcart.physics.model import Biphasic

pytestmark = pytest.mark.fem

R = 5.0


@pytest.fixture(scope="module")
def strip_mesh():
    return geometries.indentation_strip(10.0, 1.5, maxh=0.3, fine_maxh=0.15, fine_zone=(-2, 2),
                                        fine_depth=0.5)


def _fields(s):
    """Fields of the order-1 indentation spaces (P2 displacement vanishing on the bottom, P1
    pore pressure, P2 contact pressure), translated by s along x."""
    X = x - s
    return ngs.CF((X * y + 0.2 * y * y, 0.3 * X * y + y * y)), 0.5 * X + 0.3 * y, \
        0.01 * X * X - 0.2 * X + 0.4


@pytest.mark.parametrize("s", [0.0, 0.37, -1.1])
def test_carried_fields_are_the_translated_fields(strip_mesh, s):
    """Fields in the spaces, carried by s: the translated fields to round-off (L2 error below
    1e-12 away from the strip's ends, which the clamped sources do not translate)."""
    prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5, order=1)
    gf = prob.gf
    u, p, lam = _fields(0.0)
    gf.components[0].Set(u)
    gf.components[1].Set(p)
    gf.components[2].Set(lam, definedon=strip_mesh.Boundaries("top"))
    start = gf.vec.FV().NumPy().copy()
    carrier = Carrier(gf, (0, 1, 2), boundary=(2,))
    assert carrier.supported
    gf.vec.FV().NumPy()[:] = carrier.carry(start, s)
    inner = ngs.IfPos(5.0 - abs(s) - 0.5 - ngs.sqrt(x * x), 1.0, 0.0)
    u, p, lam = _fields(s)
    for have, want in ((gf.components[0], u), (gf.components[1], p)):
        err = ngs.Integrate(ngs.InnerProduct(have - want, have - want) * inner, strip_mesh)
        assert np.sqrt(err) < 1e-12
    err = ngs.Integrate((gf.components[2] - lam) ** 2 * inner, strip_mesh, BND,
                        definedon=strip_mesh.Boundaries("top"))
    assert np.sqrt(err) < 1e-12
    d = prob.blocks["d"]
    assert np.array_equal(gf.vec.FV().NumPy()[d], start[d])      # not a carried field


def test_higher_orders_fall_back_to_the_extrapolation(strip_mesh):
    """Order 2 (P3 displacement: two dofs per edge and cell bubbles) is not carried: the
    carrier says so and the sliding step starts from the stepper's extrapolation."""
    path = SlidePath(np.array([0.0, 0.5, 0.75]), np.array([0.0, 0.0, 1.0]))
    prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5, order=2,
                              path=path)
    assert not Carrier(prob.gf, (0, 1, 2), boundary=(2,)).supported
    xpred = np.linspace(0.0, 1.0, prob.ndof)
    assert prob.initial_guess(0.6, np.zeros(prob.ndof), 0.61, xpred) is xpred
    with pytest.raises(ValueError, match="order <= 2"):
        Carrier(prob.gf, (0,)).carry(xpred, 0.1)


def test_carried_start_changes_newton_not_the_solution(strip_mesh):
    """The same time grid of a slide (0.5 s ramp to 0.5 N/mm, 0.25 s at 4 mm/s; steps of half a
    surface element, where both starts converge) solved from the carried and from the
    extrapolated start: the same trajectory (force, depth, fluid load, to 1e-3 of their largest
    values: a cycling contact set is accepted at a violation up to CYCLE_TOL_FACTOR x
    CONTACT_TOL = 1e-3, and the two starts settle such steps apart; measured 2e-5 for the
    depth, 2.6e-4 for the fluid load) in fewer Newton iterations while sliding (measured 39
    against 43); before the slide the start is the extrapolation."""
    path = SlidePath(np.array([0.0, 0.5, 0.75]), np.array([0.0, 0.0, 1.0]))
    hist = LoadHistory(np.array([0.0, 0.5, 0.75]), np.array([0.0, 0.5, 0.5]))
    runs = {}
    times = None
    for predictor in ("extrapolated", "carried"):     # the grid: the extrapolated start's
        prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5,
                                  order=1, path=path, predictor=predictor, slide_cfl=0.5)
        runs[predictor] = tr = integrate(prob, hist, control="force", rtol=1e-3, dt0=1e-4,
                                         times=times)
        times = tr.time
    a, b = runs["carried"], runs["extrapolated"]
    assert np.array_equal(a.time, b.time)
    for name in ("force", "delta", "fluid_force"):
        have, want = getattr(a, name), getattr(b, name)
        assert np.max(np.abs(have - want)) < 1e-3 * np.max(np.abs(want)), name
    sliding = a.time > 0.5 + 1e-9
    xpred = np.ones(prob.ndof)
    assert prob.initial_guess(0.2, np.zeros(prob.ndof), 0.3, xpred) is xpred   # not moving
    assert a.newton_iterations[sliding].sum() < b.newton_iterations[sliding].sum()


def test_newton_starts_from_the_linear_extrapolation(strip_mesh):
    """A stationary indentation (0.5 s ramp to 0.05 mm, hold to 2 s): every step's start
    (``initial_guess``'s xpred) is the linear extrapolation of the last two accepted states
    of its segment (``start_order`` 1; the first step of a segment: the last state), not the
    BDF2 predictor's quadratic one -- which differs from it by more than 1e-3 of the state's
    size at a third of the steps or more."""
    hist = LoadHistory(np.array([0.0, 0.5, 2.0]), np.array([0.0, 0.05, 0.05]))
    prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5, order=1)
    assert prob.start_order == 1
    calls = []
    hook = prob.initial_guess

    def record(t, xs, tn, xpred):
        calls.append((t, xs.copy(), tn, xpred.copy()))
        return hook(t, xs, tn, xpred)
    prob.initial_guess = record
    tr = integrate(prob, hist, control="displacement", rtol=1e-3, dt0=1e-3)
    linear = quadratic_differs = 0
    states = []                          # (t, x) of the accepted states, in order
    for t, xs, tn, start in calls:
        if not states or states[-1][0] != t:
            states.append((t, xs))
        scale = np.max(np.abs(xs)) + 1e-300
        if np.array_equal(start, xs):
            continue                     # a segment's first step
        (t0, x0), (t1, x1) = states[-2], states[-1]
        assert np.max(np.abs(start - (x1 + (tn - t1) / (t1 - t0) * (x1 - x0)))) < 1e-12 * scale
        linear += 1
        if len(states) >= 3 and states[-3][0] < t0:
            (ta, xa) = states[-3]
            quad = (xa * (tn - t0) * (tn - t1) / ((ta - t0) * (ta - t1))
                    + x0 * (tn - ta) * (tn - t1) / ((t0 - ta) * (t0 - t1))
                    + x1 * (tn - ta) * (tn - t0) / ((t1 - ta) * (t1 - t0)))
            quadratic_differs += np.max(np.abs(quad - start)) > 1e-3 * scale
    assert linear > 0.8 * len(calls) and quadratic_differs > 0.3 * linear
    assert tr.time[-1] == pytest.approx(2.0)
