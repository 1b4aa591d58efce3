"""fit(): recovery, standard errors, outputs, the noise, and robustness to solver failures."""
import dataclasses
import json

import numpy as np
import pytest

import ngcart.physics.effects  # noqa: F401
from ngcart.io.errors import InputError, SolverError
from ngcart.loop.fitting import fit
from ngcart.loop.sensitivity import ForwardBank
from ngcart.physics.effects import catalog
from ngcart.physics.modelfile import load_model
from ngcart.verification.hidden import HiddenCase, base_spec, experiment, synthetic

pytestmark = pytest.mark.loop

CASE = HiddenCase("base", experiment("confined-compression", (5.0, 50.0)), (), dict(E=0.5, k0=0.02),
                  dict(E=0.4, k0=0.03))


@pytest.fixture(scope="module")
def data():
    return synthetic(CASE, seed=3)


@pytest.fixture(scope="module")
def result(data):
    return fit(data, base_spec(CASE), bank=ForwardBank(data, CASE.options, rtol=CASE.rtol))


def test_fit_recovers_the_true_parameters_within_their_standard_errors(result):
    for name, true in CASE.truth.items():
        assert abs(result.values[name] - true) < 3 * result.stderr[name], result.report()
        assert 0 < result.stderr[name] < 0.05 * true
    assert result.sensitivity == "tangent-linear" and result.success
    assert 0.8 < result.rms_over_noise < 1.2
    assert result.chi2 == pytest.approx(result.n_points * result.rms_over_noise ** 2)
    assert result.aic == pytest.approx(result.chi2 + 4) and result.noise == 0.005
    assert result.correlation.shape == (2, 2) and result.correlation[0, 0] == pytest.approx(1)
    text = result.report()
    assert "[[Parameters]]" in text and "C(E, k0)" in text and "Identifiability" in text


def test_fit_json_and_fitted_model(result, tmp_path):
    names = result.write(tmp_path)
    assert {"fit.json", "fitted_model.toml"} <= set(names) and any(n.startswith("fit_") for n in names)
    doc = json.loads((tmp_path / "fit.json").read_text())
    for key in ("parameters", "correlation", "identifiability", "noise", "rms", "rms_over_noise", "chi2",
                "aic", "bic", "n_points"):
        assert key in doc, key
    assert set(doc["parameters"]["E"]) >= {"value", "stderr", "unit", "at_bound"}
    assert doc["parameters"]["E"]["unit"] == "MPa" and doc["correlation"]["order"] == ["E", "k0"]
    assert doc["identifiability"]["collinearity_index"] > 1 and doc["identifiability"]["verdict"]
    assert doc["noise"]["source"] == "from the experiment file's noise"
    spec = load_model(tmp_path / "fitted_model.toml", catalog)
    assert spec.parameters["E"] == pytest.approx(result.values["E"], rel=1e-12)


def test_noise_is_estimated_when_the_file_has_none(data):
    quiet = dataclasses.replace(data, noise=None)
    res = fit(quiet, base_spec(CASE), bank=ForwardBank(quiet, CASE.options, rtol=CASE.rtol), optimize=False)
    assert "estimated from the data" in res.noise_source
    assert res.noise == pytest.approx(0.005, rel=0.2)


def test_a_solver_failure_makes_the_optimiser_step_back(data, monkeypatch):
    """The second evaluation (the first trial step) fails: the fit must go on and log it."""
    bank = ForwardBank(data, CASE.options, rtol=CASE.rtol)
    fm = bank.get("small", ())
    real = fm.tangent_jacobian
    calls = {"n": 0}

    def flaky(values, names, **kw):
        calls["n"] += 1
        if calls["n"] == 2:
            raise SolverError("Newton did not converge (injected)")
        return real(values, names, **kw)
    monkeypatch.setattr(fm, "tangent_jacobian", flaky)
    res = fit(data, base_spec(CASE), bank=bank)
    assert any("solver failed" in m and "stepping back" in m for m in res.log)
    assert abs(res.values["E"] - 0.5) < 3 * res.stderr["E"]


