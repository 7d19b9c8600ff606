"""Shared fixtures: the kernel backends a law can run on."""

from __future__ import annotations

import os

import pytest

from flocking.core.compiled import ENV_VAR, numba_available

BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="numba is not installed"))]  # fmt: skip


@pytest.fixture(scope="module", params=BACKENDS)
def each_backend(request):
    """Run every test of a module once per backend: laws built without an explicit backend read
    ``FLOCKING_BACKEND`` when they are built."""
    old = os.environ.get(ENV_VAR)
    os.environ[ENV_VAR] = request.param
    yield request.param
    if old is None:
        os.environ.pop(ENV_VAR, None)
    else:
        os.environ[ENV_VAR] = old
