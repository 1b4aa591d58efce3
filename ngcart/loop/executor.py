"""Where independent work runs: serially, in local worker processes, or on a Dask cluster.

    ex = make_executor("processes", workers=2)     # "serial", "processes" or "dask"
    out = ex.map(fn, items)                        # results in the order of ``items``
    for i, result, error in ex.as_completed(fn, items):   # as they finish; error: what the
        ...                                                  # task raised (then result is None)
    ex.close()

``fn`` must be a module-level function and ``items`` picklable: the same task runs unchanged on
every executor, so serial and parallel results are identical (each task is a pure function of
its item; the worker's state is only a cache of things built from the item, see
:func:`worker_cache`).  Worker processes live as long as the executor, so what a task caches in
its worker (a forward model: mesh, forms, compiled integrands) serves the next task that needs
it.  Workers run their solvers on one thread each (MKL_NUM_THREADS = OMP_NUM_THREADS = 1): the
parallelism is across tasks, and threads inside a task would only oversubscribe the cores.

Dask (https://distributed.dask.org): ``DaskExecutor(address=None, workers=2)`` starts a
``LocalCluster`` of ``workers`` single-threaded worker processes, or connects to the scheduler at
``address`` (``tcp://host:8786``).  A task whose worker dies is rescheduled by Dask on another
worker; ``retries`` re-runs a task that raised.
"""
from __future__ import annotations

import contextlib
import os
from collections import OrderedDict

from ngcart.io.errors import InputError

#: entries a worker keeps in its cache (a forward model each; oldest dropped first): a loop's
#: second diagnosis alone solves the fitted structure and each moved one (eight with fibrils in
#: indentation), besides the base model, the finer mesh check's and a coarse level's models
CACHE_SIZE = 24
_CACHE: OrderedDict = OrderedDict()

_SINGLE_THREAD = {"MKL_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def worker_cache(key, build):
    """The object cached under ``key`` in this process, built by ``build()`` on first use."""
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    obj = _CACHE[key] = build()
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return obj


def _single_thread():
    """Worker start-up: one solver thread per process (before NGSolve or MKL are loaded)."""
    os.environ.update(_SINGLE_THREAD)


@contextlib.contextmanager
def _spawning_env():
    """While worker processes start: :data:`_SINGLE_THREAD` in this process's environment, which
    they inherit (a spawned worker imports the parent's main module, and so maybe numpy and its
    OpenBLAS, before :func:`_single_thread` runs); the old values are restored on exit."""
    old = {name: os.environ.get(name) for name in _SINGLE_THREAD}
    os.environ.update(_SINGLE_THREAD)
    try:
        yield
    finally:
        for name, value in old.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


class SerialExecutor:
    """Every task in this process, one after the other (the reference the others must match)."""

    kind = "serial"
    workers = 1

    def map(self, fn, items) -> list:
        return [fn(x) for x in items]

    def as_completed(self, fn, items):
        for i, x in enumerate(items):
            try:
                out = (i, fn(x), None)
            except Exception as e:          # the task's failure is the caller's to report
                out = (i, None, e)
            yield out

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class ProcessExecutor(SerialExecutor):
    """``workers`` local worker processes (``concurrent.futures``, spawned: no NGSolve state is
    forked), started on first use and kept until :meth:`close`."""

    kind = "processes"

    def __init__(self, workers: int | None = None):
        self.workers = int(workers or os.cpu_count() or 1)
        self._pool = None

    def _get(self):
        if self._pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                             initializer=_single_thread)
        return self._pool

    def map(self, fn, items) -> list:
        with _spawning_env():           # the pool starts its workers as tasks are submitted
            results = self._get().map(fn, items)
        return list(results)

    def as_completed(self, fn, items):
        from concurrent.futures import as_completed
        with _spawning_env():
            futures = {self._get().submit(fn, x): i for i, x in enumerate(items)}
        for f in as_completed(futures):
            e = f.exception()
            yield futures[f], (f.result() if e is None else None), e

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor(SerialExecutor):
    """Tasks on a Dask cluster: a ``LocalCluster`` of ``workers`` processes started here, or the
    existing scheduler at ``address``."""

    kind = "dask"

    def __init__(self, address: str | None = None, workers: int = 2, *, retries: int = 2,
                 timeout: float = 5.0):
        try:
            from distributed import Client, LocalCluster
        except ImportError:        # pragma: no cover (a dependency of ngcart)
            raise InputError("Dask distributed is not installed", where="--scheduler",
                             fix='pip install "dask[distributed]"') from None
        self.retries, self.address = retries, address
        self._cluster = None
        if address is None:
            import logging
            with _spawning_env():
                self._cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                             processes=True, dashboard_address=None,
                                             silence_logs=logging.CRITICAL,
                                             env=dict(_SINGLE_THREAD))  # also for restarts
            self.client = Client(self._cluster)
        else:
            try:
                self.client = Client(address, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as e:
                raise InputError(f"cannot reach the Dask scheduler at {address!r} ({type(e).__name__}: "
                                 f"{str(e).splitlines()[0] if str(e) else 'no answer'})",
                                 where="--scheduler",
                                 fix="start it with 'dask scheduler' (and workers with 'dask worker "
                                     "ADDRESS') or give its address as tcp://host:8786") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))

    def map(self, fn, items) -> list:
        futures = self.client.map(fn, list(items), pure=False, retries=self.retries)
        return self.client.gather(futures)

    def as_completed(self, fn, items):
        from distributed import as_completed
        futures = self.client.map(fn, list(items), pure=False, retries=self.retries)
        index = {f.key: i for i, f in enumerate(futures)}
        for f in as_completed(futures):
            e = f.exception()
            yield index[f.key], (f.result() if e is None else None), e

    def close(self):
        self.client.close()
        if self._cluster is not None:
            self._cluster.close()


def add_executor_options(parser) -> None:
    """``--workers N`` (local worker processes; 1: serial, in this process) and ``--scheduler
    ADDRESS`` (an existing Dask cluster) on a study's argument parser; see :func:`study_executor`."""
    parser.add_argument("--workers", type=int, default=1, metavar="N",
                        help="independent runs in N local worker processes (default 1: serially here)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="independent runs as tasks of the Dask cluster at ADDRESS, e.g. "
                             "tcp://10.0.0.5:8786 (started with 'dask scheduler' / 'dask worker')")


def study_executor(workers: int = 1, scheduler: str | None = None):
    """The executor of :func:`add_executor_options`: the Dask cluster at ``scheduler``, else
    ``workers`` local processes, else (one worker) serial."""
    if scheduler:
        return DaskExecutor(scheduler)
    if workers < 1:
        raise InputError(f"--workers {workers}: needs at least one worker", where="--workers",
                         fix="give a positive number (1: serially in this process)")
    return ProcessExecutor(workers) if workers > 1 else SerialExecutor()


def make_executor(kind: str = "serial", workers: int | None = None, *, address: str | None = None):
    """An executor by name: "serial", "processes" (local worker processes) or "dask"."""
    if kind == "serial":
        return SerialExecutor()
    if kind == "processes":
        return ProcessExecutor(workers)
    if kind == "dask":
        return DaskExecutor(address, workers or 2)
    raise InputError(f"unknown executor {kind!r}", fix="choose serial, processes or dask")


__all__ = ["SerialExecutor", "ProcessExecutor", "DaskExecutor", "make_executor", "worker_cache",
           "add_executor_options", "study_executor"]
