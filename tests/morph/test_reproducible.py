"""A morph is a function of its inputs: no state carries over between morphs in a process."""

import numpy as np
import pytest

import surfels
from surfels.errors import ValidationError
from surfels.morph import Morph
from surfels.morph.micro import births
from surfels.morph.morpher import _Destination
from surfels.morph.params import MorphParams
from surfels.morph.specs import parse_shape

TWO = "sphere:radius=4.5,center=-7/0/0+sphere:radius=4.5,center=7/0/0"


def _final(src_spec, dst_spec, iterations):
    src, _ = parse_shape(src_spec)
    dst, _ = parse_shape(dst_spec)
    m = Morph(src, dst)
    m.step(iterations)
    return m.system.positions.copy(), m.pair_of.copy(), m.record.births, m.record.deaths


def test_same_morph_twice_in_one_process_is_identical_even_after_another_morph():
    # the morph's births, deaths and rips fall in these iterations; an earlier bug read
    # past the end of a per-pair array in the birth kernel, so the outcome depended on
    # whatever an earlier morph had left in memory
    first = _final("sphere:radius=6.4", TWO, 400)
    _final("torus:major=5.4,minor=2.4", "sphere:radius=6.4", 200)
    junk = [np.ones(n, dtype=bool) for n in (64, 128, 160, 192, 256, 512)]  # noqa: F841
    again = _final("sphere:radius=6.4", TWO, 400)
    assert sum(first[2]) > 0 and sum(first[3]) > 0  # births and deaths happened
    assert first[0].shape == again[0].shape
    assert np.array_equal(first[0], again[0])
    assert np.array_equal(first[1], again[1])
    assert first[2] == again[2] and first[3] == again[3]


def test_births_rejects_per_pair_arrays_of_the_wrong_length():
    s = surfels.sphere(3.0)
    p = MorphParams()
    dst = _Destination(s, p.neighbor_r)
    n = s.n
    pair_of = np.arange(n)
    dst_pair = np.arange(n)
    dst_pair[0] = -1
    sweep = np.tile([1.0, 0.0, 0.0], (n, 1))
    ok = births(s.positions, s.normals, s.sizes, pair_of, n, dst, dst_pair, sweep, p,
                may_grow=np.ones(n, bool), dst_sweep=sweep)
    assert len(ok) == 5
    with pytest.raises(ValidationError, match="may_grow"):
        births(s.positions, s.normals, s.sizes, pair_of, n, dst, dst_pair, sweep, p,
               may_grow=np.ones(n - 3, bool), dst_sweep=sweep)
    with pytest.raises(ValidationError, match="dst_sweep"):
        births(s.positions, s.normals, s.sizes, pair_of, n, dst, dst_pair, sweep, p,
               may_grow=np.ones(n, bool), dst_sweep=sweep[:-1])


def _vacancy_morph(**kw):
    """A converged identity morph with one vacancy the bookkeeping does not see: the
    source particle at destination place j is gone, and j belongs to a neighbor's set."""
    from scipy.spatial import cKDTree

    s = surfels.sphere(5.0)
    m = Morph(s, s.copy(), **kw)
    m.run(max_iterations=400)
    j = 0
    dead = np.zeros(m.system.n, dtype=bool)
    dead[cKDTree(m.system.positions).query(m._dst.positions[j])[1]] = True
    m._remove_particles(dead)
    nb = cKDTree(m._dst.positions).query(m._dst.positions[j], k=2)[1][1]
    m.dst_pair[j] = m.dst_pair[nb]
    m._refresh_destination_sets()
    return m, j


def _gap(m, j):
    from scipy.spatial import cKDTree

    return cKDTree(m.system.positions).query(m._dst.positions[j])[0] / surfels.system.R11


@pytest.mark.parametrize("balance", [True, False])
def test_a_vacancy_the_sheet_closed_around_is_filled_before_convergence(balance):
    m, j = _vacancy_morph(balance=balance)
    assert _gap(m, j) > m.params.fill_r
    res = m.run(max_iterations=400)
    assert res.converged
    assert _gap(m, j) < 0.3
    assert abs(m.system.n - m._dst.n) <= 1


def test_without_fill_the_vacancy_stays():
    m, j = _vacancy_morph(balance=False, fill_r=0.0)
    m.run(max_iterations=200)
    assert _gap(m, j) > 0.6


def test_fill_keeps_every_source_particle_in_a_pair():
    """A set that gives its only destination place to fill hands its source particles to
    the nearest *matched* destination particle's set. Joining an unmatched one left them in
    no pair (sphere -> torus on two threads: three such particles, no morph force, ended
    1.1 r(1,1) off the torus)."""
    from scipy.spatial import cKDTree

    from surfels.morph.metrics import SphereSurface

    s = surfels.sphere(5.0)
    m = Morph(s, s.copy())
    m.run(max_iterations=400)
    dpos = m._dst.positions
    j = 0
    nb = cKDTree(dpos).query(dpos[j], k=2)[1][1]
    tree = cKDTree(m.system.positions)
    dead = np.zeros(m.system.n, dtype=bool)
    dead[tree.query(dpos[j])[1]] = True
    i = tree.query(dpos[nb])[1]  # the source particle at nb
    k = m.pair_of[i]
    m._remove_particles(dead)
    # the set of the particle at nb holds only place j; nb itself is unmatched
    m.dst_pair[m.dst_pair == k] = -1
    m.dst_pair[j] = k
    m._refresh_destination_sets()
    m._covered_at[j] = m.iteration - m.params.fill_after
    assert m._fill(True) == 1
    m._refresh_destination_sets()  # as _events does after fill
    assert (m.pair_of >= 0).all()
    res = m.run(max_iterations=600)
    assert res.converged
    assert (m.pair_of >= 0).all()
    d = SphereSurface(5.0).distance(m.system.positions) / surfels.system.R11
    assert d.max() < 0.75
    assert abs(m.system.n - m._dst.n) <= 1
