"""Errors that reach the user: one clear sentence naming the file, the place and the fix."""
from __future__ import annotations


class NgcartError(Exception):
    """Base class of every error ngcart raises on purpose (the CLI prints these without traceback)."""


class InputError(NgcartError):
    """Bad user input: wrong units, missing column, NaN, unsorted time, impossible geometry...

    ``str(err)`` reads ``"<file>: <where>: <problem>. Fix: <fix>"`` (parts omitted when unknown).
    """

    def __init__(self, problem: str, *, file: str | None = None, where: str | None = None,
                 fix: str | None = None):
        self.problem, self.file, self.where, self.fix = problem, file, where, fix
        parts = [str(p) for p in (file, where) if p]
        msg = ": ".join(parts + [problem.rstrip(".")])
        if fix:
            msg += f". Fix: {fix.rstrip('.')}."
        super().__init__(msg)


class CheckpointError(InputError):
    """A file of ``--resume`` is damaged or not the one its name says: the user's to fix, never
    a solver failure of the run that reads it (a fit must not step around it)."""


class SolverError(NgcartError):
    """The nonlinear solver failed (no convergence even after step cut-back)."""

    #: the fix printed when the raiser gives none
    FIX = ("check the load and the parameters (a smaller load or a stiffer model), or smaller "
           "time steps (--accuracy 0.1% or --rtol)")

    def __init__(self, message: str, *, time: float | None = None, dt: float | None = None,
                 fix: str | None = None):
        self.time, self.dt, self.fix = time, dt, fix or self.FIX
        super().__init__(message)

    def line(self) -> str:
        """The one-line message with its fix (the CLI's error line)."""
        return f"{str(self).rstrip('.')}. Fix: {self.fix.rstrip('.')}."


class UnphysicalStateWarning(UserWarning):
    """A converged state that the model's physics rules out (e.g. a solid compacted below any
    solid volume fraction); the run goes on, the warning says where and what to change."""
