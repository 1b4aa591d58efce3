"""Kill tests: a confined three-run ``ngcart simulate`` killed by SIGINT, SIGTERM or SIGKILL at a
random moment after its first checkpoint, then the same command with --resume, gives the uninterrupted result (to 1e-12),
and the output folder never shows a result file of the unfinished experiment (slow: ~1.5 min).
"""
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from test_resume_confined import EXPERIMENT

REPO = Path(__file__).resolve().parents[1]
#: three runs at the 0.1 % resolution (order 3, 24 layers, rtol 1e-5): ~800 steps each
THREE_RUNS = EXPERIMENT + textwrap.dedent('''
    [[runs]]
    name = "slowest"
    program = [{ ramp = "0.15 mm", over = "20 s" }, { hold = "30 s" }]
''')


def _cmd(d, out, *extra):
    return [sys.executable, "-m", "ngcart.cli", "simulate", str(d / "exp.toml"), "--model",
            str(d / "model.toml"), "--out", str(d / out), "--accuracy", "0.1%", "--quiet", *extra]


def _env():
    return dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def _prediction(path):
    return np.loadtxt(path, delimiter=",", skiprows=1, usecols=(1, 2, 3))


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=lambda s: s.name)
def test_killed_confined_experiment_resumes_identically(tmp_path, sig):
    (tmp_path / "exp.toml").write_text(textwrap.dedent(THREE_RUNS))
    (tmp_path / "model.toml").write_text('[parameters]\nE = "0.5 MPa"\nk0 = "0.003 mm^4/(N s)"\n')
    t0 = time.perf_counter()
    subprocess.run(_cmd(tmp_path, "ref"), check=True, env=_env(), cwd=tmp_path, timeout=600)
    duration = time.perf_counter() - t0
    p = subprocess.Popen(_cmd(tmp_path, "cut"), env=_env(), cwd=tmp_path, stderr=subprocess.PIPE)
    ckpt = tmp_path / "cut" / "checkpoints"
    deadline = time.perf_counter() + 120
    while not (ckpt.is_dir() and any(ckpt.iterdir())) and time.perf_counter() < deadline:
        time.sleep(0.05)                                # the first checkpoint is written
    time.sleep(random.Random(sig.value).uniform(0.0, 0.4) * duration)
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    cut = tmp_path / "cut"
    visible = sorted(f.name for f in cut.iterdir() if not f.name.startswith(".")) if cut.is_dir() else []
    assert p.returncode != 0, "the run finished before the signal: the test proves nothing"
    assert visible in ([], ["checkpoints"]), visible      # no result file of an unfinished run
    if sig == signal.SIGINT:
        assert p.returncode == 130 and b"--resume" in err
    r = subprocess.run(_cmd(tmp_path, "cut", "--resume"), env=_env(), cwd=tmp_path, timeout=600,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    ref, got = _prediction(tmp_path / "ref" / "prediction.csv"), _prediction(tmp_path / "cut" / "prediction.csv")
    assert ref.shape == got.shape
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-15)
