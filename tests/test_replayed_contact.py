"""A replayed time grid of the indenter can follow the contact history of the run that made it
(ngcart.fem.stepper.integrate ``settled``; ngcart.loop.forward.SettledSets; ``follow=True``, what
difference quotients use): every step starts from, and accepts, the active set that run's step
settled on, so a perturbed run needs no active-set update and differs from the base only by
the parameter.

Tolerances: the replay at the base's own values reproduces the base to 1e-8 relative (Newton's
tolerance 1e-10 on another iteration path).  On a grid where a receding-edge point sits at its
switch (2 and 5 s indentation with withdrawal, fibrils, h 1 mm), the forward difference
(relative step 1e-6) that follows the settled sets agrees with the tangent-linear derivative
to 1e-3 of its largest value (measured 9e-5 for E, 1.4e-4 for k0); the plain replay settled that
point the other way in the perturbed run and was wrong by a factor of 166 (2026-12-24)."""
import dataclasses

import numpy as np
import pytest

from ngcart.fem.setups import MeshOptions
from ngcart.loop.forward import ForwardModel
from ngcart.physics.model import Biphasic
from ngcart.verification.hidden import indentation_available, indentation_experiment

pytestmark = pytest.mark.skipif(not indentation_available(), reason="indentation is not available")


def test_a_replayed_indenter_grid_starts_every_step_from_its_settled_set():
    exp = indentation_experiment((2.0,), hold=4.0, unload=True)
    exp = dataclasses.replace(exp, runs=exp.runs[:1])
    fm = ForwardModel(exp, Biphasic("small", (), E=0.5, k0=0.02), MeshOptions(order=1, maxh=1.0),
                      rtol=3e-3)
    base = fm.predict({}, adapt=True)[0]
    steps = len(fm.grids[0]) - 1
    traj = fm.trajectories[0]
    assert traj.settled is not None and len(traj.settled) == steps
    assert fm.settled.get(exp.runs[0], fm.grids[0]) is traj.settled
    prob = fm.problem
    same = fm.predict({}, adapt=False, follow=True)[0]
    assert prob.stats["replayed_sets"] == steps and prob.stats["active_set_updates"] == 0
    np.testing.assert_allclose(same, base, rtol=1e-8, atol=1e-10 * np.max(np.abs(base)))
    fm.predict({}, adapt=False)                    # a plain replay does not follow them
    assert prob.stats["replayed_sets"] == 0
    other = dataclasses.replace(exp.runs[0], name="another run")   # nor another run's grid
    assert fm.settled.get(other, fm.grids[0]) is None


def test_a_difference_quotient_that_follows_the_settled_sets_is_the_derivative():
    exp = indentation_experiment((2.0, 5.0), hold=10.0, unload=True)
    fm = ForwardModel(exp, Biphasic("small", ("fibrils",), E=0.5, k0=0.02, K=3.5),
                      MeshOptions(order=1, maxh=1.0), rtol=1e-3)
    # the base and its tangent-linear derivative from one adaptive run, whose grid and settled
    # sets the perturbed runs replay
    base, tangent = fm.tangent_jacobian(dict(fm.model.values), ("E", "k0"), adapt=True)
    T = np.vstack(tangent)
    for j, name in enumerate(("E", "k0")):
        v = fm.model.values[name]
        pert = fm.predict({name: v * (1 + 1e-6)}, adapt=False, follow=True)
        fm.model.set(**{name: v})
        fd = np.concatenate([(a - b) / (v * 1e-6) for a, b in zip(pert, base)])
        assert np.max(np.abs(fd - T[:, j])) < 1e-3 * np.max(np.abs(T[:, j])), name


def _cycling_replay():
    """(forward model, names, its adapted grids, the trial values) of the two tests below: a
    fibril fit's grid (2 and 5 s indentation with withdrawal, h 1 mm, rtol 1e-3) and a trial
    point 3 % from it in E whose replay cycles at the withdrawal's end (E 0.51 did so until the
    indenter's linear start, 2026-12-25; of 13 points 0.48-0.53, 4 cycle now)."""
    exp = indentation_experiment((2.0, 5.0), hold=10.0, unload=True)
    fm = ForwardModel(exp, Biphasic("small", ("fibrils",), E=0.5, k0=0.02, K=3.5),
                      MeshOptions(order=1, maxh=1.0), rtol=1e-3)
    names = ("E", "k0", "K")
    fm.tangent_jacobian(dict(fm.model.values), names, adapt=True)
    return fm, names, [g.copy() for g in fm.grids], dict(E=0.515, k0=0.02, K=3.5)


