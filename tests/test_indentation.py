"""Rigid cylinder on a biphasic strip (ngcart.fem.indentation): Hertz-type checks, independence
of the contact parameter, seepage switching, force control, sliding.  Coarse meshes, order 1."""
import math

import numpy as np
import pytest

import geometries
from ngcart.experiment.protocol import LoadHistory
from ngcart.experiment.slide import parse_slide
from ngcart.fem.indentation import CONTACT_TOL, IndentationProblem
from ngcart.fem.stepper import integrate
from ngcart.physics.model import Biphasic

pytestmark = pytest.mark.fem

R = 5.0


def hertz(F, E_star):
    """Plane-strain Hertz (rigid cylinder, half-plane): half-width a and peak pressure p0."""
    a = math.sqrt(4 * F * R / (math.pi * E_star))
    return a, 2 * F / (math.pi * a)


def reference_halfwidth(prob):
    """Contact half-width in reference coordinates (linear Hertz theory does not distinguish
    reference and current positions; at nu < 0.5 the surface moves inward by ~2 % of a)."""
    xl, xr = prob.contact_edges()
    lam, g, active = prob.point_status()
    xy = prob._lobatto_xy
    import ngsolve as ngs
    pts = prob.mesh(xy[:, 0], xy[:, 1], VOL_or_BND=ngs.BND)
    ux = np.asarray(prob.gf.components[0](pts)).reshape(-1, 2)[:, 0]
    i = np.flatnonzero(active)
    return 0.5 * ((xr - ux[i[-1]]) - (xl - ux[i[0]]))


@pytest.fixture(scope="module")
def thick_mesh():
    """A thick layer (a/h ~ 0.04): 40 x 10 mm, 0.05 mm elements under the indenter."""
    return geometries.indentation_strip(40.0, 10.0, maxh=2.0, fine_maxh=0.05, fine_zone=(-1, 1),
                                        fine_depth=0.5)


@pytest.mark.parametrize("state", ["drained", "undrained"])
def test_hertz_contact_of_a_thick_layer(thick_mesh, state):
    """Half-width and peak pressure against plane-strain Hertz at the computed force, within 2 %
    (measured: drained +0.7 % / -1.2 %, undrained +1.4 % / +0.6 %; the rest is a/h, a/R and
    the mesh).  Drained = equilibrium (one long step with high permeability), undrained =
    instantaneous (no drainage, so nu -> 0.5: E* = 4 mu)."""
    E, nu = 0.44, 0.125
    if state == "drained":
        model, seepage, E_star = Biphasic("small", k0=1e4), 1.0, E / (1 - nu ** 2)
        T = 100.0
    else:
        model, seepage, E_star = Biphasic("small", k0=1e-10), 0.0, 4 * E / (2 * (1 + nu))
        T = 1.0
    prob = IndentationProblem(thick_mesh, model, radius=R, thickness=10.0, order=1,
                              seepage=seepage)
    hist = LoadHistory(np.array([0.0, T]), np.array([0.0, 0.06]))
    tr = integrate(prob, hist, control="displacement", times=[0.0, T])
    F = tr.force[-1]
    a_h, p0 = hertz(F, E_star)
    a_fe = reference_halfwidth(prob)
    p_max = prob.contact_profile(4000)[2].max()
    assert abs(a_fe / a_h - 1) < 0.02, (a_fe, a_h)
    assert abs(p_max / p0 - 1) < 0.02, (p_max, p0)
    fls = tr.fluid_force[-1] / F
    assert (fls < 0.01) if state == "drained" else (fls > 0.9)


@pytest.fixture(scope="module")
def strip_mesh():
    return geometries.indentation_strip(10.0, 1.5, maxh=0.3, fine_maxh=0.15, fine_zone=(-2, 2),
                                        fine_depth=0.5)


def _ramp(depth=0.15, ramp=1.0, hold=1.0):
    return LoadHistory(np.array([0.0, ramp, ramp + hold]), np.array([0.0, depth, depth]))


