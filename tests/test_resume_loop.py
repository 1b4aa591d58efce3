"""Checkpoints of the loop (ngcart.loop.journal): a fit or an improve interrupted after any forward
solve, continued by the same command with --resume, writes the uninterrupted result (every
number of fit.json / improve.json but the wall times, and the model files, identical); a
damaged checkpoint is named; the results replace an earlier command's in --out."""
import json
import re

import pytest

import ngcart.loop.forward
from ngcart.cli.main import main
from ngcart.loop.synth import write_synthetic
from ngcart.verification.hidden import HiddenCase, experiment, synthetic

pytestmark = pytest.mark.loop

CASE = HiddenCase("base", experiment("confined-compression", (5.0, 50.0)), (), dict(E=0.5, k0=0.02),
                  dict(E=0.4, k0=0.03))
MODEL = '[model]\nkinematics = "small"\n[parameters]\nE = "0.4 MPa"\nk0 = "0.03 mm^4/(N s)"\n'


@pytest.fixture(scope="module")
def d(tmp_path_factory):
    d = tmp_path_factory.mktemp("loop")
    write_synthetic(synthetic(CASE, seed=3), d / "data")
    (d / "model.toml").write_text(MODEL)
    return d


def _argv(d, command, out, *extra):
    more = ["--max-stages", "1", "--no-held-out"] if command == "improve" else []
    return [command, str(d / "data" / "experiment.toml"), "--model", str(d / "model.toml"),
            "--out", str(d / out), "--accuracy", "fast", "--quiet", *more, *extra]


def _result(folder, command):
    """The result files of ``command`` in ``folder`` with the wall times taken out."""
    main_json = {"fit": "fit.json", "improve": "improve.json"}[command]
    text = re.sub(r'"wall_time_s": [0-9.e+-]+', '"wall_time_s": 0', (folder / main_json).read_text())
    model = {"fit": "fitted_model.toml", "improve": "final_model.toml"}[command]
    return json.loads(text), (folder / model).read_text()


def _same(a, b, rel=1e-6) -> bool:
    """a == b, floats to ``rel``: the diagnosis after a resumed fit replays the fitted states with
    factorisations the resumed process made itself (ngcart.loop.moves.fit_records), which agree with
    the uninterrupted process's to round-off (measured: 2e-11 in rms/noise, 5e-8 in p-values)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or abs(a - b) <= rel * max(abs(a), abs(b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k], rel) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y, rel) for x, y in zip(a, b))
    return a == b


def _counting_solves():
    """Wrap ForwardModel.solve_run to count its calls; returns (counter, undo)."""
    real = ngcart.loop.forward.ForwardModel.solve_run
    calls = {"n": 0}

    def solve_run(self, *a, **kw):
        calls["n"] += 1
        return real(self, *a, **kw)
    ngcart.loop.forward.ForwardModel.solve_run = solve_run
    return calls, lambda: setattr(ngcart.loop.forward.ForwardModel, "solve_run", real)


@pytest.fixture(scope="module")
def reference(d):
    """The uninterrupted results, and how many forward solves of a run each command takes."""
    out, solves = {}, {}
    for command in ("fit", "improve"):
        calls, undo = _counting_solves()
        try:
            assert main(_argv(d, command, f"ref_{command}")) == 0
        finally:
            undo()
        out[command] = _result(d / f"ref_{command}", command)
        solves[command] = calls["n"]
    return out, solves


def _interrupt_after(monkeypatch, n):
    """KeyboardInterrupt (as from Ctrl-C) at the n-th forward solve of a run."""
    real = ngcart.loop.forward.ForwardModel.solve_run
    calls = {"n": 0}

    def solve_run(self, *a, **kw):
        calls["n"] += 1
        if calls["n"] == n:
            raise KeyboardInterrupt
        return real(self, *a, **kw)
    monkeypatch.setattr(ngcart.loop.forward.ForwardModel, "solve_run", solve_run)
    return calls


#: where the run is cut: at the first solve, a fifth or a half of the way, or at the last solve
@pytest.mark.parametrize("command, where", [("fit", 0.0), ("fit", 0.5), ("improve", 0.2), ("improve", 1.0)])
def test_an_interrupted_loop_resumes_to_the_identical_result(d, reference, monkeypatch, capsys,
                                                             command, where):
    results, solves = reference
    n = 1 + round(where * (solves[command] - 1))
    out = d / f"cut_{command}_{n}"
    _interrupt_after(monkeypatch, n)
    assert main(_argv(d, command, out.name)) == 130
    err = capsys.readouterr().err
    assert "continue with the same command and --resume" in err
    visible = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert visible == ["checkpoints"], visible                 # no result of the unfinished run
    stored = len(list((out / "checkpoints" / "solves").glob("*.solve")))
    assert stored == n - 1
    monkeypatch.undo()
    code = main(_argv(d, command, out.name, "--resume"))
    assert code == 0
    got = _result(out, command)
    assert got[1] == results[command][1]                       # the model file: identical
    assert _same(got[0], results[command][0])
    assert not (out / "checkpoints").exists()                  # the journal is deleted at the end


def _interrupted_fit(d, monkeypatch, name, n):
    """--out ``name`` of a fit interrupted at its n-th forward solve."""
    _interrupt_after(monkeypatch, n)
    assert main(_argv(d, "fit", name)) == 130
    monkeypatch.undo()
    return d / name


def test_resume_reads_back_instead_of_solving(d, monkeypatch, capsys):
    """The solves of an interrupted fit are not computed again on --resume."""
    out = _interrupted_fit(d, monkeypatch, "count", 6)
    calls = _interrupt_after(monkeypatch, 10 ** 9)
    assert main(_argv(d, "fit", out.name, "--resume")) == 0
    monkeypatch.undo()
    fresh = _interrupt_after(monkeypatch, 10 ** 9)
    assert main(_argv(d, "fit", "count_fresh")) == 0
    assert (calls["n"], fresh["n"]) == (fresh["n"] - 5, 10)


def _written(out):
    """The journal's solve files in the order they were written."""
    return sorted((out / "checkpoints" / "solves").glob("*.solve"), key=lambda p: p.stat().st_mtime_ns)