def test_a_tangent_linear_replay_cuts_a_grid_step_that_cycles_and_stays_on_the_grid(monkeypatch):
    """A fit's trial point 3 % from the grid's (E 0.5 -> 0.515; 4 of 13 points 0.48-0.53 fail so,
    measured 2026-12-25): the replay's step at the withdrawal's end cycles in the active set. With
    GRID_CUTBACKS the tangent-linear replay cuts that step and keeps every grid point; it agrees
    with an adaptive run at those values to 2e-3 of the peak force (both at rtol 1e-3; measured
    7.8e-4), and its sensitivities with the adaptive run's to 0.25 of each column's peak (measured
    0.017, 0.086, 0.030 for E, k0, K; plain replays that need no cut gave 0.03, 0.09-0.20,
    0.03-0.07 -- sensitivities on another grid, compared by interpolation across the
    withdrawal's kinks).  Without cutbacks the same replay fails.
    (The cycle's least misplaced contact force is not accepted here: CYCLE_FORCE_FACTOR 0; the
    next test accepts it.)"""
    from ngcart.fem import indentation
    from ngcart.io.errors import SolverError
    from ngcart.loop import forward
    monkeypatch.setattr(indentation, "CYCLE_FORCE_FACTOR", 0.0)
    fm, names, grids, trial = _cycling_replay()
    monkeypatch.setattr(forward, "GRID_CUTBACKS", 0)
    with pytest.raises(SolverError, match="active set did not settle"):
        fm.tangent_jacobian(trial, names, adapt=False, follow=True)
    monkeypatch.setattr(forward, "GRID_CUTBACKS", 3)
    pred, jac = fm.tangent_jacobian(trial, names, adapt=False, follow=True)
    cut = [len(tr.time) - len(g) for tr, g in zip(fm.trajectories, grids)]
    assert max(cut) > 0 and all(np.all(np.isin(g, tr.time)) for tr, g in zip(fm.trajectories, grids))
    assert all(np.array_equal(a, g) for a, g in zip(fm.grids, grids))     # the grid is still the base's
    times = [tr.time for tr in fm.trajectories]
    ref, rjac = fm.tangent_jacobian(trial, names, adapt=True)
    # without data the outputs are at each run's own steps: compared on the replay's
    on = [np.interp(t, tr.time, r) for t, tr, r in zip(times, fm.trajectories, ref)]
    peak = max(np.max(np.abs(r)) for r in ref)
    assert max(np.max(np.abs(a - b)) for a, b in zip(pred, on)) < 2e-3 * peak
    for j, n in enumerate(names):
        col = [np.interp(t, tr.time, r[:, j]) for t, tr, r in zip(times, fm.trajectories, rjac)]
        scale = max(np.max(np.abs(c)) for c in col)
        assert max(np.max(np.abs(a[:, j] - c)) for a, c in zip(jac, col)) < 0.25 * scale, n


def test_a_grid_replay_accepts_a_cycle_by_its_misplaced_contact_force(monkeypatch):
    """The replay of the test above, which cuts its steps where the cycle's least misplaced
    contact force is not accepted (CYCLE_FORCE_FACTOR 0), keeps its grid uncut where it is
    (below rtol x the load's force scale, ngcart.fem.contact.SetCheck.force), and agrees with
    the adaptive run as closely as the cut replay (2e-3 of the peak force)."""
    from ngcart.fem import indentation
    fm, names, grids, trial = _cycling_replay()
    with monkeypatch.context() as m:
        m.setattr(indentation, "CYCLE_FORCE_FACTOR", 0.0)
        fm.tangent_jacobian(trial, names, adapt=False, follow=True)
        assert sum(tr.stats.get("cutbacks", 0) for tr in fm.trajectories) > 0
    pred, jac = fm.tangent_jacobian(trial, names, adapt=False, follow=True)
    assert sum(tr.stats.get("cutbacks", 0) for tr in fm.trajectories) == 0
    assert all(np.array_equal(tr.time, g) for tr, g in zip(fm.trajectories, grids))
    ref, _ = fm.tangent_jacobian(trial, names, adapt=True)
    on = [np.interp(g, tr.time, r) for g, tr, r in zip(grids, fm.trajectories, ref)]
    peak = max(np.max(np.abs(r)) for r in ref)
    assert max(np.max(np.abs(a - b)) for a, b in zip(pred, on)) < 2e-3 * peak