def test_result_does_not_depend_on_the_contact_parameter(strip_mesh):
    """Augmented Lagrangian: raising c 100x (from the default beta 1) changes the force by
    < 1e-5 of its peak and the fluid force by < 1e-4: the conditions are satisfied exactly at the collocation points and c only
    steers the active-set updates, except at a node that sits at the switch, which is accepted
    with a violation up to contact_tol (1e-5 of the block scales; measured: one such node at
    beta 10-1000, none at beta 1; force 3.1e-6, fluid force 1.25e-5 of the peak -- the fluid
    force also counts the sealed Gauss points by the sign of lam, so the node's neighbourhood
    weighs more there; beta 10, 100 and 1000 agree to 3e-10)."""
    runs = {}
    grid = None
    for beta in (1.0, 100.0):
        prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5,
                                  order=1, penalty_factor=beta)
        tr = integrate(prob, _ramp(), control="displacement", rtol=1e-2, times=grid)
        grid = tr.time
        runs[beta] = tr
    f1, f2 = runs[1.0].force, runs[100.0].force
    tol = CONTACT_TOL * np.max(f1)
    assert np.max(np.abs(f2 - f1)) < tol
    assert np.max(np.abs(runs[100.0].fluid_force - runs[1.0].fluid_force)) < 10 * tol


@pytest.mark.slow
def test_penalty_contact_converges_with_the_penalty(strip_mesh):
    """Penalty variant: the peak force changes by < 1 % when the penalty is raised 10x, and it
    approaches the augmented-Lagrangian value."""
    peaks = {}
    for contact, beta in (("penalty", 100.0), ("penalty", 1000.0), ("lagrange", 100.0)):
        prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5,
                                  order=1, contact=contact, penalty_factor=beta)
        tr = integrate(prob, _ramp(hold=0.2), control="displacement", rtol=1e-2)
        peaks[contact, beta] = tr.force.max()
    p1, p2, al = peaks["penalty", 100.0], peaks["penalty", 1000.0], peaks["lagrange", 100.0]
    assert abs(p2 / p1 - 1) < 0.01
    assert abs(p2 - al) < abs(p1 - al)


def test_seepage_follows_the_contact(strip_mesh):
    """Sealed under the indenter, draining elsewhere: the fluid load support lies between the
    fully sealed top (c_s = 0) and a top that drains under the indenter too (no switching)."""
    fls = {}
    for case, seepage, seal in (("switched", 1.0, "implicit"), ("sealed", 0.0, "implicit"),
                                ("open", 1.0, "none")):
        prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5,
                                  order=1, seepage=seepage, seal=seal)
        tr = integrate(prob, _ramp(hold=2.0), control="displacement", rtol=1e-2)
        fls[case] = tr.fluid_force[-1] / tr.force[-1]
        if case == "switched":
            # the sealed surface holds a pore pressure far above what the draining surface
            # (flux c_s p, c_s = 1) holds 0.3 mm beyond the contact edges
            xs, xc, pc, pf, active = prob.contact_profile(2000)
            xl, xr = xs[active][[0, -1]]
            away = (xs < xl - 0.3) | (xs > xr + 0.3)
            assert pf[active].max() > 10 * np.abs(pf[away]).max()
    assert fls["sealed"] > fls["switched"] > fls["open"], fls


def test_force_control_holds_the_load(strip_mesh):
    """Force control: the depth is a global unknown; the load is held to 1e-6 relative at every
    step of the hold, the indenter creeps in, and the fluid support falls."""
    prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5, order=1)
    hist = LoadHistory(np.array([0.0, 1.0, 3.0]), np.array([0.0, 0.5, 0.5]))
    tr = integrate(prob, hist, control="force", rtol=1e-2)
    hold = tr.time >= 1.0
    assert np.max(np.abs(tr.force[hold] / 0.5 - 1)) < 1e-6
    ramp = (tr.time > 0.05) & (tr.time < 1.0)
    assert np.max(np.abs(tr.force[ramp] / hist(tr.time[ramp]) - 1)) < 1e-6
    assert np.all(np.diff(tr.delta[hold]) > 0)
    fls = tr.fluid_force / np.where(tr.force > 0, tr.force, 1)
    assert fls[hold][-1] < fls[hold][0]


