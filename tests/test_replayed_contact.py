"""A replayed time grid of the indenter follows the contact history of the run that made it
(ngcart.fem.stepper.integrate ``settled``; ngcart.loop.forward.SettledSets): every step starts
from, and accepts, the active set that run's step settled on, so a perturbed run of a
difference quotient needs no active-set update and differs from the base only by the parameter.

Tolerances: the replay at the base's own values reproduces the base to 1e-8 relative (Newton's
tolerance 1e-10 on a different iteration path); a difference quotient with and without the
settled sets agree to 1e-4 relative (both are the same derivative when neither path crosses a
switch point)."""
import dataclasses

import numpy as np
import pytest

from ngcart.fem.setups import MeshOptions
from ngcart.loop.forward import ForwardModel, SettledSets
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
    same = fm.predict({}, adapt=False)[0]
    assert prob.stats["replayed_sets"] == steps and prob.stats["active_set_updates"] == 0
    np.testing.assert_allclose(same, base, rtol=1e-8, atol=1e-10 * np.max(np.abs(base)))
    h = 1e-6
    with_sets = (fm.predict({"E": 0.5 * (1 + h)}, adapt=False)[0] - base) / h
    fm.model.set(E=0.5)
    fm.settled = SettledSets()                      # the same replay without them
    without = (fm.predict({"E": 0.5 * (1 + h)}, adapt=False)[0] - base) / h
    assert prob.stats["replayed_sets"] == 0
    np.testing.assert_allclose(with_sets, without, rtol=1e-4, atol=1e-4 * np.max(np.abs(without)))
    # a grid of another run is not mistaken for this one's
    other = dataclasses.replace(exp.runs[0], name="another run")
    assert fm.settled.get(other, fm.grids[0]) is None