@pytest.mark.parametrize("own_grid", [True, pytest.param(False, marks=pytest.mark.slow)])
def test_a_fit_ending_on_a_replayed_grid_is_solved_again_so_its_moves_can_be_scored(own_grid, monkeypatch):
    """A base fit of fibril data (2 s indentation with withdrawal, h 1 mm) ends on a grid
    adapted up to 5 % away (GRID_SPAN), whose contact history is not the end point's: the
    diagnosis's perturbed runs then cycle at the withdrawal and no move can be scored
    (measured 2026-12-25 on two runs: every move "not scored", verdict incomplete).  The fit
    solves its end point again on grids adapted at it (Objective.own_grid), and every move is
    scored."""
    from ngcart.loop import objective
    from ngcart.loop.diagnosis import diagnose
    from ngcart.loop.fitting import fit
    from ngcart.loop.sensitivity import ForwardBank
    from ngcart.physics.modelfile import ModelSpec
    from ngcart.verification.hidden import HiddenCase, synthetic
    if not own_grid:
        monkeypatch.setattr(objective.Objective, "own_grid", lambda self, theta: False)
    # the moves by difference quotients (as for a fitted model with internal variables): the
    # null replay follows the recorded states and needs no perturbed run
    monkeypatch.setattr(ForwardModel, "replay_supported", lambda self, other=None: False)
    options = MeshOptions(order=1, maxh=1.0)
    case = HiddenCase("replayed end point", indentation_experiment((2.0, 5.0), hold=10.0, unload=True),
                      ("fibrils",), dict(E=0.5, k0=0.02, K=3.5), dict(E=0.4, k0=0.03), noise=0.002,
                      options=options, rtol=1e-3, data_rtol=5e-4)
    data = synthetic(case)
    res = fit(data, ModelSpec("small", (), dict(E=0.4, k0=0.03), ("E", "k0")),
              bank=ForwardBank(data, options, rtol=1e-3), gain_tol=objective.GAIN_TOL,
              grid_span=objective.GRID_SPAN)
    again = any("solved again on grids adapted at it" in m for m in res.log)
    assert again == own_grid
    d = diagnose(res, candidates=("fibrils", "viscoelastic"), refine=False)
    if own_grid:
        assert all(c.scored for c in d.candidates) and d.verdict == "missing-effect"
        assert d.best.effect == "fibrils"          # measured: score 3364 against viscoelastic's 2571
    else:                           # the defect the re-solve removes (this case reproduces it)
        assert d.verdict == "incomplete"


def test_the_null_replay_of_the_indenter_is_the_tangent_linear_derivative():
    """The moves' sensitivities replayed along the fitted model's recorded states and contact
    sets (ForwardModel.null_columns: each move's parameter term by one residual replay, then one
    factorisation per step for all moves), fibrils fitted, 2 and 5 s indentation with
    withdrawal, h 1 mm, against an independent derivative of each moved structure at its null:
    its own tangent-linear run (a Newton solve with the parameter term from a central residual
    difference) for add strain_permeability and add depth_modulus, a forward difference
    following the settled sets for add viscoelastic (internal variables, no tangent-linear
    run).  Agreement to 1e-4 of each column's peak (measured 2.1e-5, 2.3e-5 and 9.6e-5; the
    difference quotient's own error near the withdrawal is ~1e-4); moves batched or alone give
    the same columns to round-off; a recorded model with internal variables is not replayed."""
    from ngcart.loop.sensitivity import ForwardBank
    from ngcart.physics.model import catalog
    exp = indentation_experiment((2.0, 5.0), hold=10.0, unload=True)
    bank = ForwardBank(exp, MeshOptions(order=1, maxh=1.0), rtol=1e-3)
    values = dict(E=0.5, k0=0.02, K=3.5)
    fitted = bank.get("small", ("fibrils",))
    base = fitted.predict(values, adapt=True)
    records = fitted.record(values)
    requests = []
    for extra, name in (("strain_permeability", "M"), ("depth_modulus", "depth_s"), ("viscoelastic", "g1")):
        fm = bank.get("small", ("fibrils", extra))
        fm.grids = [g.copy() for g in fitted.grids]
        at = dict(fm.model.values, **values)
        at[name] = catalog(("fibrils", extra))[name].null
        assert fm.replay_supported(fitted)
        requests.append((fm, at, (name,), (1e-6,)))
    assert not fitted.replay_supported(requests[2][0])      # viscoelastic recorded: not replayed
    cols = fitted.null_columns(values, requests, lambda: records)
    alone = fitted.null_columns(values, requests[1:2], lambda: records)
    assert max(np.max(np.abs(a - b)) for a, b in zip(cols[1], alone[0])) < 1e-12
    for (fm, at, names, _), col in zip(requests, cols):
        if names == ("g1",):
            h = 1e-6
            pert = fm.predict(dict(at, g1=h), adapt=False, follow=True)
            ref = [((a - b) / h)[:, None] for a, b in zip(pert, base)]
        else:
            _, ref = fm.tangent_jacobian(at, names, adapt=False, follow=True)
        a, b = np.concatenate([c[:, 0] for c in col]), np.concatenate([r[:, 0] for r in ref])
        assert np.max(np.abs(a - b)) < 1e-4 * np.max(np.abs(b)), names
