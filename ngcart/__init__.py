"""ngcart: high-order NGSolve finite elements for biphasic articular cartilage.

The main objects are imported lazily (NGSolve loads only when a solver object is used):
``ngcart.Biphasic``, ``ngcart.load_experiment``, ``ngcart.load_model``, ``ngcart.simulate_experiment``,
``ngcart.ForwardModel``, ``ngcart.MeshOptions``; the measurement loop ``ngcart.fit``,
``ngcart.diagnose``, ``ngcart.improve``, ``ngcart.synthesize``, ``ngcart.run_demo``.
"""
from __future__ import annotations

import importlib
import os

# One OpenBLAS thread unless the user chose otherwise: the solver's dense work is tiny per call,
# and a second BLAS thread only spins -- measured 2x slower residual and tangent assembly on a
# 2-core machine (studies/bench_indenter.py).  Effective when ngcart is imported before numpy
# (the ``ngcart`` command; scripts should import ngcart first or set the variable themselves).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"

_LAZY = {
    "Biphasic": "ngcart.model",
    "load_experiment": "ngcart.experiment",
    "load_model": "ngcart.modelfile",
    "simulate_experiment": "ngcart.simulate",
    "ForwardModel": "ngcart.forward",
    "MeshOptions": "ngcart.setups",
    "fit": "ngcart.fitting",
    "FitResult": "ngcart.fitting",
    "diagnose": "ngcart.diagnosis",
    "Diagnosis": "ngcart.diagnosis",
    "improve": "ngcart.improve",
    "Improvement": "ngcart.improve",
    "synthesize": "ngcart.synth",
    "write_synthetic": "ngcart.synth",
    "run_demo": "ngcart.demo",
    "InputError": "ngcart.errors",
    "SolverError": "ngcart.errors",
}


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'ngcart' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + list(_LAZY))
