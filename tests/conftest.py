"""Strict test set-up: warnings are errors (pyproject), and the shared data folder is found
through ROTSIM_DATA (default ../shared/data beside the checkout).

The whole run shares one persistent compilation cache (``$ROTSIM_JAX_CACHE``, else a fresh
temporary folder removed at the end): pytest-xdist's workers, the CLI's and table3's worker
processes and a sweep's Dask workers load a program another process has compiled instead of
compiling it again, which is most of the run's time. A loaded program is the same executable,
so results do not change."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import jax
import pytest

REPO = Path(__file__).resolve().parents[1]
_OWN_CACHE = "_ROTSIM_TEST_OWNS_JAX_CACHE"


def pytest_configure(config):
    # the controller (or a run without xdist) picks the folder before any worker starts, and
    # the workers inherit it through the environment
    if not hasattr(config, "workerinput") and not os.environ.get("ROTSIM_JAX_CACHE"):
        os.environ["ROTSIM_JAX_CACHE"] = tempfile.mkdtemp(prefix="rotsim-jax-")
        os.environ[_OWN_CACHE] = "1"
    from rotsim import jaxcache

    jaxcache.enable()


def pytest_unconfigure(config):
    if not hasattr(config, "workerinput") and os.environ.pop(_OWN_CACHE, None):
        shutil.rmtree(os.environ.pop("ROTSIM_JAX_CACHE"), ignore_errors=True)


def data_dir() -> Path:
    return Path(os.environ.get("ROTSIM_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture
def shared_data() -> Path:
    """The shared data folder; its absence fails the test (it is part of the CI checkout)."""
    path = data_dir()
    if not path.is_dir():
        pytest.fail(f"shared data folder {path} is missing: set ROTSIM_DATA")
    return path


@pytest.fixture
def x64():
    """Run a test in float64 (gradient checks against finite differences)."""
    with jax.enable_x64(True):
        yield
