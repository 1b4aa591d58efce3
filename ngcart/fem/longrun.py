"""Long runs: progress (steps, simulated time, ETA), regular checkpoints, resume.

``run_long(problem, run, control, out=DIR)`` integrates one run like
:func:`ngcart.fem.simulate.simulate_run` and, every ``checkpoint_steps`` accepted steps, writes
``DIR/<run>.ckpt`` (atomically: temp file + rename) holding the integrator's state
(:meth:`ngcart.fem.stepper.StepperState.to_dict`, with the device's ``problem.state_dict()``)
and the recorder's rows.  ``resume=True`` continues from that
file; the result is the same as an uninterrupted run (checkpoints are taken at fixed step
counts, and at each one the device forgets its lagged Jacobian, so both runs take the same
Newton path; tests/test_indentation.py checks it).  The checkpoint records what it belongs to
(run, load history, indenter path, model, mesh size, tolerances) and a mismatch is an error.
"""
from __future__ import annotations

import hashlib
import pickle
import sys
import time
from pathlib import Path

import numpy as np

from ngcart.fem.stepper import StepperState, integrate
from ngcart.io.errors import CheckpointError
from ngcart.io.names import slug
from ngcart.io.results import write_atomic

CHECKPOINT_STEPS = 50


def checkpoint_path(out, run) -> Path:
    """The in-progress checkpoint of ``run`` in folder ``out``."""
    return Path(out) / f"{slug(run.name)}.ckpt"


def finished_path(out, run) -> Path:
    """The stored result of a finished ``run`` (so that a resumed experiment skips it)."""
    return Path(out) / f"{slug(run.name)}.done"


def _fingerprint(problem, run, control, rtol, newton_tol) -> str:
    h = hashlib.sha256()
    for arr in (run.history.times, run.history.values):
        h.update(np.asarray(arr, float).tobytes())
    slide = getattr(run, "slide", None)
    if slide is not None:
        h.update(np.asarray(slide.times).tobytes() + np.asarray(slide.positions).tobytes())
    h.update(repr((control, rtol, newton_tol, problem.ndof, repr(problem.model))).encode())
    return h.hexdigest()


class Progress:
    """Simulated-time progress bar on stderr: t, steps, Newton iterations, elapsed < ETA."""

    def __init__(self, t_end: float, label: str, enabled: bool = True, t0: float = 0.0):
        self.bar = None
        if enabled:
            from tqdm import tqdm
            self.bar = tqdm(total=float(t_end), initial=float(t0), unit="s(sim)", desc=label,
                            leave=False, file=sys.stderr,
                            bar_format="{desc}: {percentage:3.0f}% |{bar}| t={n:.4g}/{total:.4g} s "
                                       "[{elapsed}<{remaining}] {postfix}")
        self.last = float(t0)

    def __call__(self, t, t_end, steps):
        """The stepper's progress callback."""
        if self.bar is None:
            return
        self.bar.update(t - self.last)
        self.last = t
        self.bar.set_postfix_str(f"steps={steps}", refresh=False)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _load(path: Path) -> dict:
    """A checkpoint or finished-run record; a damaged one (truncated, overwritten, not ngcart's)
    raises CheckpointError naming it."""
    try:
        blob = pickle.loads(path.read_bytes())
        if not isinstance(blob, dict):
            raise TypeError(f"a {type(blob).__name__}, not a record")
        return blob
    except Exception as e:          # unpickling raises almost anything on damaged bytes
        raise CheckpointError(f"the file is damaged and cannot be read ({type(e).__name__})",
                              file=str(path), where="--resume",
                              fix="delete it (that run restarts from its beginning; other "
                                  "finished runs are kept) or run without --resume") from None


def run_long(problem, run, control: str, *, out=None, rtol: float = 1e-3,
             newton_tol: float = 1e-9, resume: bool = False, dt0: float | None = None,
             checkpoint_steps: int | None = None, recorder=None, progress: bool = True,
             stop_after_steps: int | None = None):
    """Integrate ``run`` on ``problem`` with checkpoints in ``out`` (None: no checkpoints).

    resume: continue from ``out``'s checkpoint of this run if there is one (else start afresh),
    or return its stored result if the run had finished (the device's ``state_dict()`` /
    ``load_state()`` carry its part, :class:`ngcart.fem.device.Device`).

    dt0: the stepper's first step (s; None: its default; a resumed run continues with its own).
    checkpoint_steps: accepted steps between checkpoints (default: the module's CHECKPOINT_STEPS).
    recorder: an ``on_step(problem, t)`` callable with ``state()``/``restore()`` (e.g.
    :class:`ngcart.fem.outputs.IndentationRecorder`).  stop_after_steps: stop (raising
    KeyboardInterrupt) after that many accepted steps -- to test resuming.
    Returns the stepper's Trajectory.  With ``out``, a finished run's trajectory (and the
    recorder's state) is stored in ``DIR/<run>.done`` and its checkpoint removed; ``resume``
    then returns the stored result without integrating again."""
    if checkpoint_steps is None:
        checkpoint_steps = CHECKPOINT_STEPS
    problem.configure_run(run)
    fp = _fingerprint(problem, run, control, rtol, newton_tol)
    ckpt = checkpoint_path(out, run) if out is not None else None
    state = None
    done = finished_path(out, run) if out is not None else None
    if resume and done is not None and done.is_file():
        blob = _load(done)
        if blob.get("fingerprint") == fp:
            if recorder is not None and blob.get("recorder") is not None:
                recorder.restore(blob["recorder"])
            return blob["trajectory"]
    if resume and ckpt is not None and ckpt.is_file():
        blob = _load(ckpt)
        if blob.get("fingerprint") != fp:
            raise CheckpointError(f"the checkpoint {ckpt.name} belongs to a different set-up "
                                  "(run, load, indenter path, model, mesh or tolerances)",
                                  where="--resume",
                                  fix="resume with the same experiment, model and options, or "
                                      "start afresh without --resume")
        state = StepperState.from_dict(blob["stepper"])
        if recorder is not None and blob.get("recorder") is not None:
            recorder.restore(blob["recorder"])
    bar = Progress(run.history.t_end, run.name, progress, t0=state.t if state else 0.0)

    def on_step(prob, t):
        if recorder is not None:
            recorder(prob, t)

    def checkpoint(t, steps, get_state):
        if checkpoint_steps and steps % checkpoint_steps == 0:
            if ckpt is not None:
                blob = {"fingerprint": fp, "stepper": get_state().to_dict(), "time": time.time(),
                        "recorder": recorder.state() if recorder is not None else None}
                write_atomic(ckpt, pickle.dumps(blob, protocol=pickle.HIGHEST_PROTOCOL))
            problem.invalidate_jacobian()          # the same Newton path with or without files
        if stop_after_steps is not None and steps >= stop_after_steps:
            raise KeyboardInterrupt(f"stopped after {steps} steps (stop_after_steps)")

    try:
        traj = integrate(problem, run.history, control=control, rtol=rtol, newton_tol=newton_tol,
                         on_step=on_step, progress=bar, checkpoint=checkpoint, resume=state,
                         dt0=dt0)
    finally:
        bar.close()
    if done is not None:
        write_atomic(done, pickle.dumps({"fingerprint": fp, "trajectory": traj,
                                         "recorder": recorder.state() if recorder else None},
                                        protocol=pickle.HIGHEST_PROTOCOL))
    if ckpt is not None and ckpt.is_file():
        ckpt.unlink()
    return traj
