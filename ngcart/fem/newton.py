"""Newton's method with consistent tangent, factorisation reuse and backtracking line search.

The tangent is NGSolve's exact linearisation of the residual (``AssembleLinearization``), so
convergence is quadratic.  When the discrete problem is linear (small strain, linear effects)
the factorised matrix depends only on the step parameter theta and the set of free dofs: it is
cached and reused, so a step costs one residual evaluation and one back-substitution.

Nonlinear problems (``lagged``): the first iteration of a step whose cache key (step
coefficients, parameter values) equals the previous step's reuses that step's last factorised
tangent (a chord iteration), the next one factorises at the new iterate, and an iteration after
a contracting one reuses the tangent again; so a step usually costs one factorisation instead
of two, and the tangent the sensitivities take (``last_inverse``) is still one factorised at a
Newton iterate of the step.  Convergence stays tested on every correction (a chord contraction
rho = c_k / c_{k-1} predicts the next correction rho c_k).
"""
from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from ngcart.fem.umfpack import factorise


@dataclass
class NewtonReport:
    converged: bool
    iterations: int = 0
    residuals: list = field(default_factory=list)     # ||r_free||_2 before each update
    corrections: list = field(default_factory=list)   # scaled max-norm of each update
    factorisations: int = 0
    reason: str = ""
    #: the contact active set the solve settled on (ngcart.fem.contact.SettledSet), else None
    settled: object = None


@dataclass
class Timers:
    residual: float = 0.0
    assembly: float = 0.0
    factorisation: float = 0.0
    solve: float = 0.0

    def as_dict(self):
        return {k: round(v, 4) for k, v in self.__dict__.items()}


_SOLVER = None


#: below this many dofs UMFPACK beats PARDISO (its set-up overhead: 3x slower at 668 dofs)
PARDISO_MIN_DOFS = 4000


def default_solver(ndof: int | None = None) -> str:
    """The fastest reliable sparse direct solver of this NGSolve build for ``ndof`` unknowns:
    MKL PARDISO when the ``mkl`` wheel is installed and the problem is large (4.5x faster than
    UMFPACK at 17k dofs, measured), else UMFPACK.  (``sparsecholesky`` is not used: it returns
    NaN or wrong answers for these indefinite and non-symmetric matrices.)"""
    global _SOLVER
    if ndof is not None and ndof < PARDISO_MIN_DOFS:
        return "umfpack"
    if _SOLVER is None:
        import ngsolve as ngs
        try:
            mesh = ngs.Mesh(ngs.unit_square.GenerateMesh(maxh=0.5))
            fes = ngs.H1(mesh, order=1)
            u, v = fes.TnT()
            a = ngs.BilinearForm(u * v * ngs.dx + ngs.grad(u) * ngs.grad(v) * ngs.dx).Assemble()
            a.mat.Inverse(fes.FreeDofs(), inverse="pardiso")
            _SOLVER = "pardiso"
        except Exception:       # no MKL: NGSolve raises when PARDISO is requested
            _SOLVER = "umfpack"
    return _SOLVER


class Convergence:
    """The convergence test of the Newton solvers (:class:`Newton` and the contact active-set
    solver, :class:`ngcart.fem.active_set.ActiveSetNewton`) on the scaled max-norm corrections
    c_k (every block's max-norm correction over its scale, :meth:`Newton._corr`).

    accepts: a full (undamped) update below ``tol`` is converged; a chord update (tangent lagged
    from an earlier iterate) must be below a tenth of it, since its correction understates the
    error by 1/(1 - rho).  stagnated: the round-off floor -- the correction is below
    ``STAGNATION`` x min(tol, FLOOR_TOL) and no longer contracts (c_k > STALL c_{k-1}, with
    exact tangents): a loose tol does not loosen the floor (at tol 1e-5 it was 1e-2 of the scale)."""

    #: corrections that stop shrinking below this many x tol are at the round-off floor
    STAGNATION = 1e3
    #: ... of a tol no looser than this
    FLOOR_TOL = 1e-9
    #: ... when they shrink by less than this factor per iteration
    STALL = 0.3

    def __init__(self, tol: float):
        self.tol = tol

    def accepts(self, corr: float, alpha: float = 1.0, *, chord: bool = False) -> bool:
        return corr * alpha < (0.1 if chord else 1.0) * self.tol and alpha == 1.0

    def stagnated(self, corr: float, prev: float) -> bool:
        return corr < self.STAGNATION * min(self.tol, self.FLOOR_TOL) and corr > self.STALL * prev


