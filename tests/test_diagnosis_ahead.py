"""The diagnosis's perturbed runs solved ahead as one batch of worker tasks (ngcart.loop.forward
.solve_ahead, for moves scored by difference quotients: here every move of the indenter, the
null replay switched off as for a fitted model with internal variables): the same candidates,
ranks and verdict as solving each move when it is scored, every solve read back.  A worker's
solve may differ from the parent's in the last digits (Newton starts from what that process
solved before), which the difference quotient amplifies by 1/h = 1e6: statistics agree to 1e-6
relative (measured 4e-7), far below the finite differences' own truncation noise (~1e-4)."""
import pytest

from ngcart.fem.setups import MeshOptions
from ngcart.loop.diagnosis import diagnose
from ngcart.loop.executor import ProcessExecutor
from ngcart.loop.fitting import fit
from ngcart.loop.forward import ForwardModel
from ngcart.loop.sensitivity import ForwardBank
from ngcart.verification.hidden import (
    HiddenCase,
    base_spec,
    builtin_effects,
    indentation_available,
    indentation_experiment,
    synthetic,
)

pytestmark = [pytest.mark.loop,
              pytest.mark.skipif(not indentation_available(), reason="indentation is not available")]


def test_moves_solved_ahead_score_as_the_moves_solved_one_by_one(monkeypatch):
    """Also the null replay (the moves' sensitivities along the fitted states, no perturbed run)
    in the parent and as one task per run on the workers (each records its run's states): the
    same candidates, statistics within 1e-6 relative (measured: equal to 7 digits).  (The
    difference quotients are not its reference on this coarse case: at the depth modulus's null
    they are off the tangent-linear derivative by 12 % (depth_s) and 41 % (depth_c1), where the
    replay agrees to 3e-6; statistics 120 / 64 against 272 / 172, while the refits lower chi^2
    by 1115 / 1026 and fibrils' by 549 (fd 45, replay 46).  tests/test_replayed_contact.py
    compares the replay with tangent-linear runs.)"""
    options = MeshOptions(order=1, maxh=1.0)
    case = HiddenCase("tiny indentation", indentation_experiment((2.0, 4.0), hold=4.0), ("fibrils",),
                      dict(E=0.5, k0=0.02, K=3.5), dict(E=0.6, k0=0.02), noise=0.002, options=options,
                      rtol=3e-3, data_rtol=1e-3)
    data = synthetic(case)
    serial = fit(data, base_spec(case), bank=ForwardBank(data, options, rtol=case.rtol))
    null_serial = diagnose(serial, candidates=builtin_effects(), refine=False)
    with monkeypatch.context() as m:
        m.setattr(ForwardModel, "replay_supported", lambda self, other=None: False)
        one_by_one = diagnose(serial, candidates=builtin_effects(), refine=False)
    left = []
    drop = ForwardModel.drop_ahead
    monkeypatch.setattr(ForwardModel, "drop_ahead", lambda fm: (left.append(len(fm._ahead)), drop(fm)))
    with ProcessExecutor(2) as ex:
        par = fit(data, base_spec(case), bank=ForwardBank(data, options, rtol=case.rtol, executor=ex))
        null_par = diagnose(par, candidates=builtin_effects(), refine=False)
        with monkeypatch.context() as m:
            m.setattr(ForwardModel, "replay_supported", lambda self, other=None: False)
            ahead = diagnose(par, candidates=builtin_effects(), refine=False)
    assert left and not any(left)                       # every solve done ahead was read back
    assert par.values == serial.values and par.chi2 == serial.chi2
    for x, y in ((ahead, one_by_one), (null_par, null_serial)):
        assert [c.name for c in x.candidates] == [c.name for c in y.candidates]
        for a, b in zip(x.candidates, y.candidates):
            assert a.statistic == pytest.approx(b.statistic, rel=1e-6), a.name
            assert a.estimate == pytest.approx(b.estimate, rel=1e-6), a.name
        assert x.verdict == y.verdict