def test_a_fit_with_20_percent_failed_solves_reaches_the_same_optimum(data, monkeypatch):
    """Every fifth forward solve after the start fails (20 % of the trial points, at no fixed
    parameter set): the fit steps back from each, and ends within 0.1 standard errors of the
    fit without failures; if the end point fails it ends at its best point, not converged."""
    clean = fit(data, base_spec(CASE), bank=ForwardBank(data, CASE.options, rtol=CASE.rtol))
    bank = ForwardBank(data, CASE.options, rtol=CASE.rtol)
    fm = bank.get("small", ())
    real = fm.tangent_jacobian
    calls = {"n": 0, "failed": 0}

    def flaky(values, names, **kw):
        calls["n"] += 1
        if calls["n"] % 5 == 2:
            calls["failed"] += 1
            raise SolverError("Newton did not converge (injected)")
        return real(values, names, **kw)
    monkeypatch.setattr(fm, "tangent_jacobian", flaky)
    res = fit(data, base_spec(CASE), bank=bank)
    assert calls["failed"] >= 2 and calls["failed"] >= 0.15 * calls["n"]
    for name in res.free:
        assert abs(res.values[name] - clean.values[name]) < 0.1 * clean.stderr[name]
    assert res.success or "best point" in res.message


def test_the_solver_failing_at_the_start_is_a_clear_error(data, monkeypatch):
    bank = ForwardBank(data, CASE.options, rtol=CASE.rtol)
    fm = bank.get("small", ())

    def broken(*a, **k):
        raise SolverError("Newton did not converge")
    monkeypatch.setattr(fm, "tangent_jacobian", broken)
    with pytest.raises(SolverError, match="fails at the starting parameters"):
        fit(data, base_spec(CASE), bank=bank)


def test_fit_needs_data_and_known_parameters(data):
    with pytest.raises(InputError, match="has no measured data"):
        fit(CASE.experiment, base_spec(CASE))
    with pytest.raises(InputError, match="unknown free parameter 'G'"):
        fit(data, base_spec(CASE), ("E", "G"))


def test_fd_and_tangent_fits_agree(data, result):
    res = fit(data, base_spec(CASE), bank=ForwardBank(data, CASE.options, rtol=CASE.rtol), sensitivity="fd")
    assert res.sensitivity.startswith("finite differences")
    for n in ("E", "k0"):
        assert res.values[n] == pytest.approx(result.values[n], abs=0.1 * result.stderr[n])
        assert res.stderr[n] == pytest.approx(result.stderr[n], rel=1e-3)
    assert np.isclose(res.chi2, result.chi2, rtol=1e-3)


def test_the_other_argument_order_still_works_but_is_deprecated(data):
    bank = ForwardBank(data, CASE.options, rtol=CASE.rtol)
    with pytest.warns(DeprecationWarning, match=r"call fit\(experiment, model\)"):
        res = fit(base_spec(CASE), data, bank=bank, optimize=False)
    assert res.experiment is data and res.nfev == 1


def test_the_loops_gain_stop_reaches_the_same_optimum_within_a_tenth_of_a_stderr(data, result):
    """gain_tol (ngcart.loop.objective): the Gauss-Newton step's predicted chi^2 drop < 0.01 puts
    every parameter within 0.1 stderr of the optimum scipy's tolerances reach (measured: 0.003 on
    this seed, 0.014 on others); with grid_span the last evaluations replay a grid, so chi^2
    carries the adaptive grids' own noise, measured 0.003-0.15 between the two paths."""
    from ngcart.loop.objective import GAIN_TOL, GRID_SPAN
    res = fit(data, base_spec(CASE), bank=ForwardBank(data, CASE.options, rtol=CASE.rtol),
              gain_tol=GAIN_TOL, grid_span=GRID_SPAN)
    for n in ("E", "k0"):
        assert abs(res.values[n] - result.values[n]) < 0.1 * result.stderr[n]
        assert res.stderr[n] == pytest.approx(result.stderr[n], rel=1e-3)
    assert abs(res.chi2 - result.chi2) < 0.5 and res.success and "Gauss-Newton" in res.message
    assert res.nfev < result.nfev
