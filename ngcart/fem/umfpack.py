"""UMFPACK's sparse LU of the free block of an NGSolve sparse matrix, without iterative
refinement in the solves.

NGSolve's own UMFPACK inverse (``mat.Inverse(free, inverse="umfpack")``) solves with UMFPACK's
default Control, which takes up to two steps of iterative refinement: a solve then costs a
product with A and a second pair of triangular solves, about three plain solves. A Newton
iteration corrects its own linear-solve error, and UMFPACK's threshold partial pivoting is
backward stable, so :class:`UmfpackLU` solves once (``UMFPACK_IRSTEP`` = 0; relative residual
~1e-14 on the indenter's contact saddle-point tangents). UMFPACK's automatic choice picks its
symmetric strategy for these matrices (their pattern is symmetric); the unsymmetric one (COLAMD
column ordering, fewer and larger fronts) factorises them faster with the same Newton counts
(docs/speed.md), so it is set here. The symbolic analysis is made once per matrix pattern and
free set and reused by every numeric factorisation; everything else is UMFPACK's default.

The library is the UMFPACK that NGSolve links (its wheel's ``libngla`` exports the
``umfpack_dl_*`` C API, SuiteSparse 4.5), else the system's ``libumfpack``; :func:`factorise`
falls back to NGSolve's inverse when neither is found.  (T. A. Davis, Algorithm 832: UMFPACK
V4.3, an unsymmetric-pattern multifrontal method, ACM TOMS 30 (2004) 196-199.)
"""
from __future__ import annotations

import ctypes
import ctypes.util
import glob
import os
from collections import OrderedDict

import numpy as np
from ngsolve import BaseMatrix

#: the sizes of UMFPACK's Control and Info arrays, and the entries used here (umfpack.h)
_CONTROL, _INFO = 20, 90
_STRATEGY, _IRSTEP = 5, 7
_UNSYMMETRIC = 1
_STATUS_OK, _WARNING_SINGULAR = 0, 1
_SYS_A, _SYS_AT = 0, 1

_I64 = np.ctypeslib.ndpointer(np.int64, flags="C_CONTIGUOUS")
_F64 = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
_PTR = ctypes.c_void_p


def _candidates():
    """Shared libraries that may hold UMFPACK: NGSolve's (already loaded: /proc/self/maps on
    Linux; else next to the ngsolve and netgen packages), then the system's libumfpack."""
    seen = []
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                path = line.split()[-1] if "/" in line else ""
                if os.path.basename(path).startswith("libngla") and path not in seen:
                    seen.append(path)
    except OSError:
        pass
    import ngsolve
    site = os.path.dirname(os.path.dirname(ngsolve.__file__))
    for sub in ("netgen_mesher.libs", "ngsolve.libs", "netgen", "ngsolve"):
        for path in sorted(glob.glob(os.path.join(site, sub, "libngla*"))):
            if path not in seen:
                seen.append(path)
    system = ctypes.util.find_library("umfpack")
    if system:
        seen.append(system)
    return seen


def _bind(lib):
    lib.umfpack_dl_defaults.argtypes = [_F64]
    lib.umfpack_dl_defaults.restype = None
    lib.umfpack_dl_symbolic.argtypes = [ctypes.c_int64, ctypes.c_int64, _I64, _I64, _F64,
                                        ctypes.POINTER(_PTR), _F64, _F64]
    lib.umfpack_dl_numeric.argtypes = [_I64, _I64, _F64, _PTR, ctypes.POINTER(_PTR), _F64, _F64]
    lib.umfpack_dl_solve.argtypes = [ctypes.c_int64, _I64, _I64, _F64, _F64, _F64, _PTR, _F64,
                                     _F64]
    for name in ("umfpack_dl_symbolic", "umfpack_dl_numeric", "umfpack_dl_solve"):
        getattr(lib, name).restype = ctypes.c_int64
    for name in ("umfpack_dl_free_symbolic", "umfpack_dl_free_numeric"):
        getattr(lib, name).argtypes = [ctypes.POINTER(_PTR)]
        getattr(lib, name).restype = None
    return lib


_LIB: list = []


def library():
    """The ctypes handle of a UMFPACK with the ``dl`` (int64) API, or None."""
    if not _LIB:
        found = None
        for path in _candidates():
            try:
                lib = ctypes.CDLL(path)
                lib.umfpack_dl_numeric  # noqa: B018 (the symbol must exist)
            except (OSError, AttributeError):
                continue
            found = _bind(lib)
            break
        _LIB.append(found)
    return _LIB[0]


def _free_mask(free, n: int) -> np.ndarray:
    if free is None:
        return np.ones(n, dtype=bool)
    return np.fromiter((free[i] for i in range(n)), dtype=bool, count=n)


