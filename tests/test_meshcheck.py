"""The mesh's own error as the rival of every move (ngcart.loop.meshcheck): plugs synthesised
on a fine mesh (order 2, 24 layers) and fitted on a coarse one (order 1, 4 layers; its error
~0.02 N rms).  Base-model data with noise far below that error: the coarse fit's best move is
an effect the data do not have, and the diagnosis says "resolution" instead; with noise well
above it, "noise".  Data with a hidden strain-dependent permeability and noise above the mesh
error: the effect is named as before, the check computed and not a rival."""
import json

import pytest

from ngcart.fem.setups import MeshOptions
from ngcart.loop.diagnosis import diagnose
from ngcart.loop.fitting import fit
from ngcart.loop.meshcheck import COMPETITIVE, finer_options
from ngcart.loop.sensitivity import ForwardBank
from ngcart.loop.synth import synthesize
from ngcart.physics.model import Biphasic
from ngcart.physics.modelfile import ModelSpec
from ngcart.verification.hidden import experiment

pytestmark = pytest.mark.loop

COARSE = MeshOptions(order=1, layers=4)
CANDIDATES = ["strain_permeability", "viscoelastic", "depth_modulus"]


@pytest.fixture(scope="module")
def fits():
    exp = experiment("confined-compression", (5.0, 50.0))
    out = {}
    for M, noise in ((0.0, 1e-4), (0.0, 0.05), (3.0, 0.05)):   # noise 200x below / 2.5x above the mesh error
        truth = Biphasic("small", ("strain_permeability",), E=0.5, k0=0.02, M=M)
        data = synthesize(exp, truth, noise=noise, seed=1, options=MeshOptions(order=2, layers=24))
        out[M, noise] = fit(data, ModelSpec("small", (), {"E": 0.4, "k0": 0.03}, ("E", "k0")),
                            bank=ForwardBank(data, COARSE, rtol=1e-3))
    return out


def test_finer_options_halve_the_element_size_or_double_the_layers():
    conf = experiment("confined-compression", (5.0,))
    unconf = experiment("unconfined-compression", (5.0,))
    assert finer_options(conf, COARSE).layers == 8
    assert finer_options(conf, MeshOptions(order=2)).layers == 24          # default 12
    assert finer_options(conf, MeshOptions(maxh=0.25)).layers == 8         # h / maxh = 4
    assert finer_options(unconf, MeshOptions(maxh=0.5)).maxh == 0.25
    assert finer_options(unconf, MeshOptions()).maxh == pytest.approx(1.0 / 8)   # min(h, w/2)/4 / 2


def test_a_move_below_the_mesh_error_names_no_effect(fits, tmp_path):
    res = fits[0.0, 1e-4]
    dx = diagnose(res, candidates=CANDIDATES)
    m = dx.mesh
    assert dx.verdict == "resolution" and dx.effect is None, dx.explanation
    assert m.computed and m.rival and m.statistic >= COMPETITIVE * dx.best.statistic
    assert m.rms > 10 * res.noise                        # the mesh error, far above this noise
    assert "--maxh" in dx.explanation and f"{m.statistic:.1f}" in dx.explanation
    dx.write(tmp_path, figures=False)
    record = json.loads((tmp_path / "diagnosis.json").read_text())
    assert record["verdict"] == "resolution" and record["move"] is None
    assert record["mesh_check"]["LM_refine"] == pytest.approx(m.statistic)
    assert record["mesh_check"]["LM_h"] == pytest.approx(m.potential)
    assert record["mesh_check"]["mesh_error_rms"] == pytest.approx(m.rms)
    off = diagnose(res, candidates=CANDIDATES, refine=False)    # without the check: a false effect
    assert off.verdict in ("missing-effect", "wrong-form") and off.mesh is None
    assert m.score >= m.raw / m.inflation / 2                     # the data carry the mesh error


def test_noise_above_the_mesh_error_leaves_the_usual_verdicts(fits):
    assert diagnose(fits[0.0, 0.05], candidates=CANDIDATES).verdict == "noise"
    dx = diagnose(fits[3.0, 0.05], candidates=CANDIDATES)
    assert dx.verdict == "missing-effect" and dx.effect == "strain_permeability", dx.explanation
    assert dx.mesh.computed and not dx.mesh.rival and dx.mesh.ratio < COMPETITIVE / 2


