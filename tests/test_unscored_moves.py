"""A move whose sensitivity cannot be computed is *not scored* -- never a zero score.

The diagnosis then says which moves it could not score and why (verdict "incomplete") and
names no effect, calls nothing noise or a discrepancy; ``improve`` stops there.  A perturbed run
that fails on the fit's time grids is retried with every step halved (the base of the
difference quotients solved there too): scored as when nothing failed.

The device here is the confined plug with the finite-difference path forced (the path of the
indenter, whose moves cannot replay the fit's states); the failures are injected.
"""
import json

import pytest

import ngcart.loop.moves as moves_mod
from ngcart.io.errors import SolverError
from ngcart.loop.diagnosis import diagnose
from ngcart.loop.fitting import fit
from ngcart.loop.forward import ForwardModel
from ngcart.loop.improve import improve
from ngcart.loop.sensitivity import ForwardBank
from ngcart.verification.hidden import HiddenCase, base_spec, experiment, synthetic

pytestmark = pytest.mark.loop

CASE = HiddenCase("unscored", experiment("confined-compression", (5.0, 50.0)), ("strain_permeability",),
                  dict(E=0.5, k0=0.02, M=4.0), dict(E=0.45, k0=0.025))
CANDIDATES = ["strain_permeability", "fibrils", "viscoelastic"]


@pytest.fixture(scope="module")
def fitted():
    data = synthetic(CASE, seed=3)
    return data, fit(data, base_spec(CASE), bank=ForwardBank(data, CASE.options, rtol=CASE.rtol))


@pytest.fixture
def by_differences(monkeypatch):
    """The moves' sensitivities by finite differences on frozen grids (no replay)."""
    monkeypatch.setattr(ForwardModel, "replay_supported", lambda self, other=None: False)


def failing_for(monkeypatch, effect, *, only_on=None):
    """fd_jacobian raises SolverError for ``effect``'s moves (``only_on``: only while the forward
    model holds those grids); returns the list of calls (grids at the call)."""
    real = moves_mod.fd_jacobian
    calls = []

    def fd(fm, values, space, **kw):
        calls.append([g.copy() for g in fm.grids])
        if effect in fm.model.effect_names and (
                only_on is None or all(a.shape == b.shape and (a == b).all()
                                       for a, b in zip(fm.grids, only_on))):
            raise SolverError("contact active set did not settle (injected)")
        return real(fm, values, space, **kw)
    monkeypatch.setattr(moves_mod, "fd_jacobian", fd)
    return calls


def test_a_move_that_cannot_be_scored_makes_the_diagnosis_incomplete(fitted, by_differences, monkeypatch,
                                                                      tmp_path):
    data, res = fitted
    clean = diagnose(res, candidates=CANDIDATES, refine=False)
    assert clean.verdict == "missing-effect" and clean.effect == "strain_permeability", clean.report()
    failing_for(monkeypatch, "fibrils")
    dx = diagnose(res, candidates=CANDIDATES, refine=False)
    unscored = [c for c in dx.candidates if not c.scored]
    assert unscored and all(c.effect == "fibrils" for c in unscored)
    # the significant move is still scored, but an unscored move might explain more: no effect named
    assert dx.verdict == "incomplete" and dx.effect is None, dx.report()
    assert dx.candidates[-1] in unscored                       # ranked after every scored move
    assert f"could not score {len(unscored)} of {len(dx.candidates)} moves" in dx.explanation
    assert "add fibrils" in dx.explanation and "injected" in dx.explanation
    text = dx.report()
    assert "not scored" in text and "LM =       0.00" not in text
    dx.write(tmp_path, figures=False)
    doc = json.loads((tmp_path / "diagnosis.json").read_text())
    row = next(c for c in doc["candidates"] if c["effect"] == "fibrils")
    assert row["scored"] is False and row["statistic"] is None and row["p_value"] is None
    assert doc["verdict"] == "incomplete" and doc["move"] is None
    # improve stops there: nothing added, the verdict says why
    imp = improve(data, base_spec(CASE), fitted=res, candidates=CANDIDATES, refine=False,
                  cross_validate=False)
    assert imp.verdict == "incomplete" and len(imp.stages) == 1, imp.report()
    assert "could not score" in imp.explanation


def test_a_failure_on_the_fits_grids_is_retried_with_the_steps_halved(fitted, by_differences, monkeypatch):
    _, res = fitted
    clean = {c.name: c for c in diagnose(res, candidates=CANDIDATES, refine=False).candidates}
    calls = failing_for(monkeypatch, "strain_permeability", only_on=res.grids)
    dx = diagnose(res, candidates=CANDIDATES, refine=False)
    assert all(c.scored for c in dx.candidates), dx.report()
    assert dx.verdict == "missing-effect" and dx.effect == "strain_permeability"
    retried = dx.best
    halved = [c for c in calls if all(len(a) == 2 * len(b) - 1 for a, b in zip(c, res.grids))]
    assert halved and all((a[::2] == b).all() for a, b in zip(halved[0], res.grids))
    # the quotients on the halved grids: the same statistic to the time-step error (rtol)
    assert retried.statistic == pytest.approx(clean[retried.name].statistic, rel=0.02)
    assert retried.estimate == pytest.approx(clean[retried.name].estimate, rel=0.02)
