"""The dense cell grid's half list: the pairs of brute force, each row in slot order."""

import numpy as np
import pytest

from surfels.physics.dense_grid import _dense_csr
from surfels.system import R11


def _dense(pos, sizes, cutoff, skin):
    reach = 0.5 * (cutoff * R11 * sizes + skin)
    h = 2.0 * reach.min()
    lo, hi = pos.min(axis=0), pos.max(axis=0)
    dims = (np.floor((hi - lo) / h) + 1).astype(np.int64)
    perm, offsets, nbr, _, status = _dense_csr(pos, reach, h, lo, int(dims[0]), int(dims[1]),
                                               int(dims[2]), np.zeros(0, dtype=np.int32), 10**9)
    assert status == 0
    return perm, offsets, nbr, reach


@pytest.mark.parametrize("seed", range(5))
def test_dense_list_is_brute_force_in_increasing_slot_order(seed):
    rng = np.random.default_rng(seed)
    n = 500
    # a sheet (a surface's density) plus a clump of near-coincident particles: candidate
    # runs where every particle is a hit and runs where none is
    pos = np.concatenate([np.column_stack([rng.uniform(0, 25, (n - 40, 2)),
                                           rng.normal(0, 0.3, n - 40)]),
                          rng.normal(5.0, 0.05, (40, 3))])
    sizes = rng.uniform(1.0, 2.5, n)
    perm, offsets, nbr, reach = _dense(pos, sizes, 2.0, 0.4)
    assert sorted(perm.tolist()) == list(range(n))
    sp, sr = pos[perm], reach[perm]
    d = np.linalg.norm(sp[:, None] - sp[None], axis=-1)
    want = np.triu(d < sr[:, None] + sr[None], 1)
    for t in range(n):
        row = nbr[offsets[t]:offsets[t + 1]]
        # the kernel's summation order is the list's order: slots ascending, each once
        assert np.all(np.diff(row) > 0) and np.all(row > t)
        assert row.tolist() == np.flatnonzero(want[t]).tolist()


def test_dense_list_reuses_a_big_enough_scratch_and_grows_a_small_one():
    rng = np.random.default_rng(7)
    pos = rng.uniform(0, 12, (300, 3))
    reach = np.full(300, 0.5 * (2.0 * R11 + 0.3))
    h = 2.0 * reach[0]
    dims = (np.floor((pos.max(0) - pos.min(0)) / h) + 1).astype(np.int64)
    args = (pos, reach, h, pos.min(0), int(dims[0]), int(dims[1]), int(dims[2]))
    big = np.zeros(10**6, dtype=np.int32)
    perm, off, nbr, scratch, _ = _dense_csr(*args, big, 10**9)
    assert scratch is big
    perm2, off2, nbr2, grown, _ = _dense_csr(*args, np.zeros(1, dtype=np.int32), 10**9)
    assert grown.size > 1 and np.array_equal(off, off2) and np.array_equal(nbr, nbr2)
    # over the candidate limit: nothing listed, the candidate count returned
    _, off3, nbr3, _, status = _dense_csr(*args, big, 10)
    assert status > 10 and nbr3.size == 0 and off3.size == 1