def test_the_command_line_switches_the_check_off(tmp_path):
    """diagnose and improve take --no-mesh-check (default: the check is on)."""
    from ngcart.cli.main import parser
    for cmd in ("diagnose", "improve"):
        base = [cmd, "exp.toml", "--model", "m.toml", "--out", str(tmp_path / cmd)]
        assert parser().parse_args(base).no_mesh_check is False
        assert parser().parse_args(base + ["--no-mesh-check"]).no_mesh_check is True


def one_finer_solve(res, best):
    """The mesh check's statistics of ``res`` from one solve at the finer mesh and rtol/10."""
    import numpy as np
    from ngcart.loop.meshcheck import TIME_FACTOR, MeshCheck, _statistics
    bank = ForwardBank(res.experiment, finer_options(res.experiment, res.bank.options),
                       rtol=res.bank.rtol / TIME_FACTOR)
    fm = bank.get(res.kinematics, res.effects, res.options)
    e = np.concatenate([p - c for p, c in zip(fm.predict(dict(res.values)), res.prediction)])
    out = MeshCheck(best=best.name, best_statistic=best.statistic, rms=float(np.sqrt(np.mean(e ** 2))))
    _statistics(out, res, e, best)
    return out


def test_the_mesh_error_in_two_parts_is_the_error_of_one_finer_solve(fits):
    """e_h = e_space (the finer mesh on the fit's time steps) + e_time (rtol/10 on the fit's
    mesh), asked for, against one solve at both (twice the layers, rtol/10): to first order the
    same error; the default for a confined column is that one solve.
    Measured 2026-12-25: rms 0.022154 vs 0.022201 N (0.2 %), LM_refine 97257 vs 96643 (0.6 %);
    asserted to 2 % and 5 %.  The coarse column's error is spatial (4 layers of order 1)."""
    from ngcart.loop.meshcheck import Refinement
    res = fits[0.0, 1e-4]
    best = diagnose(res, candidates=CANDIDATES, refine=False).best
    m = Refinement(split=True).check(res, best)
    assert m.computed and m.space_note == "on the fit's time steps"
    assert m.space_rms > 20 * m.time_rms
    joint = one_finer_solve(res, best)
    assert m.rms == pytest.approx(joint.rms, rel=0.02)
    assert m.score == pytest.approx(joint.score, rel=0.05)
    # a confined column is solved once at both by default (twice the unknowns: SPLIT_UNKNOWNS)
    once = Refinement().check(res, best)
    assert once.space_note == "one solve at both" and once.space_rms is None
    assert once.rms == pytest.approx(joint.rms, rel=1e-9) and once.score == pytest.approx(joint.score, rel=1e-9)
    assert m.potential == pytest.approx(joint.potential, rel=0.05)


@pytest.mark.slow
def test_the_indenters_mesh_error_in_two_parts_agrees_with_one_finer_solve():
    """The same on the indenter (2 and 5 s indentation with withdrawal, fibrils hidden, the base
    model fitted at h 1 mm): the finer mesh replays the fit's steps, cutting those whose contact
    active set cycles there; rms and LM_h of e_h agree with one solve at h/2, rtol/10 to 5 %
    (measured at h 0.5, 2026-12-25: 0.00991 vs 0.00996 N/mm, LM_h 148.0 vs 153.3)."""
    from ngcart.loop.meshcheck import Refinement
    from ngcart.verification.hidden import (HiddenCase, builtin_effects, indentation_available,
                                            indentation_experiment, synthetic)
    if not indentation_available():
        pytest.skip("indentation is not available")
    options = MeshOptions(order=1, maxh=1.0)
    case = HiddenCase("tiny", indentation_experiment((2.0, 5.0), hold=10.0, unload=True), ("fibrils",),
                      dict(E=0.5, k0=0.02, K=3.5), dict(E=0.4, k0=0.03), noise=0.002, options=options,
                      rtol=1e-3, data_rtol=5e-4)
    data = synthetic(case)
    res = fit(data, ModelSpec("small", (), dict(E=1.5, k0=0.075), ("E", "k0")),
              bank=ForwardBank(data, options, rtol=1e-3), gain_tol=0.01, grid_span=0.05)
    best = diagnose(res, candidates=builtin_effects(), refine=False).best
    m = Refinement().check(res, best)
    assert m.computed and m.space_note.startswith("on the fit's time steps"), m.space_note
    joint = one_finer_solve(res, best)
    assert m.rms == pytest.approx(joint.rms, rel=0.05)
    assert m.potential == pytest.approx(joint.potential, rel=0.05)