class Pattern:
    """The free block of a sparse matrix's pattern in UMFPACK's compressed-column form, the
    map from the matrix's stored values to it, and UMFPACK's symbolic analysis (made with the
    values at the first factorisation, as NGSolve does)."""

    def __init__(self, lib, mat, free):
        self.lib, self.mat = lib, mat
        _, cols, ptr = mat.CSR()
        cols, ptr = np.asarray(cols, dtype=np.int64), np.asarray(ptr, dtype=np.int64)
        n = len(ptr) - 1
        if mat.height != mat.width or n != mat.height:
            raise ValueError("UMFPACK here factorises square sparse matrices only")
        self.free = _free_mask(free, n)
        self.index = np.flatnonzero(self.free)
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(ptr))
        keep = self.free[rows] & self.free[cols]
        local = np.full(n, -1, dtype=np.int64)
        local[self.index] = np.arange(len(self.index), dtype=np.int64)
        r, c = local[rows[keep]], local[cols[keep]]
        order = np.lexsort((r, c))                     # column-major: by column, then row
        self.take = np.flatnonzero(keep)[order]        # stored value k of the block's entry
        self.n = len(self.index)
        self.nze = mat.nze
        self.Ai = np.ascontiguousarray(r[order])
        self.Ap = np.zeros(self.n + 1, dtype=np.int64)
        np.cumsum(np.bincount(c, minlength=self.n), out=self.Ap[1:])
        self.control = np.zeros(_CONTROL)
        lib.umfpack_dl_defaults(self.control)
        self.control[_STRATEGY] = _UNSYMMETRIC
        self.control[_IRSTEP] = 0
        self.info = np.zeros(_INFO)
        self.symbolic = _PTR()
        ax = self.values()
        status = lib.umfpack_dl_symbolic(self.n, self.n, self.Ap, self.Ai, ax,
                                         ctypes.byref(self.symbolic), self.control, self.info)
        if status != _STATUS_OK:
            raise RuntimeError(f"UMFPACK: symbolic factorisation failed (status {status})")

    def values(self) -> np.ndarray:
        """The block's values (compressed-column order) from the matrix's current ones."""
        return np.ascontiguousarray(self.mat.AsVector().FV().NumPy()[self.take])

    def __del__(self):
        if getattr(self, "symbolic", None) and self.symbolic.value:
            self.lib.umfpack_dl_free_symbolic(ctypes.byref(self.symbolic))


class UmfpackLU(BaseMatrix):
    """The LU factors of the free block of ``pattern.mat``, as an operator: ``inv * r`` solves
    on the free dofs and is zero on the others (as NGSolve's ``Inverse(freedofs)``);
    :meth:`Update` refactorises from the matrix's current values (same pattern)."""

    def __init__(self, pattern: Pattern):
        super().__init__()
        self.pattern = pattern
        self.numeric = _PTR()
        self._b = np.zeros(pattern.n)
        self._x = np.zeros(pattern.n)
        self.Update()

    def Update(self):
        p = self.pattern
        ax = p.values()
        numeric = _PTR()
        status = p.lib.umfpack_dl_numeric(p.Ap, p.Ai, ax, p.symbolic, ctypes.byref(numeric),
                                          p.control, p.info)
        if status != _STATUS_OK:
            if numeric.value:
                p.lib.umfpack_dl_free_numeric(ctypes.byref(numeric))
            what = "the matrix is singular" if status == _WARNING_SINGULAR else f"status {status}"
            raise RuntimeError(f"UMFPACK: numeric factorisation failed ({what})")
        self._free_numeric()
        self.numeric, self._ax = numeric, ax

    def _solve(self, system, x, y):
        p = self.pattern
        xs, ys = x.FV().NumPy(), y.FV().NumPy()
        self._b[:] = xs[p.index]
        p.lib.umfpack_dl_solve(system, p.Ap, p.Ai, self._ax, self._x, self._b, self.numeric,
                               p.control, p.info)
        ys[:] = 0.0
        ys[p.index] = self._x

    def Mult(self, x, y):
        self._solve(_SYS_A, x, y)

    def MultTrans(self, x, y):
        self._solve(_SYS_AT, x, y)

    def Height(self):
        return self.pattern.mat.height

    def Width(self):
        return self.pattern.mat.width

    def CreateRowVector(self):
        return self.pattern.mat.CreateRowVector()

    def CreateColVector(self):
        return self.pattern.mat.CreateColVector()

    def _free_numeric(self):
        if getattr(self, "numeric", None) and self.numeric.value:
            self.pattern.lib.umfpack_dl_free_numeric(ctypes.byref(self.numeric))

    def __del__(self):
        self._free_numeric()


#: symbolic analyses by (matrix, free set); the entries hold both, so their ids stay valid
_PATTERNS: OrderedDict = OrderedDict()
PATTERN_CACHE = 8


def _bits(free, n: int):
    """The content of the free set, cheaply comparable: NGSolve's serialisation of the
    BitArray (~0.02 ms at 17k dofs, where reading it bit by bit takes ~4 ms)."""
    if free is None:
        return None
    try:
        return free.__getstate__()
    except (AttributeError, TypeError, RuntimeError):
        return _free_mask(free, n).tobytes()


def _pattern(lib, mat, free) -> Pattern:
    key = (id(mat), id(free))
    hit = _PATTERNS.get(key)
    bits = _bits(free, mat.height)
    if hit is not None and hit[0] is mat and hit[1] is free \
            and hit[2].nze == mat.nze and hit[3] == bits:
        _PATTERNS.move_to_end(key)        # (a BitArray changed in place is a new pattern)
        return hit[2]
    pat = Pattern(lib, mat, free)
    _PATTERNS[key] = (mat, free, pat, bits)
    while len(_PATTERNS) > PATTERN_CACHE:
        _PATTERNS.popitem(last=False)
    return pat


def factorise(mat, free, solver: str):
    """The factorised ``mat`` on the dofs ``free`` (a BitArray, or None: all), an operator with
    ``Update()``: :class:`UmfpackLU` for ``solver`` "umfpack" when the library is found, else
    NGSolve's ``mat.Inverse(free, inverse=solver)``."""
    lib = library() if solver == "umfpack" else None
    if lib is None:
        return mat.Inverse(free, inverse=solver)
    return UmfpackLU(_pattern(lib, mat, free))
