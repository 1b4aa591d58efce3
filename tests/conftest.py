"""Shared pytest set-up: ``--runslow`` enables tests marked ``slow`` (expensive verification)."""
import os

# one BLAS thread: on this 2-core machine a second OpenBLAS thread only waits for the other core
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest  # noqa: E402


def pytest_addoption(parser):
    parser.addoption("--runslow", action="store_true", default=False,
                     help="also run tests marked slow (tight verification, long studies)")


def pytest_collection_modifyitems(config, items):
    if config.getoption("--runslow"):
        return
    skip = pytest.mark.skip(reason="slow: run with --runslow")
    for item in items:
        if "slow" in item.keywords:
            item.add_marker(skip)
