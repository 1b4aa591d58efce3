"""Newton's method with consistent tangent, factorisation reuse and backtracking line search.

The tangent is NGSolve's exact linearisation of the residual (``AssembleLinearization``), so
convergence is quadratic.  When the discrete problem is linear (small strain, linear effects)
the factorised matrix depends only on the step parameter theta and the set of free dofs: it is
cached and reused, so a step costs one residual evaluation and one back-substitution.
"""
from __future__ import annotations

import math
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np


@dataclass
class NewtonReport:
    converged: bool
    iterations: int = 0
    residuals: list = field(default_factory=list)     # ||r_free||_2 before each update
    corrections: list = field(default_factory=list)   # scaled max-norm of each update
    factorisations: int = 0
    reason: str = ""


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


class Newton:
    """Solve ``problem.a`` (residual form) for ``problem.gf`` on the given free dofs.

    tol: convergence when every block's max-norm correction is below ``tol`` times its scale
    (``scales``: block name -> reference magnitude, e.g. u: platen displacement, p: stress), or
    when quadratic convergence predicts the next correction 100x below it
    (``predict_convergence``; off for tests that inspect the full residual sequence).
    """

    def __init__(self, problem, *, tol: float = 1e-9, maxit: int = 20, solver: str | None = None,
                 cache_size: int | None = None, predict_convergence: bool = True):
        self.problem, self.tol, self.maxit = problem, tol, maxit
        self.predict_convergence = predict_convergence
        self.solver = solver or getattr(problem, "solver", None) or default_solver(problem.ndof)
        self.linear = problem.model.linear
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
        inv = a.mat.Inverse(free, inverse=self.solver)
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

    #: matrix entries (nonzeros, a proxy for factor memory) the factorisation cache may hold
    CACHE_ENTRIES = 3e7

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

    # -- iteration --------------------------------------------------------------------------
    def solve(self, free, *, scales: dict, key=None) -> NewtonReport:
        prob = self.problem
        x = prob.gf.vec
        xn = x.FV().NumPy()
        free_np = self._free_mask(free)
        rep = NewtonReport(converged=False)
        rnorm = self.residual(x, free_np)
        for it in range(1, self.maxit + 1):
            rep.residuals.append(rnorm)
            if not math.isfinite(rnorm):
                rep.reason = "residual is not finite"
                return rep
            inv, new = self.jacobian(free, key)
            self.last_inverse = inv         # the tangent-linear sensitivities reuse it
            rep.factorisations += int(new)
            dun = self._solve_du(inv)
            if not np.all(np.isfinite(dun)):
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
            if corr * alpha < self.tol and alpha == 1.0:
                rep.residuals.append(rnorm)
                rep.converged = True
                return rep
            # quadratic regime: with C = c_k / c_{k-1}^2 the next correction would be C c_k^2; when
            # that is far below tol the update just made is converged (saves the last
            # factorisation, the most expensive part of a nonlinear step)
            if self.predict_convergence and len(rep.corrections) >= 2 and alpha == 1.0 \
                    and rep.corrections[-2] > 0:
                contraction = corr / rep.corrections[-2] ** 2
                if corr < 0.1 * rep.corrections[-2] and contraction * corr ** 2 < 0.01 * self.tol:
                    rep.residuals.append(rnorm)
                    rep.converged = True
                    rep.reason = "quadratic convergence predicted below tolerance"
                    return rep
            # round-off floor: the correction stopped shrinking within 1000 x tol
            if len(rep.corrections) > 2 and corr < 1e3 * self.tol \
                    and corr > 0.3 * rep.corrections[-2]:
                rep.residuals.append(rnorm)
                rep.converged = True
                rep.reason = "stagnated at round-off level"
                return rep
        rep.reason = f"no convergence in {self.maxit} iterations (last correction {corr:.2e})"
        return rep
