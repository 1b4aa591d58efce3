"""The loading device: what the stepper (:func:`ngcart.fem.stepper.integrate`) may call on it.

A device owns the discretisation of one specimen under one loading fixture (a platen,
:class:`ngcart.fem.problem.BiphasicProblem`; a rigid cylinder,
:class:`ngcart.fem.indentation.IndentationProblem`).  :class:`Device` documents the whole
interface in one place and implements what the devices share; a subclass builds the spaces
and forms and provides the observables.

A subclass sets, in its constructor (after ``Device.__init__``):
  X, V, gf        the compound space, the displacement space, the solution GridFunction
  u_hist          (u_{n-1}, u_{n-2}) GridFunctions of V (the BDF history)
  fc              the :class:`ngcart.fem.forms.FormContext` of the volume terms
  theta, c1, c2, dt  the step Parameters (fc's), set by the stepper before every attempt
  load            Parameter: the device's force of the computational domain (force control)
  a               the residual form (BilinearForm) Newton solves
  blocks          name -> slice of the dof vector (u, p, l, d), for Newton's block scales
  delta_dof       the dof of the device's displacement (platen position, indenter depth)
and provides the properties ``force``, ``fluid_force``, ``loaded_area``, the method
``force_gradient()`` and, for the free-swelling pre-step, ``swelling_program(t_end)`` and
``swelling_position()`` (:mod:`ngcart.fem.swelling`).

Hooks with defaults here, overridden where a device needs them:
  initial_guess(t, x, tn, xpred)  Newton's start for the step from the accepted state x at t
                         to tn (default: xpred, the stepper's extrapolation in time, of
                         order ``start_order``: an attribute, None for the predictor's order)
  prepare(t)             before every step attempt at time t (a moving indenter moves)
  max_step(t)            the device's own step limit from t (default: none)
  time_error_weights(t)  weights (observable, pore pressure) of the local-error estimate
  failure_hint()         a sentence on why a step failed for good (default: pore closure)
  make_newton(tol)       the nonlinear solver (default: :class:`ngcart.fem.newton.Newton`)
  newton_options(rtol, cuts_grid)  keywords of that solver's solve in a run at time tolerance rtol
                         (default: none)
  configure_run(run)     per-run set-up before a run (its conditions, the pre-step)
  state_dict()/load_state(state)  what evolves during a run (checkpoints)
  invalidate_jacobian()  forget a lagged tangent (at checkpoints: resumed runs repeat the path)
  supports_null_replay   whether the stepper may replay recorded states with the tangent of
                         :meth:`newton` factorised there (:class:`ngcart.fem.tangent.StoredReplay`)
"""
from __future__ import annotations

import math

import ngsolve as ngs
import numpy as np

from ngcart.fem.diagnostics import CompactionWatch, failure_hint
from ngcart.fem.newton import Newton
from ngcart.fem.swelling import SwellingDevice

#: weight of the pore-pressure field in the stepper's error estimate relative to the observable
P_WEIGHT = 0.1


def solution_state(problem) -> dict:
    """The evolving vectors of a device (for checkpoints): the solution, the previous two
    displacements and the effects' internal variables (FormContext.fields)."""
    return {"x": problem.gf.vec.FV().NumPy().copy(),
            "u_hist": [g.vec.FV().NumPy().copy() for g in problem.u_hist],
            "fields": [g.vec.FV().NumPy().copy() for g in problem.fc.fields], "ndof": problem.ndof}


def load_solution_state(problem, state: dict) -> None:
    """Restore :func:`solution_state`; a checkpoint of another mesh raises ValueError."""
    if int(state["ndof"]) != problem.ndof:
        raise ValueError(f"the checkpoint has {state['ndof']} dofs, the problem {problem.ndof}")
    problem.gf.vec.FV().NumPy()[:] = state["x"]
    for g, v in zip(problem.u_hist, state["u_hist"]):
        g.vec.FV().NumPy()[:] = v
    for g, v in zip(problem.fc.fields, state["fields"]):
        g.vec.FV().NumPy()[:] = v