def test_contact_point_weights_integrate_the_top_surface(strip_mesh):
    """The weights of the contact's collocation points (and of the seal's points) are the
    Gauss-Lobatto (seepage) rule on every top segment: exact for x^3 (order 1: 3 Lobatto points
    per segment) over the top, to round-off; weighing the solved contact traction lam (-n_y)
    gives the load held under force control (the d-equation's integral, 1e-6)."""
    prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5, order=1)
    lo, hi = prob.surface_span
    for xy, w in ((prob._lobatto_xy, prob._lobatto_w), (prob._seal_xy, prob._seal_w)):
        assert np.allclose(xy[:, 1], 1.5)
        assert abs(w.sum() - (hi - lo)) < 1e-12 * (hi - lo)
        assert abs(w @ xy[:, 0] ** 3 - (hi ** 4 - lo ** 4) / 4) < 1e-10 * hi ** 4
    hist = LoadHistory(np.array([0.0, 1.0, 2.0]), np.array([0.0, 0.5, 0.5]))
    integrate(prob, hist, control="force", rtol=1e-2)
    lam, _, active = prob.point_status()
    import ngsolve as ngs
    xy = prob._lobatto_xy
    uv = np.asarray(prob.gf.components[0](prob.mesh(xy[:, 0], xy[:, 1], VOL_or_BND=ngs.BND))).reshape(-1, 2)
    rx, ry = xy[:, 0] + uv[:, 0] - prob.xc.Get(), xy[:, 1] + uv[:, 1] - (1.5 + R - prob.delta)
    pushed = prob._lobatto_w @ np.where(active, lam * -ry / np.hypot(rx, ry), 0.0)
    assert abs(pushed / 0.5 - 1) < 1e-6


def test_slide_program_and_reciprocation():
    p = parse_slide({"reciprocate": "4 mm", "speed": "4 mm/s", "cycles": 23, "start": "1 s"})
    assert p.times[-1] == pytest.approx(93.0)
    assert p(93.0) == 0.0 and p(2.0) == pytest.approx(4.0) and p(4.0) == pytest.approx(-4.0)
    assert p.velocity(92.9) == pytest.approx(4.0)        # moving right at the end (Fig. 9)
    assert p.max_speed == pytest.approx(4.0)
    q = parse_slide([{"hold": "1 s"}, {"to": "4 mm", "over": "1 s"}, {"to": "-4 mm", "speed": "4 mm/s"}])
    assert list(q.times) == [0.0, 1.0, 2.0, 4.0] and list(q.positions) == [0.0, 0.0, 4.0, -4.0]
    assert parse_slide(q.to_program()) == q


