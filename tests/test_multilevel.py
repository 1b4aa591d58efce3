"""Two-level fit: the coarse optimum is a warm start, the answer is the fine fit's own."""
import pytest

from ngcart.fem.setups import MeshOptions
from ngcart.loop.fitting import fit
from ngcart.loop.multilevel import multilevel_fit
from ngcart.loop.sensitivity import ForwardBank
from ngcart.verification.hidden import HiddenCase, base_spec, experiment, synthetic

pytestmark = pytest.mark.loop

FINE, FINE_RTOL = MeshOptions(order=1, layers=4), 2e-3


@pytest.fixture(scope="module")
def case_and_data():
    case = HiddenCase("plug", experiment("confined-compression", (5.0, 40.0), hold=100.0), (),
                      dict(E=0.5, k0=0.02), dict(E=0.35, k0=0.035), options=FINE, rtol=FINE_RTOL)
    return case, synthetic(case)


def test_multilevel_fit_reaches_the_direct_fit_with_fewer_fine_evaluations(case_and_data):
    case, data = case_and_data
    spec = base_spec(case)
    direct = fit(data, spec, bank=ForwardBank(data, FINE, rtol=FINE_RTOL))
    ml = multilevel_fit(data, spec, coarse=ForwardBank(data, MeshOptions(order=1, layers=2), rtol=5e-3),
                        bank=ForwardBank(data, FINE, rtol=FINE_RTOL))
    f = ml.fine
    for n in ("E", "k0"):
        # same optimum up to the optimiser's tolerance (xtol 1e-5 in log E, log k0), far below stderr
        assert abs(f.values[n] - direct.values[n]) < 0.05 * direct.stderr[n]
        assert ml.gap_over_stderr[n] == pytest.approx(abs(ml.coarse.values[n] - f.values[n]) / f.stderr[n])
    assert f.nfev < direct.nfev
    assert ml.agree == all(g <= ml.tolerance for g in ml.gap_over_stderr.values())
    assert f.chi2 == pytest.approx(direct.chi2, rel=1e-4)


def test_a_two_level_refit_reaches_the_direct_refit_with_its_noise_and_fewer_fine_evaluations(
        case_and_data, monkeypatch):
    """two_level_refit (improve's refits with a coarse bank): the answer is the fine refit's own;
    where the coarse optimum misleads (forced here) the refit's starts are tried on the fine level."""
    from ngcart.loop import multilevel
    from ngcart.loop.multilevel import two_level_refit
    case, data = case_and_data
    spec = base_spec(case)
    first = fit(data, spec, bank=ForwardBank(data, FINE, rtol=FINE_RTOL), noise=0.004)
    direct = first.refit_spec(spec)
    ml = two_level_refit(first, spec, coarse=ForwardBank(data, MeshOptions(order=1, layers=2), rtol=5e-3),
                         alternatives=[{"E": 0.6}])
    f = ml.fine
    assert f.noise == 0.004 and ml.coarse.noise == 0.004 and f.bank is first.bank
    assert ml.checks == 1 and "1 read back" in f.log[-1]     # the coarse optimum, solved once
    for n in ("E", "k0"):
        assert abs(f.values[n] - direct.values[n]) < 0.05 * direct.stderr[n]
    assert f.nfev < direct.nfev and f.chi2 == pytest.approx(direct.chi2, rel=1e-4)
    monkeypatch.setattr(multilevel, "MISLED", 0.0)
    misled = two_level_refit(first, spec, coarse=ForwardBank(data, MeshOptions(order=1, layers=2), rtol=5e-3),
                             alternatives=[{"E": 0.6}]).fine
    assert misled.nfev >= 2 + (f.nfev - 1)        # the start and its alternative evaluated too
    for n in ("E", "k0"):
        assert abs(misled.values[n] - direct.values[n]) < 0.05 * direct.stderr[n]


