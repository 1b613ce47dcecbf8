"""The dense boolean reachability of small automata agrees with scipy.sparse.csgraph (used for large ones)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse.csgraph import breadth_first_order, connected_components

from shiftsynth.ltl import minimize as mz


@pytest.mark.parametrize("seed", range(40))
def test_dense_components_and_reachability_match_csgraph(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 40))
    m = int(rng.integers(0, 3 * n + 1))
    src, dst = rng.integers(0, n, m), rng.integers(0, n, m)
    comp = mz._strong_components(src, dst, n)
    _, ref = connected_components(mz._graph(src, dst, n), directed=True, connection="strong")
    assert np.array_equal(comp[:, None] == comp[None, :], ref[:, None] == ref[None, :])
    root = int(rng.integers(0, n))
    got = np.sort(mz._reached_from(src, dst, n, root))
    want = np.sort(breadth_first_order(mz._graph(src, dst, n), root, directed=True, return_predecessors=False))
    assert np.array_equal(got, want)