def test_resume_gives_the_same_result(strip_mesh, tmp_path):
    """A run stopped after 12 steps and resumed from its checkpoint (every 5 steps) ends with
    the same trajectory and the same recorded outputs as an uninterrupted run."""
    from ngcart.experiment.files import Run
    from ngcart.fem.longrun import checkpoint_path, run_long
    from ngcart.fem.outputs import IndentationRecorder
    run = Run("ramp and hold", _ramp(hold=0.5))

    def fresh():
        return IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5,
                                  order=1), IndentationRecorder()
    prob, rec = fresh()
    full = run_long(prob, run, "displacement", out=tmp_path / "a", rtol=1e-2, checkpoint_steps=5,
                    recorder=rec, progress=False)
    prob2, rec2 = fresh()
    with pytest.raises(KeyboardInterrupt):
        run_long(prob2, run, "displacement", out=tmp_path / "b", rtol=1e-2, checkpoint_steps=5,
                 recorder=rec2, progress=False, stop_after_steps=12)
    assert checkpoint_path(tmp_path / "b", run).is_file()
    prob3, rec3 = fresh()
    resumed = run_long(prob3, run, "displacement", out=tmp_path / "b", rtol=1e-2,
                       checkpoint_steps=5, recorder=rec3, progress=False, resume=True)
    assert np.array_equal(full.time, resumed.time)
    np.testing.assert_allclose(resumed.force, full.force, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(rec3.table()["fluid_load_support"], rec.table()["fluid_load_support"],
                               rtol=1e-10, atol=1e-14)
    assert not checkpoint_path(tmp_path / "b", run).exists()      # removed after completion


def test_sliding_steps_follow_the_path_not_the_advected_pressure(strip_mesh):
    """While the indenter slides, the step error is estimated on the depth only (the pressure
    field moves with the indenter; its fixed-frame extrapolation error is advection, which the
    path step limit controls).  Against the estimate with the pressure field: no more steps,
    every sliding step within slide_cfl h_c / v, and the fluid load support at the end the same
    to 1 % (a loose bound for two adaptive runs at rtol 1e-3; measured: 66 vs 104 steps,
    W_p/W equal to 3e-5)."""
    from ngcart.experiment.slide import SlidePath
    from ngcart.fem.device import P_WEIGHT
    path = SlidePath(np.array([0.0, 0.5, 0.75]), np.array([0.0, 0.0, 1.0]))     # 4 mm/s
    hist = LoadHistory(np.array([0.0, 0.5, 0.75]), np.array([0.0, 0.5, 0.5]))
    runs = {}
    for name in ("depth only", "with pressure"):
        prob = IndentationProblem(strip_mesh, Biphasic("small"), radius=R, thickness=1.5, order=1,
                                  path=path)
        if name == "with pressure":
            prob.time_error_weights = lambda t: (1.0, P_WEIGHT)
        else:
            assert prob.time_error_weights(0.6) == (1.0, 0.0)
            assert prob.time_error_weights(0.4) == (1.0, P_WEIGHT)
        tr = integrate(prob, hist, control="force", rtol=1e-3, dt0=1e-4)
        runs[name] = (tr, prob.slide_step(4.0))
    (a, cfl), (b, _) = runs["depth only"], runs["with pressure"]
    sliding = a.time[1:] > 0.5 + 1e-9
    assert np.max(np.diff(a.time)[sliding]) <= cfl * (1 + 1e-9)
    assert a.stats["steps"] <= b.stats["steps"]
    fls_a, fls_b = a.fluid_force[-1] / a.force[-1], b.fluid_force[-1] / b.force[-1]
    assert abs(fls_a / fls_b - 1) < 0.01, (fls_a, fls_b)


def test_split_tangent_is_the_full_linearisation(strip_mesh):
    """The tangent of :class:`ngcart.fem.active_set.SplitJacobian` against NGSolve's own
    linearisation of the residual form (an independent path): fresh, and lagged at the same
    state after theta changed (the lagged parts then are exact), both to 1e-12 of the largest
    entry; at a moved state the lagged tangent differs."""
    model = Biphasic("finite", ["strain_permeability"], M=4.0)
    prob = IndentationProblem(strip_mesh, model, radius=R, thickness=1.5, order=1)
    integrate(prob, _ramp(0.1, 0.5, 0.2), control="displacement")
    vals = prob.a.mat.AsVector().FV().NumPy()

    def full():
        prob.a.AssembleLinearization(prob.gf.vec)
        return vals.copy()
    assert prob.assemble_jacobian(refresh=True)
    fresh = vals.copy()
    ref = full()
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(fresh - ref)) < 1e-12 * scale
    prob.theta.Set(0.5 * prob.theta.Get())
    assert not prob.assemble_jacobian()
    lagged = vals.copy()
    assert np.max(np.abs(lagged - full())) < 1e-12 * scale
    prob.gf.vec.FV().NumPy()[prob.blocks["u"]] *= 1.5
    assert not prob.assemble_jacobian()
    moved = vals.copy()
    assert np.max(np.abs(moved - full())) > 1e-6 * scale
