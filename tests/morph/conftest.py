"""Morph tests run on one numba thread.

A morph's trajectory depends on the order in which pair forces are summed, which changes
with the thread count; the figures asserted here were measured on one thread, so the
tests pin it and give the same answer on any machine. The benchmark table
(benchmarks/bench_morph.py) is checked on one and two threads and with perturbed sources.
"""

import numba
import pytest


@pytest.fixture(autouse=True)
def _one_numba_thread():
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)