class Device(SwellingDevice):
    """Base class of the loading devices (see the module docstring for the interface).

    mesh, model: the specimen's mesh and :class:`ngcart.physics.model.Biphasic`; order k:
    Taylor-Hood P(k+1)-P(k); thickness: defines the normalised depth; force_factor: converts
    the device's force of the computational domain to the specimen's (symmetry halves,
    column-to-specimen area); solver: the sparse direct solver (None: Newton's default);
    conditions / pre_swell: the test's experiment conditions and the free-swelling pre-step.
    """

    #: the stepper may replay recorded states with this device's tangents
    supports_null_replay = True

    def __init__(self, mesh, model, *, order: int, axisymmetric: bool, thickness: float,
                 force_factor: float = 1.0, solver: str | None = None,
                 conditions: dict | None = None, pre_swell: bool = False):
        if order < 1:
            raise ValueError("order k must be >= 1 (Taylor-Hood P(k+1)-P(k))")
        self.mesh, self.model, self.order = mesh, model, order
        self.axisymmetric, self.thickness, self.force_factor = axisymmetric, thickness, force_factor
        self.solver = solver
        self._init_swelling(conditions, pre_swell)
        self._x0 = None                 # the state reset() restores (None: zero; the pre-step)
        self._delta0 = 0.0              # its device position: delta is counted from it
        self._newtons = {}              # Newton tolerance -> solver (kept between runs)
        self._watch = None              # the CompactionWatch (built on first use)

    # -- solvers the stepper keeps with the device ------------------------------------------
    def make_newton(self, tol: float):
        """A new nonlinear solver for this device (the stepper keeps it, :meth:`newton`)."""
        return Newton(self, tol=tol)

    def newton_options(self, rtol: float, *, cuts_grid: bool = False) -> dict:
        """Keywords of :meth:`newton`'s solve in a run at the time tolerance ``rtol``;
        ``cuts_grid``: a replay of a time grid, which cuts a step whose solve fails."""
        return {}

    def newton(self, tol: float):
        """The device's solver for tolerance ``tol``, kept between runs so that its
        factorisation cache (keyed by step coefficients and parameter values) serves every run
        and every fit evaluation."""
        if tol not in self._newtons:
            self._newtons[tol] = self.make_newton(tol)
        return self._newtons[tol]

    def compaction_watch(self):
        """The device's :class:`ngcart.fem.diagnostics.CompactionWatch` (built once: it compiles
        J and maps the quadrature points)."""
        if self._watch is None:
            self._watch = CompactionWatch(self)
        return self._watch

    # -- stepping hooks ---------------------------------------------------------------------
    #: order of the extrapolation in time Newton starts from (at most the predictor's; None:
    #: the predictor itself, which the error estimate uses whatever this is)
    start_order: int | None = None

    def initial_guess(self, t: float, x, tn: float, xpred):
        """Newton's start for the step from the accepted state ``x`` at ``t`` to ``tn``;
        ``xpred``: the stepper's extrapolation of the accepted states to tn, of order
        :attr:`start_order` (the error estimate's predictor is not changed by either).
        Default: ``xpred``."""
        return xpred

    def prepare(self, t: float):
        """Called before every step attempt at time t (moving devices update themselves here)."""

    def max_step(self, t: float) -> float:
        """The device's own limit on the step from t (s); none by default."""
        return math.inf

    def time_error_weights(self, t: float) -> tuple[float, float]:
        """Weights (observable, pore-pressure field) of the stepper's local-error estimate for
        the step ending at t."""
        return 1.0, P_WEIGHT

    def failure_hint(self) -> str:
        """Appended to the error when a step fails for good: pore closure, or ""."""
        return failure_hint(self)

    def invalidate_jacobian(self):
        """Forget any lagged tangent (nothing to forget by default)."""

    def configure_run(self, run):
        """Per-run set-up (called by the drivers before integrating a run): the experiment
        conditions of the test, overridden by the run's own (``Run.conditions``)."""
        self.configure_conditions(run)

    # -- degrees of freedom -----------------------------------------------------------------
    def free_dofs(self, force_control: bool):
        """The free dofs of a run: the device's displacement is free under force control."""
        free = ngs.BitArray(self.X.FreeDofs())
        free[self.delta_dof] = force_control
        return free

    def set_delta(self, value: float):
        """Prescribe the device's displacement (mm, counted from its start position)."""
        self.gf.vec[self.delta_dof] = value + self._delta0

    def set_initial_state(self, x, delta: float = 0.0):
        """The state :meth:`reset` restores (a copy of the solution vector; None: the zero
        state) and the device position there, from which :attr:`delta` and the prescribed
        displacement are counted (the free-swelling pre-step)."""
        self._x0 = None if x is None else np.array(x, dtype=float)
        self._delta0 = float(delta) if x is not None else 0.0
        self._swell_key = None if x is None else self._swell_key

    # -- state ------------------------------------------------------------------------------
    def accept(self):
        """After an accepted step: check the state (the effects' state checks), update internal
        variables, then u_{n-2} <- u_{n-1} <- u_n."""
        self.fc.check_state()
        for fn in self.fc.accept_callbacks:
            fn()
        u1, u2 = self.u_hist
        u2.vec.data = u1.vec
        u1.vec.data = self.gf.components[0].vec

    def reset(self):
        """Back to the state at t = 0: undeformed and unloaded, or the swollen state of the
        pre-step (:meth:`set_initial_state`; internal variables restart from zero there)."""
        if self._x0 is None:
            self.gf.vec[:] = 0.0
        else:
            self.gf.vec.FV().NumPy()[:] = self._x0
            self._restore_position()
        for g in self.u_hist:
            g.vec.data = self.gf.components[0].vec
        self._reset_device()
        for fn in self.fc.reset_callbacks:
            fn()

    def _restore_position(self):
        """After :meth:`reset` restored the pre-step's state: the device's start position (the
        platen's is in that state already)."""

    def _reset_device(self):
        """The device's own part of :meth:`reset` (before the effects' internal variables)."""

    def state_dict(self) -> dict:
        """Everything that evolves during a run (for checkpoints)."""
        return solution_state(self)

    def load_state(self, state: dict):
        """Restore :meth:`state_dict`."""
        load_solution_state(self, state)

    # -- observables ------------------------------------------------------------------------
    @property
    def delta(self) -> float:
        """The device's displacement, positive in compression (mm)."""
        return self.gf.vec[self.delta_dof] - self._delta0

    @property
    def force(self) -> float:
        """The device's force on the specimen, positive in compression (N, or N/mm)."""
        raise NotImplementedError

    @property
    def fluid_force(self) -> float:
        """Pore-pressure share of :attr:`force` (same units)."""
        raise NotImplementedError

    @property
    def loaded_area(self) -> float:
        """Area (or length per mm depth) over which the device loads the specimen (the
        stepper's force and pressure scales)."""
        raise NotImplementedError

    def force_gradient(self) -> np.ndarray:
        """d(force)/d(state) at the current solution (tangent-linear force sensitivities)."""
        raise NotImplementedError

    @property
    def displacement(self):
        return self.gf.components[0]

    @property
    def pressure(self):
        return self.gf.components[1]

    @property
    def ndof(self) -> int:
        return self.X.ndof

    @property
    def integrands(self) -> str:
        """How the integrands are evaluated: machine code or interpreted (IntegrandCompiler)."""
        return self._compiled.describe()
