"""Leave-one-run-out: the held-out fits seeded with the full fit's evaluation at its optimum
(ngcart.loop.crossval) give what unseeded ones give, with one solve fewer each."""
import pytest

from ngcart.loop.crossval import leave_one_run_out
from ngcart.loop.fitting import fit
from ngcart.loop.sensitivity import ForwardBank
from ngcart.verification.hidden import HiddenCase, base_spec, experiment, synthetic

pytestmark = pytest.mark.loop

CASE = HiddenCase("three ramps", experiment("confined-compression", (5.0, 20.0, 50.0), hold=100.0), (),
                  dict(E=0.5, k0=0.02), dict(E=0.4, k0=0.03))


@pytest.fixture(scope="module")
def full():
    data = synthetic(CASE, seed=2)
    return fit(data, base_spec(CASE), bank=ForwardBank(data, CASE.options, rtol=CASE.rtol))


def test_seeded_held_out_fits_equal_the_unseeded_ones_with_one_solve_fewer(full):
    seeded, plain = leave_one_run_out(full), leave_one_run_out(full, reuse=False)
    for a, b in zip(seeded.runs, plain.runs):
        # the seed's values are the start's to round-off (log/exp): the same fit to ~1e-12
        assert a["chi2"] == pytest.approx(b["chi2"], rel=1e-9)
        for n in full.free:
            assert a["values"][n] == pytest.approx(b["values"][n], rel=1e-9)
        assert a["nfev"] == b["nfev"] - 1


MISSING = HiddenCase("three ramps, strain-dependent permeability hidden",
                     experiment("confined-compression", (5.0, 20.0, 50.0), hold=100.0), ("strain_permeability",),
                     dict(E=0.5, k0=0.02, M=3.0), dict(E=0.4, k0=0.03))


@pytest.mark.parametrize("case", [CASE, MISSING], ids=["model right", "an effect missing"])
def test_the_held_out_bound_lies_below_every_held_out_fit(case, full):
    """held_out_bound: each run's bound (0.9 x its chi^2 at the full fit) lies below the chi^2
    of its leave-one-run-out prediction -- at the noise and with a misfit 10x the noise -- and
    the pooled bound below the pooled held-out misfit; the bound says it is one."""
    from ngcart.loop.crossval import BOUND_FRACTION, held_out_bound
    if case is CASE:
        f = full
    else:
        data = synthetic(case, seed=3)
        f = fit(data, base_spec(case), bank=ForwardBank(data, case.options, rtol=case.rtol))
        assert f.rms_over_noise > 3.0                  # the base model misses the effect
    bound, exact = held_out_bound(f), leave_one_run_out(f)
    assert bound.bound and not exact.bound and bound.to_dict()["lower_bound"]
    for b, e, m, p in zip(bound.runs, exact.runs, f.measured, f.prediction):
        assert b["chi2"] == pytest.approx(BOUND_FRACTION * float((((m - p) / f.noise) ** 2).sum()))
        assert b["chi2"] <= e["chi2"]
    assert bound.rms_over_noise < exact.rms_over_noise
    assert bound.describe().startswith(">= ")