class Newton:
    """Solve ``problem.a`` (residual form) for ``problem.gf`` on the given free dofs.

    tol: convergence when every block's max-norm correction is below ``tol`` times its scale
    (``scales``: block name -> reference magnitude, e.g. u: platen displacement, p: stress), or
    when quadratic convergence predicts the next correction 100x below it
    (``predict_convergence``; off for tests that inspect the full residual sequence).
    """

    def __init__(self, problem, *, tol: float = 1e-9, maxit: int = 20, solver: str | None = None,
                 cache_size: int | None = None, predict_convergence: bool = True,
                 lagged: bool = True, linear: bool | None = None):
        self.problem, self.tol, self.maxit = problem, tol, maxit
        self.convergence = Convergence(tol)
        self.predict_convergence = predict_convergence
        self.lagged = lagged
        self._lag = None                 # (key, free, factorised tangent) of the last fresh one
        self._last_inverse = None
        self.solver = solver or problem.solver or default_solver(problem.ndof)
        #: the tangent depends only on the step coefficients and the free dofs (cached by them);
        #: None: when the model is linear (a device whose tangent changes otherwise, e.g. with
        #: a contact set, passes False)
        self.linear = problem.model.linear if linear is None else bool(linear)
        self._cache: OrderedDict = OrderedDict()
        self.cache_size = cache_size     # None: by memory, see _cache_limit
        self.timers = Timers()
        self.res = problem.gf.vec.CreateVector()
        self.du = problem.gf.vec.CreateVector()
        self._trial = problem.gf.vec.CreateVector()
        self.total_factorisations = 0

    # -- linear algebra ---------------------------------------------------------------------
    def _factorise(self, free, key):
        a, vec = self.problem.a, self.problem.gf.vec
        t0 = time.perf_counter()
        a.AssembleLinearization(vec)
        t1 = time.perf_counter()
        inv = factorise(a.mat, free, self.solver)
        t2 = time.perf_counter()
        self.timers.assembly += t1 - t0
        self.timers.factorisation += t2 - t1
        self.total_factorisations += 1
        if key is not None:
            self._cache[key] = inv
            self._cache.move_to_end(key)
            while len(self._cache) > self._cache_limit():
                self._cache.popitem(last=False)
        return inv

    #: matrix entries (nonzeros, a proxy for factor memory) the factorisation cache may hold;
    #: 1e8 holds every step coefficient of a confined fit's three runs (230 at 400 dofs: at 3e7
    #: the cache held 158, and a replay of the same runs, cycling through all, missed every one)
    CACHE_ENTRIES = 1e8

    def _cache_limit(self) -> int:
        if self.cache_size is not None:
            return self.cache_size
        nze = max(1, self.problem.a.mat.nze)
        return int(max(4, min(512, self.CACHE_ENTRIES / (10 * nze))))

    def jacobian(self, free, key):
        """Factorised tangent; reused from the cache when the problem is linear."""
        if self.linear and key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key], False
        return self._factorise(free, key if self.linear else None), True

    def _free_mask(self, free):
        cached = getattr(self, "_mask", None)
        if cached is None or cached[0] is not free:
            self._mask = (free, np.array([free[i] for i in range(len(free))], dtype=bool))
        return self._mask[1]

    def residual(self, vec, free_np):
        t0 = time.perf_counter()
        self.problem.a.Apply(vec, self.res)
        self.timers.residual += time.perf_counter() - t0
        r = self.res.FV().NumPy()
        r[~free_np] = 0.0
        with np.errstate(over="ignore", invalid="ignore"):  # a wild trial iterate: inf, damped
            return float(np.linalg.norm(r))

    def _corr(self, scales) -> float:
        """Scaled max-norm of the correction in ``self.du`` (block by block: u, p, ...)."""
        dun = self.du.FV().NumPy()
        return max(np.max(np.abs(dun[blk]), initial=0.0) / scales[name]
                   for name, blk in self.problem.blocks.items())

    def _solve_du(self, inv):
        """du = J^-1 r with the factorised tangent ``inv``; returns du as a numpy view."""
        t0 = time.perf_counter()
        self.du.data = inv * self.res
        self.timers.solve += time.perf_counter() - t0
        return self.du.FV().NumPy()

    @property
    def last_inverse(self):
        """The factorised tangent of the last iteration (the tangent-linear sensitivities reuse
        it; one factorised at the converged state when :meth:`solve` had ``sensitivities``)."""
        return self._last_inverse

    # -- iteration --------------------------------------------------------------------------
    def _start(self, free):
        """(state vector, its numpy view, free-dof mask, empty report, residual norm) at the
        start of a solve."""
        x = self.problem.gf.vec
        free_np = self._free_mask(free)
        return x, x.FV().NumPy(), free_np, NewtonReport(converged=False), self.residual(x, free_np)

    def _converged(self, rep, rnorm, reason, fresh, sensitivities, free, key) -> NewtonReport:
        rep.residuals.append(rnorm)
        rep.converged, rep.reason = True, reason
        if sensitivities and not any(fresh):      # only a lagged tangent: factorise here
            inv, new = self.jacobian(free, key)
            rep.factorisations += int(new)
            self._last_inverse = inv
            if self.lagged and not self.linear and key is not None:
                self._lag = (key, free, inv)
        return rep

    def solve(self, free, *, scales: dict, key=None, sensitivities: bool = False) -> NewtonReport:
        """Newton iterations from the current state; ``sensitivities``: the caller propagates
        tangent-linear sensitivities with ``last_inverse``, so a step that converged on a
        tangent lagged from an earlier step gets one factorised at its solution."""
        x, xn, free_np, rep, rnorm = self._start(free)
        lag = self._lag
        chord = (self.lagged and not self.linear and key is not None and lag is not None
                 and lag[0] == key and lag[1] is free)
        inv = lag[2] if chord else None
        fresh = []                          # per iteration: tangent factorised at its iterate
        for it in range(1, self.maxit + 1):
            rep.residuals.append(rnorm)
            if not math.isfinite(rnorm):
                rep.reason = "residual is not finite"
                return rep
            if not chord:
                inv, new = self.jacobian(free, key)
                rep.factorisations += int(new)
                if self.lagged and not self.linear and key is not None:
                    self._lag = (key, free, inv)
            fresh.append(not chord)
            self._last_inverse = inv        # the tangent-linear sensitivities reuse it
            dun = self._solve_du(inv)
            if not np.all(np.isfinite(dun)):
                if chord:                   # retry the iteration with a fresh tangent
                    chord = False
                    fresh.pop()
                    rep.residuals.pop()
                    continue
                rep.reason = "singular or ill-conditioned tangent (correction not finite)"
                return rep
            corr = self._corr(scales)
            rep.corrections.append(corr)
            # backtracking line search on the residual norm (accept once it decreases, or when
            # the correction is already at round-off level where the norm cannot decrease)
            alpha, x0 = 1.0, xn.copy()
            for _ in range(8):
                xn[:] = x0 - alpha * dun
                new_norm = self.residual(x, free_np)
                if math.isfinite(new_norm) and (new_norm < rnorm or corr < 100 * self.tol):
                    break
                alpha /= 2
            rnorm = new_norm
            rep.iterations = it
            # a chord correction understates the error by 1/(1 - rho): a tenth of the tolerance
            if self.convergence.accepts(corr, alpha, chord=chord):
                return self._converged(rep, rnorm, "", fresh, sensitivities, free, key)
            prev = rep.corrections[-2] if len(rep.corrections) >= 2 else None
            if self.predict_convergence and alpha == 1.0 and prev:
                if not chord and fresh[-2]:
                    # quadratic regime: with C = c_k / c_{k-1}^2 the next correction would be
                    # C c_k^2; when that is far below tol the update just made is converged
                    # (saves the last factorisation, the most expensive part of a nonlinear step)
                    predicted = corr / prev ** 2 * corr ** 2
                else:
                    # a chord iteration (or a fresh one after it) contracts linearly: rho c_k
                    predicted = corr / prev * corr
                if corr < 0.1 * prev and predicted < 0.01 * self.tol:
                    return self._converged(rep, rnorm, "convergence predicted below tolerance",
                                           fresh, sensitivities, free, key)
            # round-off floor: the correction stopped shrinking within 1000 x tol (between two
            # fresh tangents: a chord iteration's slow contraction is not a floor)
            if len(rep.corrections) > 2 and fresh[-1] and fresh[-2] \
                    and self.convergence.stagnated(corr, rep.corrections[-2]):
                return self._converged(rep, rnorm, "stagnated at round-off level", fresh,
                                       sensitivities, free, key)
            # the next iteration keeps this tangent when it has just contracted strongly (the
            # tangent of a nearby iterate then serves as well), else factorises afresh
            chord = (self.lagged and not self.linear and key is not None and alpha == 1.0
                     and prev is not None and corr < 0.1 * prev)
        rep.reason = f"no convergence in {self.maxit} iterations (last correction {corr:.2e})"
        return rep