def test_a_damaged_checkpoint_is_named(d, monkeypatch, capsys):
    out = _interrupted_fit(d, monkeypatch, "damaged", 5)
    victim = _written(out)[-1]       # an optimiser step's solve: not taken for a solver failure
    victim.write_bytes(victim.read_bytes()[:40])                 # truncated
    capsys.readouterr()
    assert main(_argv(d, "fit", out.name, "--resume")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{victim}: --resume: the file is damaged" in err and "Fix: delete it" in err


def test_a_checkpoint_under_another_name_is_refused(d, monkeypatch, capsys):
    """A solve copied over another's file (same format, wrong key) is not replayed."""
    out = _interrupted_fit(d, monkeypatch, "copied", 4)
    first, second = _written(out)[0], _written(out)[-1]   # the start's over a later step's
    second.write_bytes(first.read_bytes())
    capsys.readouterr()
    assert main(_argv(d, "fit", out.name, "--resume")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{second}: --resume: the file is not the solve its name says" in err


def test_without_resume_the_checkpoints_of_an_earlier_run_are_dropped(d, monkeypatch, capsys):
    out = _interrupted_fit(d, monkeypatch, "fresh", 4)
    calls = _interrupt_after(monkeypatch, 10 ** 9)
    assert main(_argv(d, "fit", out.name)) == 0
    assert calls["n"] > 3 and "resuming" not in capsys.readouterr().out


def test_results_replace_those_of_an_earlier_command(d, reference, capsys):
    """improve, then fit, into one folder: only the fit's files (and the user's) are left."""
    out = d / "ref_improve"
    (out / "notes.txt").write_text("the user's")
    assert main(_argv(d, "fit", out.name)) == 0
    assert "(removed final_model.toml, improve.json, improve_error.png, improve_fits.png, stage0 of " \
           "an earlier run)" in capsys.readouterr().out
    names = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert names == ["fit.json", "fit_ramp_50_s_to_5.png", "fit_ramp_5_s_to_5.png", "fitted_model.toml",
                     "notes.txt"]
