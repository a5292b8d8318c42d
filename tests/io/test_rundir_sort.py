"""``rundir.sort_order``, the order the run reader sorts a run in, is ``np.lexsort`` by time then
the channels' values (the definition), on rows with every kind of tie."""

from __future__ import annotations

import numpy as np
import pytest

from imunoise.analysis.io.rundir import sort_order


@pytest.mark.parametrize("seed", range(40))
def test_sort_order_is_the_lexsort_by_time_then_values(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 3000))
    files = int(rng.integers(1, 6))  # runs in order, overlapping as a run's data files do
    t = np.concatenate([np.sort(rng.integers(0, n, size=n // files + 1)) * 0.005 for _ in range(files)])
    data = rng.integers(0, 3, size=(len(t), 6)) * 0.1  # few values: ties in every column
    data[rng.integers(0, len(t), 4), rng.integers(0, 6, 4)] = np.nan
    data[rng.integers(0, len(t), 3), rng.integers(0, 6, 3)] = -0.0
    want = np.lexsort(tuple(data[:, j] for j in range(5, -1, -1)) + (t,))
    np.testing.assert_array_equal(sort_order(t, data), want)
