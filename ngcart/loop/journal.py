"""Checkpoints of the measurement loop (fit, diagnose, improve, batch): a journal of forward solves.

Every forward solve of a loop command is a pure function of the run (its load history, data
and indenter path), the model structure (kinematics, effects, options), the mesh and
tolerances, the parameter values, the time grid it replays (or "adapt") and the parameters
whose sensitivities it propagates.  :class:`SolveJournal` stores each solve's result under the
SHA-256 of exactly these inputs, in ``DIR/checkpoints/solves/<key>.solve`` (atomic writes).
The same command started again with ``--resume`` repeats its deterministic sequence of solves;
every solve the interrupted command finished is read back bit for bit instead of computed, so
the optimiser takes the same steps and the result is identical.  A changed input changes the
keys: nothing stale can be replayed.  A damaged file is named (ngcart.fem.longrun._load).
When the command has written its results the journal is deleted.
"""
from __future__ import annotations

import hashlib
import pickle
import shutil
from pathlib import Path

import numpy as np

from ngcart.io.results import write_atomic

SUFFIX = ".solve"


def _array(h, a) -> None:
    if a is None:
        h.update(b"none")
    else:
        a = np.ascontiguousarray(np.asarray(a, float))
        h.update(repr(a.shape).encode() + a.tobytes())


def run_digest(run) -> str:
    """SHA-256 of what a run's solve depends on: drive history, data, indenter path, conditions."""
    h = hashlib.sha256()
    _array(h, run.history.times)
    _array(h, run.history.values)
    d = run.data
    for a in ((d.time, d.displacement, d.force, d.block_times) if d is not None else (None,)):
        _array(h, a)
    slide = getattr(run, "slide", None)
    if slide is not None:
        _array(h, slide.times)
        _array(h, slide.positions)
    h.update(repr(sorted((k, float(v).hex()) for k, v in run.conditions.items())).encode())
    return h.hexdigest()


class SolveJournal:
    """``SolveJournal(folder, resume=...)``: ``get(key)``/``put(key, value)`` of forward solves.

    resume False: an earlier journal in ``folder`` is removed (the command starts afresh)."""

    def __init__(self, folder, *, resume: bool):
        self.folder = Path(folder)
        self.hits = self.stored = 0
        if not resume and self.folder.is_dir():
            shutil.rmtree(self.folder)
        self.found = sum(1 for _ in self.folder.glob(f"*{SUFFIX}")) if self.folder.is_dir() else 0
        self.folder.mkdir(parents=True, exist_ok=True)

    @staticmethod
    def key(setup: str, run, values: dict, grid, names) -> str:
        """The key of one solve: ``setup`` (structure, mesh, tolerances as text), the run, the
        parameter values (exact, as hex floats), the replayed grid (None: adapt) and ``names``."""
        h = hashlib.sha256(setup.encode())
        h.update(run_digest(run).encode())
        h.update(repr(sorted((k, float(v).hex()) for k, v in values.items())).encode())
        _array(h, grid)
        h.update(repr(None if names is None else tuple(names)).encode())
        return h.hexdigest()

    def _path(self, key: str) -> Path:
        return self.folder / f"{key}{SUFFIX}"

    def get(self, key: str):
        """The stored result of solve ``key``, or None."""
        path = self._path(key)
        if not path.is_file():
            return None
        from ngcart.fem.longrun import _load
        blob = _load(path)
        if blob.get("key") != key or "value" not in blob:
            from ngcart.io.errors import CheckpointError
            raise CheckpointError("the file is not the solve its name says (damaged or copied)",
                                  file=str(path), where="--resume",
                                  fix="delete it (that solve is computed again) or run without "
                                      "--resume")
        self.hits += 1
        return blob["value"]

    def put(self, key: str, value) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        write_atomic(self._path(key), pickle.dumps({"key": key, "value": value},
                                                   protocol=pickle.HIGHEST_PROTOCOL))
        self.stored += 1

    def finish(self) -> None:
        """Delete the journal (and its parent checkpoints/ folder if that is then empty)."""
        if self.folder.is_dir():
            shutil.rmtree(self.folder)
        parent = self.folder.parent
        if parent.name == "checkpoints" and parent.is_dir() and not any(parent.iterdir()):
            parent.rmdir()
