"""Adaptive implicit time integration: variable-step BDF2 with a predictor-corrector error estimate.

For the mass balance d/dt vol + Div Q = 0 the step from t_{n-1} to t_n = t_{n-1} + dt uses
  BDF1 (backward Euler):  vol_n - vol_{n-1}                               = -dt * Div Q_n
  BDF2, omega = dt/dt_prev: vol_n - c1 vol_{n-1} - c2 vol_{n-2} = -theta * Div Q_n,
        theta = dt (1+omega)/(1+2 omega), c1 = (1+omega)^2/(1+2 omega), c2 = -omega^2/(1+2 omega)
(Hairer & Wanner, variable-step BDF).  The local error is estimated from the distance between the
corrector and the polynomial extrapolation of the previous states (Milne's device), scaled as
  est = kappa_q * max(|obs - obs_pred| / (rtol * obs_scale), ||p - p_pred||_inf / (rtol * p_scale))
where obs is the platen force (displacement control) or the platen displacement (force control).
Steps land on every breakpoint of the load history (where its slope jumps); after one the order
restarts at 1.  Newton failures cut the step back by 4, at most ``max_cutbacks`` times.

The loading device ("problem") is a :class:`ngcart.fem.device.Device`: the interface the
stepper calls (free dofs, load, prepare/accept/reset, observables, its step limit, the weights
of the error estimate, its Newton solver, its failure hint) is documented there.  Every
accepted state is checked for pore closure (:class:`ngcart.fem.diagnostics.CompactionWatch`: a
warning, and the run's smallest J in the statistics).  What a step carries to the next
(time, step sizes, records, the states since the last breakpoint) is a :class:`StepperState`,
which is also what a checkpoint stores (:meth:`StepperState.to_dict`).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from ngcart.fem.newton import NewtonReport
from ngcart.io.errors import SolverError

try:                                            # what NGSolve's sparse solvers raise
    from netgen.libngpy._meshing import NgException
    LINEAR_SOLVER_ERRORS = (NgException, RuntimeError)
except ImportError:                             # pragma: no cover (other netgen builds)
    LINEAR_SOLVER_ERRORS = (RuntimeError,)

KAPPA = {1: 0.5, 2: 0.25}
#: first step after t = 0 or after a breakpoint, as a fraction of the shorter of the segment that
#: starts there and the last step before it: the response to a jump of the loading rate has a
#: sqrt(t) layer at drained surfaces, and the first (unestimated) backward-Euler step's error
#: grows like sqrt(dt) (measured: 4e-4 s after a 2 s ramp gives 1.6e-3 of the peak, 3e-7 s 4e-5)
RESTART_FRACTION = 1e-5
#: Newton tolerance: every block's max-norm correction below it times the block's scale
NEWTON_TOL = 1e-9
#: smallest step tried, relative to the run's end time: a step that fails below it is hopeless
#: (measured: a sliding run past pore closure cut its step to 1e-18 s in rounds of 8 cut-backs
#: separated by accepted slivers before it gave up)
MIN_STEP_FRACTION = 1e-12


@dataclass
class Trajectory:
    """Observables at the accepted time steps, with solver statistics."""

    time: np.ndarray
    delta: np.ndarray            # platen displacement, positive in compression (mm)
    force: np.ndarray            # platen force, positive in compression (N or N/mm)
    fluid_force: np.ndarray      # pore-pressure part of the platen force
    newton_iterations: np.ndarray
    stats: dict = field(default_factory=dict)
    #: per accepted step the contact active set it settled on (ngcart.fem.contact.SettledSet;
    #: devices with an active-set solver), else None: what a replay of ``time`` starts from
    settled: list | None = None


def _extrapolate(ts, xs, t):
    """Lagrange extrapolation of the states xs (list of arrays) at times ts to time t."""
    out = np.zeros_like(xs[-1])
    for i, (ti, xi) in enumerate(zip(ts, xs)):
        w = 1.0
        for j, tj in enumerate(ts):
            if j != i:
                w *= (t - tj) / (ti - tj)
        out += w * xi
    return out


@dataclass
class StepperState:
    """What the integration carries from one accepted step to the next.

    t, dt: the time reached and the next step to try (s); dt_prev: the last accepted step (None
    before the first); steps, rejected, cutbacks: counts so far; time, delta, force,
    fluid_force, iterations: the records of the accepted steps (with t = 0); seg_ts, seg_xs,
    seg_obs: the last (at most 4) accepted times, state vectors and observables since the last
    breakpoint (the predictor's and the error estimate's history); device: the device's
    ``state_dict()`` and min_J: (smallest J, its time) of the pore-closure watch, both filled
    in by a snapshot (:func:`integrate`'s ``checkpoint`` callback).
    """

    t: float
    dt: float
    dt_prev: float | None = None
    steps: int = 0
    rejected: int = 0
    cutbacks: int = 0
    time: list = field(default_factory=lambda: [0.0])
    delta: list = field(default_factory=lambda: [0.0])
    force: list = field(default_factory=lambda: [0.0])
    fluid_force: list = field(default_factory=lambda: [0.0])
    iterations: list = field(default_factory=lambda: [0])
    seg_ts: list = field(default_factory=lambda: [0.0])
    seg_xs: list = field(default_factory=list)
    seg_obs: list = field(default_factory=lambda: [0.0])
    device: dict | None = None
    min_J: tuple = (1.0, 0.0)

    def accepted(self, t: float, h: float, x, obs: float, problem, iterations: int):
        """Record the accepted step of size h that reached t (state x, observable obs)."""
        self.time.append(t)
        self.delta.append(problem.delta)
        self.force.append(problem.force)
        self.fluid_force.append(problem.fluid_force)
        self.iterations.append(iterations)
        self.seg_ts.append(t)
        self.seg_xs.append(x.copy())
        self.seg_obs.append(obs)
        if len(self.seg_ts) > 4:
            del self.seg_ts[0], self.seg_xs[0], self.seg_obs[0]
        self.dt_prev = h

    def restart(self, t: float, x, obs: float):
        """At a breakpoint: the history starts again (order 1) from the state there."""
        self.seg_ts, self.seg_xs, self.seg_obs = [t], [x.copy()], [obs]

    def snapshot(self, problem, watch) -> StepperState:
        """A copy with the device's state and the watch's smallest J (for a checkpoint)."""
        out = StepperState.from_dict(self.to_dict())
        out.device, out.min_J = problem.state_dict(), (watch.minimum, watch.time)
        return out

    def to_dict(self) -> dict:
        """The checkpoint format: floats, lists and arrays (copies)."""
        return {"t": self.t, "dt": self.dt, "dt_prev": self.dt_prev, "steps": self.steps,
                "rejected": self.rejected, "cutbacks": self.cutbacks,
                "records": [list(r) for r in (self.time, self.delta, self.force,
                                              self.fluid_force, self.iterations)],
                "seg_ts": list(self.seg_ts), "seg_obs": list(self.seg_obs),
                "seg_xs": [v.copy() for v in self.seg_xs], "device": self.device,
                "min_J": self.min_J}

    @classmethod
    def from_dict(cls, d: dict) -> StepperState:
        """The state of :meth:`to_dict` (a checkpoint's, including those written before this
        class existed: the format is the same)."""
        rec = [list(r) for r in d["records"]]
        return cls(t=d["t"], dt=d["dt"], dt_prev=d["dt_prev"], steps=d["steps"],
                   rejected=d["rejected"], cutbacks=d["cutbacks"], time=rec[0], delta=rec[1],
                   force=rec[2], fluid_force=rec[3], iterations=rec[4],
                   seg_ts=list(d["seg_ts"]), seg_obs=list(d["seg_obs"]),
                   seg_xs=[np.array(v, dtype=float) for v in d["seg_xs"]],
                   device=d.get("device"), min_J=tuple(d.get("min_J", (1.0, 0.0))))


def _bdf(q: int, h: float, dt_prev: float | None) -> tuple[float, float, float]:
    """(theta, c1, c2) of the variable-step BDF of order q for the step h after dt_prev."""
    if q == 1:
        return h, 1.0, 0.0
    om = h / dt_prev
    return h * (1 + om) / (1 + 2 * om), (1 + om) ** 2 / (1 + 2 * om), -om ** 2 / (1 + 2 * om)


def integrate(problem, history, *, control: str = "displacement", rtol: float = 1e-4,
              order: int = 2, dt0: float | None = None, dt_max: float | None = None,
              newton_tol: float = NEWTON_TOL, max_cutbacks: int = 8, scales: dict | None = None,
              progress=None, on_step=None, times=None, tangent=None, checkpoint=None,
              resume=None, record=None, replay=None, settled=None, grid_cutbacks: int = 0) -> Trajectory:
    """Integrate ``problem`` over ``history`` (a :class:`ngcart.experiment.protocol.LoadHistory`).

    control: "displacement" (history gives delta(t), mm) or "force" (history gives F(t) of the
    specimen, N or N/mm).  rtol: relative local-error target of the observables per step.
    progress(t, t_end, steps) and on_step(problem, t) are optional callbacks.
    times: replay this time grid (e.g. the grid of an earlier adaptive run) without error
    control, so that runs with perturbed parameters differ only by the parameters (finite-
    difference sensitivities); it must contain the history's breakpoints.
    tangent: a :class:`ngcart.fem.tangent.TangentLinear` that advances the parameter
    sensitivities after every accepted step (before the history shifts).
    checkpoint(t, steps, get_state): called after every accepted step; ``get_state()`` returns
    the integrator's state (a :class:`StepperState` snapshot, with the device's own state from
    ``problem.state_dict()``) for the caller to store when it chooses.  resume: such a state
    (or its :meth:`StepperState.to_dict`); the integration continues from it as if it had not
    stopped.
    record: a list that gets (state vector, residual vector at it, the contact active set it
    settled on or None) of every accepted step.
    replay: such a list, with ``times`` its grid and a ``tangent``: no Newton iteration, every
    step takes the recorded state (frozen with its recorded active set) and what the tangent
    factorises there (:class:`ngcart.fem.tangent.ParameterTerms`, ``StoredReplay``).
    settled: with ``times``, the :attr:`Trajectory.settled` of the run that made the grid: each
    step's contact active set starts from (and is accepted at the violation of) that run's.
    grid_cutbacks: with ``times``, a grid step whose Newton solve fails is cut back by 4 up to this
    many times and the rest of it taken in further steps (the grid's points are all kept); 0: it
    raises.  Only where the sensitivities come from the same run (a tangent-linear replay): a
    difference quotient between runs with and without such substeps would difference their time
    errors.
    """
    if control not in ("displacement", "force"):
        raise ValueError(f"control must be 'displacement' or 'force', not {control!r}")
    if order not in (1, 2):
        raise ValueError("order must be 1 (backward Euler) or 2 (BDF2)")
    force_control = control == "force"
    free = problem.free_dofs(force_control)
    newton = problem.newton(newton_tol)
    watch = problem.compaction_watch()
    fact0, timers0 = newton.total_factorisations, newton.timers.as_dict()
    scales = scales or default_scales(problem, history, control)
    x = problem.gf.vec.FV().NumPy()
    if resume is None:
        problem.reset()
        watch.reset()
    if tangent is not None:
        tangent.reset()
    pblk = problem.blocks["p"]
    t_end = float(history.t_end)
    bps = [b for b in np.asarray(history.breakpoints, float) if b > 0]
    seg0 = bps[0] if bps else t_end
    st = StepperState(t=0.0, dt=dt0 or min(seg0, t_end) * RESTART_FRACTION, seg_xs=[x.copy()])
    dt_max = dt_max or t_end / 4
    obs_scale, p_scale = scales["obs"], scales["p"]
    grid = None if times is None else np.asarray(times, float)
    if grid is not None:
        _check_grid(grid, bps)
        t_end = float(grid[-1])
    if replay is not None and (grid is None or tangent is None or len(replay) != len(grid) - 1):
        raise ValueError("replay needs its time grid (times) and a tangent, one state per step")
    if settled is not None and (grid is None or len(settled) != len(grid) - 1):
        raise ValueError("settled active sets need their time grid (times), one per step")
    if grid_cutbacks and (grid is None or replay is not None or record is not None):
        raise ValueError("grid_cutbacks need a replayed time grid (times) without record or replay")
    rec_res = problem.gf.vec.CreateVector() if record is not None else None
    gi = 0                      # on a grid: the index of the grid point at or before t
    sets = []                   # the active set each accepted step settled on
    if resume is not None:
        if grid is not None or tangent is not None:
            raise ValueError("resume works with adaptive steps and without sensitivities")
        st = StepperState.from_dict(resume.to_dict() if isinstance(resume, StepperState)
                                    else resume)
        problem.load_state(st.device)
        watch.reset()
        watch.minimum, watch.time = st.min_J

    def state():
        return st.snapshot(problem, watch)
    # with sensitivities, the step's tangent must be one factorised in the step (Newton.solve)
    newton_kw = dict(problem.newton_options(rtol, cuts_grid=grid is not None and grid_cutbacks > 0),
                     **({"sensitivities": True} if tangent is not None else {}))
    wall0 = time.perf_counter()
    last_reject = None          # (t, h, est) of the last rejected attempt from the current t
    while st.t < t_end * (1 - 1e-12):
        t = st.t
        nb = next(b for b in bps if b > t * (1 + 1e-12) + 1e-15)
        if grid is None:
            h = min(st.dt, dt_max, nb - t)
            h = min(h, problem.max_step(t))     # the device's own step limit (sliding contact)
            if h < nb - t < 1.5 * h:                # avoid a sliver step before the breakpoint
                h = (nb - t) / 2
        else:
            h = grid[gi + 1] - t
        q = 1 if len(st.seg_ts) < 3 else order
        inverse = None                  # the replayed step's tangent
        for cut in range(max_cutbacks + 1 if grid is None else grid_cutbacks + 1):
            tn = t + h
            theta, c1, c2 = _bdf(q, h, st.dt_prev)
            problem.theta.Set(theta)
            problem.dt.Set(h)
            problem.c1.Set(c1)
            problem.c2.Set(c2)
            # predictor: extrapolate the last q+1 states (initial guess and error estimate)
            npred = min(len(st.seg_ts), q + 1)
            xpred = _extrapolate(st.seg_ts[-npred:], st.seg_xs[-npred:], tn) if npred > 1 \
                else st.seg_xs[-1]
            # Newton's start: the device's, from an extrapolation of order start_order (the
            # indenter: linear; a sliding indenter carries the last state along)
            k = problem.start_order
            xstart = xpred
            if k is not None and npred > k + 1:
                xstart = _extrapolate(st.seg_ts[-k - 1:], st.seg_xs[-k - 1:], tn) if k > 0 \
                    else st.seg_xs[-1]
            x[:] = problem.initial_guess(t, st.seg_xs[-1], tn, xstart)
            load = float(history(tn))
            problem.prepare(tn)
            if force_control:
                problem.load.Set(load / problem.force_factor)
            else:
                problem.set_delta(load)
            key = (round(theta, 14), round(h, 14), force_control, tuple(problem.model.values.values()))
            if replay is not None:
                x[:] = replay[st.steps][0]
                if replay[st.steps][2] is not None and not problem.seed_active_set(replay[st.steps][2]):
                    raise SolverError(f"the recorded contact active set of the step to t = {tn:.6g} s "
                                      "does not freeze here: the replay needs the recording's mesh")
                inverse = tangent.factorisation(newton, free, key)
                rep = NewtonReport(converged=True)
                break
            kw = newton_kw
            if settled is not None and settled[gi] is not None:
                kw = dict(newton_kw, start_set=settled[gi])
            try:
                rep = newton.solve(free, scales=scales["blocks"], key=key, **kw)
            except LINEAR_SOLVER_ERRORS as e:   # e.g. a singular matrix in the factorisation
                rep = NewtonReport(converged=False, reason=f"the linear solver failed: {e}")
            if rep.converged:
                break
            st.cutbacks += 1
            h_tried, h = h, h / 4
            if grid is None and h < MIN_STEP_FRACTION * t_end:
                break
        if not rep.converged:
            x[:] = st.seg_xs[-1]            # the last accepted state (device hints read it)
            raise SolverError(
                f"Newton did not converge at t = {t:.6g} s even with step {h_tried:.3g} s "
                f"({rep.reason}){problem.failure_hint()}; check the parameters "
                f"(e.g. very large M or tiny permeability) or refine the mesh", time=t, dt=h)
        obs = problem.delta if force_control else problem.force
        est = 0.0
        if npred == q + 1:
            pred_obs = _extrapolate(st.seg_ts[-npred:], st.seg_obs[-npred:], tn)
            o_sc = max(obs_scale, max(abs(o) for o in st.seg_obs + [obs]))
            p_now = np.max(np.abs(x[pblk]), initial=0.0)
            p_sc = max(p_scale, p_now)
            w_obs, w_p = problem.time_error_weights(tn)
            est = KAPPA[q] * max(w_obs * abs(obs - pred_obs) / (rtol * o_sc), w_p *
                                 np.max(np.abs(x[pblk] - xpred[pblk]), initial=0.0) / (rtol * p_sc))
        if est > 1.0 and grid is None:
            st.rejected += 1
            x[:] = st.seg_xs[-1]
            st.dt = h * max(0.2, 0.9 * est ** (-1.0 / _reject_order(q, h, est, t, last_reject)))
            last_reject = (t, h, est)
            continue
        last_reject = None
        # accept
        st.t = t = tn
        st.steps += 1
        if record is not None:
            # the residual at the accepted state itself (Newton's last one may precede its
            # last correction) and the active set it holds with
            problem.a.Apply(problem.gf.vec, rec_res)
            record.append((x.copy(), rec_res.FV().NumPy().copy(), rep.settled))
        sets.append(rep.settled)
        if tangent is not None:
            tangent.step(inverse if replay is not None else newton.last_inverse, free)
        problem.accept()
        watch(t)
        st.accepted(t, h, x, obs, problem, rep.iterations)
        if on_step is not None:
            on_step(problem, t)
        if progress is not None:
            progress(t, t_end, st.steps)
        if grid is not None and tn >= grid[gi + 1] - 1e-12 * max(1.0, abs(grid[gi + 1])):
            gi += 1
            st.t = t = grid[gi]
        if abs(t - nb) <= 1e-12 * max(1.0, nb):
            st.t = t = nb
            st.restart(t, x, obs)
            following = [b for b in bps if b > t * (1 + 1e-12)]
            st.dt = min(h, (following[0] - t) if following else t_end) * RESTART_FRACTION
        else:
            # step-size update on a ladder of factors 2 (lets linear problems reuse factorisations)
            fac = 0.9 * est ** (-1.0 / (q + 1)) if est > 0 else 10.0
            if npred < q + 1:            # first step after a restart: no estimate yet
                fac = 1.0
            st.dt = h * (4.0 if fac >= 4.0 else 2.0 if fac >= 2.0 else 1.0 if fac >= 1.0
                         else max(0.25, fac))
        if checkpoint is not None:
            checkpoint(t, st.steps, state)
    wall = time.perf_counter() - wall0
    timers = {k: round(v - timers0[k], 4) for k, v in newton.timers.as_dict().items()}
    stats = dict(steps=st.steps, rejected=st.rejected, cutbacks=st.cutbacks,
                 newton_iterations=int(np.sum(st.iterations)),
                 factorisations=newton.total_factorisations - fact0,
                 dofs=problem.ndof, wall_time=round(wall, 4), timers=timers,
                 min_J=watch.minimum, min_J_time=watch.time)
    complete = len(sets) == st.steps and any(v is not None for v in sets)
    return Trajectory(np.array(st.time), np.array(st.delta), np.array(st.force),
                      np.array(st.fluid_force), np.array(st.iterations), stats,
                      settled=sets if complete else None)


def _reject_order(q: int, h: float, est: float, t: float, last) -> float:
    """The order p of the error in the step size that the step after a rejection assumes
    (h_new = 0.9 h est^(-1/p)): q + 1 (the local error of BDF-q) at a first rejection; at a
    repeated one from the same t, the order the two estimates show, log(est'/est)/log(h'/h),
    within [1, q + 1] (a kink of the response inside the step, e.g. the contact edge crossing
    a node or a fibre family switching, makes the error fall like h rather than h^(q+1), and
    the classical rule then rejects the step again and again)."""
    if last is None or last[0] != t or not last[1] > h:
        return q + 1
    h1, e1 = last[1], last[2]
    if not e1 > est:
        return 1.0
    return min(q + 1.0, max(1.0, math.log(e1 / est) / math.log(h1 / h)))


def _check_grid(grid, bps):
    if grid[0] != 0.0 or np.any(np.diff(grid) <= 0):
        raise ValueError("a replayed time grid must start at 0 and increase strictly")
    missing = [b for b in bps if np.min(np.abs(grid - b)) > 1e-12 * max(1.0, b)]
    if missing:
        raise ValueError(f"the replayed time grid misses the load breakpoints {missing}")


def default_scales(problem, history, control: str) -> dict:
    """Reference magnitudes for Newton's increment test and the error estimate.

    displacement control: u_ref = peak platen displacement; force control: u_ref from the
    drained response  F / (E * A) * thickness.  p_ref = E * u_ref / thickness.  A is the
    problem's ``loaded_area`` (platen area of the specimen; an estimated contact area for
    an indenter).
    """
    E = problem.model.values["E"]
    h = problem.thickness
    peak = float(np.max(np.abs(history.values))) or 1.0
    area = problem.loaded_area
    if control == "displacement":
        u_ref = peak
        p_ref = E * u_ref / h
        obs = p_ref * area
    else:
        p_ref = peak / area
        u_ref = p_ref / E * h
        obs = u_ref
    return {"obs": obs, "p": p_ref,
            "blocks": {"u": u_ref, "p": p_ref, "l": p_ref, "d": u_ref}}
