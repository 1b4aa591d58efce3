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
