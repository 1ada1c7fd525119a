"""``paving.classify._take``: the engine's row gathers are ``a[rows]`` exactly."""

from __future__ import annotations

import numpy as np
import pytest

from robustpiezo.paving.classify import _take


@pytest.mark.parametrize("shape", [(0, 2), (7,), (7, 3), (7, 2, 2)])
@pytest.mark.parametrize("dtype", [np.float64, np.int8, np.bool_])
def test_take_is_fancy_indexing(shape, dtype) -> None:
    rng = np.random.default_rng(len(shape))
    a = (rng.standard_normal(shape) * 10).astype(dtype)
    n = shape[0]
    for rows in (np.arange(n), rng.integers(0, max(n, 1), 5) if n else np.zeros(0, int), rng.random(n) < 0.5):
        got, want = _take(a, rows), a[rows]
        assert got.dtype == want.dtype and got.shape == want.shape and np.array_equal(got, want)
        assert not np.shares_memory(got, a)
    b = np.broadcast_to(np.arange(3.0), (n, 3))  # broadcast operands, as the faces' p-rows
    mask = np.ones(n, dtype=bool)
    assert np.array_equal(_take(b, mask), b[mask])


def test_take_refuses_a_mask_of_another_length() -> None:
    with pytest.raises(IndexError):
        _take(np.zeros((4, 2)), np.ones(3, dtype=bool))