def test_improve_with_a_coarse_level_gives_the_loops_answer():
    """improve(coarse=...): the same moves and verdict, the final parameters within 0.2 of their
    standard errors of the loop without the coarse level (both stop within 0.1 stderr of their
    optimum, ngcart.loop.objective.GAIN_TOL)."""
    from ngcart.loop.improve import improve
    from ngcart.verification.hidden import CASES, builtin_effects
    case = CASES["strain_permeability (confined)"]
    data = synthetic(case)
    runs = {}
    for label, coarse in (("direct", None), ("two-level", ForwardBank(data, MeshOptions(order=1, layers=3),
                                                                      rtol=3e-3))):
        runs[label] = improve(data, base_spec(case), bank=ForwardBank(data, case.options, rtol=case.rtol),
                              candidates=builtin_effects(), coarse=coarse)
    a, b = runs["direct"], runs["two-level"]
    assert b.verdict == a.verdict and [s.move.name for s in b.stages[1:]] == [s.move.name for s in a.stages[1:]]
    assert any("multilevel:" in m for m in b.log)
    fa, fb = a.final.fit, b.final.fit
    for n in fa.free:
        assert abs(fb.values[n] - fa.values[n]) < 0.2 * fa.stderr[n], n


def test_the_screen_bounds_the_fine_chi2_from_below_and_stops_only_a_hopeless_refit(case_and_data):
    """two_level_refit(hopeless=...): the bound (sqrt(chi^2_coarse) - 2 ||d|| / sigma)^2 is below
    the fine refit's own chi^2 (here a misfitting spec: E held 16 % low), the refit is stopped
    (Screened) when the threshold lies below the bound and runs to the fine optimum when not; a
    coarse level that misleads (2 layers: its optimum at rms/noise 33 is at 68 on the fine level,
    the mesh moving the prediction by 1129 sigma; measured 2026-12-25) is never trusted to screen."""
    from ngcart.loop.multilevel import Screened, two_level_refit
    from ngcart.physics.modelfile import ModelSpec
    case, data = case_and_data
    first = fit(data, base_spec(case), bank=ForwardBank(data, FINE, rtol=FINE_RTOL), noise=0.004)
    wrong = ModelSpec("small", (), dict(E=0.42, k0=0.03), ("k0",))
    poor = two_level_refit(first, wrong, coarse=ForwardBank(data, MeshOptions(order=1, layers=2), rtol=5e-3),
                           hopeless=first.chi2 + 10.0).fine
    assert poor.rms_over_noise > 2.0
    coarse = ForwardBank(data, FINE, rtol=3 * FINE_RTOL)       # the time step's error only
    with pytest.raises(Screened) as e:
        two_level_refit(first, wrong, coarse=coarse, hopeless=first.chi2 + 10.0)
    s = e.value
    assert s.bound > first.chi2 + 10.0 and "screened on the coarse level" in str(s)
    full = two_level_refit(first, wrong, coarse=coarse, hopeless=s.bound + 1.0).fine
    assert s.bound <= full.chi2 and full.rms_over_noise > 2.5
    assert s.coarse.chi2 == pytest.approx(full.chi2, rel=0.5)


def test_the_screen_reads_the_coarse_minimum_as_its_end_point_less_the_gain_there():
    """A coarse fit that stopped early (COARSE_GAIN_TOL) may lie above its own minimum by the
    Gauss-Newton gain at its end point: the bound starts from chi^2 - gain, and the coarse
    level's stop is the looser of the caller's and COARSE_GAIN_TOL (its rough stop acts up to
    COARSE_ROUGH_GAIN_TOL)."""
    import math
    from types import SimpleNamespace

    import numpy as np

    from ngcart.loop.multilevel import COARSE_GAIN_TOL, COARSE_ROUGH_GAIN_TOL, coarse_stop, fine_chi2_bound
    r = np.array([6.0, 8.0])                                   # chi^2 100
    coarse = SimpleNamespace(chi2=100.0, gain=19.0, weighted_residual=r)
    at = r + np.array([0.3, 0.4])                              # ||d|| = 0.5
    bound, d = fine_chi2_bound(coarse, at)
    assert d == pytest.approx(0.5) and bound == pytest.approx((math.sqrt(81.0) - 2 * 0.5) ** 2)
    assert fine_chi2_bound(SimpleNamespace(chi2=100.0, gain=None, weighted_residual=r), at)[0] == \
        pytest.approx((10.0 - 1.0) ** 2)
    assert coarse_stop({"gain_tol": 0.01, "log": None}) == {
        "gain_tol": COARSE_GAIN_TOL, "rough_gain_tol": COARSE_ROUGH_GAIN_TOL, "log": None}
    assert coarse_stop({"gain_tol": 5.0})["gain_tol"] == 5.0 and "gain_tol" not in coarse_stop({})
