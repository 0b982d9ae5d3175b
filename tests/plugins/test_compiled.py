"""The compiled-kernel decorator: cached where possible, working (with a warning) where not."""

from __future__ import annotations

import numpy as np
import pytest

from tddp.plugins.models import compiled as compiled_module
from tddp.plugins.models.compiled import compiled


def test_kernel_without_a_cache_location_still_compiles_and_says_so(monkeypatch):
    monkeypatch.setattr(compiled_module, "_uncached", [])
    namespace: dict = {}
    exec("def twice(x):\n    return 2.0 * x\n", namespace)  # no source file: no cache
    with pytest.warns(UserWarning, match="NUMBA_CACHE_DIR"):
        twice = compiled(namespace["twice"])
    assert twice(np.float64(3.5)) == 7.0
    assert compiled_module._uncached == ["twice"]


def test_kernels_of_the_package_are_cached():
    from tddp.plugins.models import lwr_fit, lwr_kernels

    for kernel in (lwr_kernels._exponents, lwr_kernels._all_sums, lwr_fit._output_belief):
        assert kernel._cache is not None and type(kernel._cache).__name__ == "FunctionCache"
