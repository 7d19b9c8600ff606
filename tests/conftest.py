"""Shared fixtures: the kernel backends a law can run on."""

from __future__ import annotations

import pytest

from flocking.core.compiled import numba_available

BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="numba is not installed"))]  # fmt: skip


@pytest.fixture(scope="module", params=BACKENDS)
def each_backend(request):
    """The backend a test builds its laws with (``backend=each_backend``), once per backend;
    nothing reads it from the environment."""
    return request.param
