"""Spherical correspondence (beyond the thesis; extends §4.2.1-4.2.3 to folded real shapes).

Two real shapes (a folded MR brain, a scanned bunny) put side by side share no
neighbourhoods: the nearest-particle map (``correspond.nearest_correspond``) sends
neighbouring source particles on the walls of one fold to different ridges of the
other shape, and the sheet tears where the map jumps. Here each shape is first mapped
onto the unit sphere (its *spherical image*) and the nearest-particle map is taken
between the two images. The image of a shape comes from smoothing it over its own
neighbour graph until its folds are gone (``rounds`` Laplacian steps x <- (x + mean of
neighbours) / 2, recentred and rescaled to the shape's RMS radius each step, so the
sheet keeps its size while it rounds), then projecting each particle onto the unit
sphere from the centroid. Smoothing moves neighbours together, so neighbouring
particles keep neighbouring directions, and so the composite map source -> sphere ->
destination is continuous over both sheets, however differently they fold.

It holds for shapes of one sheet of genus 0. A torus smooths into a ring and two
spheres into two points; their images cover a band or two spots of the sphere, which
:func:`coverage` measures, and :func:`spherical_correspond` then returns None (the
morph falls back to the nearest map).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
from scipy.spatial import cKDTree

from ..errors import ValidationError
from ..system import ParticleSystem
from .correspond import (MOMENT_ANISOTROPY, Correspondence, auto_seeds, components, correspond,
                         full_neighbors, moment_matched, nearest_correspond, one_size)
from .params import MorphParams

#: Laplacian smoothing steps of a spherical image (bunny and MNI brain at 2 mm, 8-9k
#: particles: their folds are gone by 100; see the README's "Real shapes").
ROUNDS = 100
#: The least share of a system's particles its largest piece (1.5 r(1,1) links) must hold:
#: a piece apart from the sheet smooths into a point of its own, whose spot on the
#: sphere lands on the sheet's image (the MNI brain's specks leave it 99.5 %).
#: anatomical.nii's slab (30 pieces, the largest 95.5 % of it) onto the bunny: through
#: the nearest map 31 pieces and 1.8 % loose particles in its worst frames; through this
#: map, were it allowed at 0.9, 8 pieces but 2.1 % loose (README "Real shapes").
ONE_SHEET = 0.99


def spherical_image(positions: np.ndarray, normals: np.ndarray, sizes: np.ndarray,
                    rounds: int = ROUNDS, neighbor_r: float = 1.4) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (N, 3) of a sheet smoothed ``rounds`` times over its neighbour graph,
    and which way each particle's sheet faces.

    Args:
        positions: (N, 3) positions.
        normals: (N, 3) unit normals (pairs facing opposite ways are two sheets, not
            neighbours: the walls of a fold stay apart).
        sizes: (N,) sizes.
        rounds: Laplacian steps, each x <- (x + mean of x's neighbours) / 2, then
            recentred on the centroid and rescaled to the input's RMS radius.
        neighbor_r: neighbours within neighbor_r x r(s_a, s_b).

    Returns:
        (directions (N, 3), facing (N,)): unit vectors from the smoothed centroid (a
        particle that smoothed onto the centroid keeps its own direction from the
        input's centroid), and +1 where the particle's piece of sheet (connected over
        the neighbour graph) faces the way the largest piece does, -1 where it faces the
        other way (the wall of a cavity); a piece's way is the sign of the sum of
        n . (x - piece center) over it. (The largest piece's own way is no test: an open
        sheet, such as anatomical.nii's slab cut off by its volume's edges, may face its
        centre, -1.19 on average, and still be the surface itself.)
    """
    n = positions.shape[0]
    off, nbr = full_neighbors(positions, sizes, neighbor_r, normals)
    deg = np.diff(off)
    w = np.repeat(1.0 / np.maximum(deg, 1), deg)
    mean = scipy.sparse.csr_matrix((w, nbr, off), shape=(n, n))
    lone = deg == 0
    _, label = scipy.sparse.csgraph.connected_components(mean, directed=False)
    count = np.bincount(label)
    center = np.column_stack([np.bincount(label, positions[:, k]) for k in range(3)]) / count[:, None]
    out = np.bincount(label, np.einsum("ij,ij->i", normals, positions - center[label]))
    way = np.where(out < 0.0, -1.0, 1.0)
    facing = way[label] * way[np.argmax(count)]
    x0 = positions - positions.mean(axis=0)
    rms = float(np.sqrt(np.mean(np.sum(x0 * x0, axis=1))))
    x = x0.copy()
    for _ in range(int(rounds)):
        y = mean @ x
        y[lone] = x[lone]
        x = 0.5 * (x + y)
        x -= x.mean(axis=0)
        r = float(np.sqrt(np.mean(np.sum(x * x, axis=1))))
        if r <= 1e-12 * max(rms, 1.0):
            break
        x *= rms / r
    ln = np.linalg.norm(x, axis=1, keepdims=True)
    ln0 = np.linalg.norm(x0, axis=1, keepdims=True)
    fallback = np.where(ln0 > 1e-12, x0 / np.maximum(ln0, 1e-12), np.array([[0.0, 0.0, 1.0]]))
    return np.where(ln > 1e-9 * max(rms, 1.0), x / np.maximum(ln, 1e-300), fallback), facing


def coverage(directions: np.ndarray, probes: int = 2000, reach: float = 3.0) -> float:
    """Share of the unit sphere within ``reach`` mean spacings of some direction.

    Args:
        directions: (N, 3) unit vectors.
        probes: evenly spread probe directions (a Fibonacci lattice).
        reach: the reach in units of the spacing N points would have spread evenly,
            sqrt(4 pi / N) (a chord).

    Returns:
        The covered share of the probes, in [0, 1].
    """
    n = directions.shape[0]
    if n == 0:
        return 0.0
    k = np.arange(probes) + 0.5
    z = 1.0 - 2.0 * k / probes
    phi = np.pi * (1.0 + 5 ** 0.5) * k
    rho = np.sqrt(1.0 - z * z)
    lattice = np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])
    dist = cKDTree(directions).query(lattice)[0]
    return float(np.mean(dist <= reach * np.sqrt(4.0 * np.pi / n)))


def folded_share(positions: np.ndarray, normals: np.ndarray) -> float:
    """Share of particles whose normal faces the centroid, n . (x - c) < 0: 0 for a sheet
    star-shaped about its centroid (a sphere, an ellipsoid), the walls of the folds
    otherwise (the scanned bunny 0.11, the MNI brain 0.17, anatomical.nii 0.53).

    Args:
        positions: (N, 3).
        normals: (N, 3) unit normals.
    """
    if positions.shape[0] == 0:
        return 0.0
    return float(np.mean(np.einsum("ij,ij->i", normals, positions - positions.mean(axis=0)) < 0.0))


def spherical_correspond(source: ParticleSystem, destination: ParticleSystem,
                         source_positions: np.ndarray | None = None, rounds: int = ROUNDS,
                         min_coverage: float = MorphParams.spherical_coverage) -> Correspondence | None:
    """The nearest-particle map between the spherical images of two sheets.

    Every destination particle joins the set of the source particle whose direction on
    the sphere is nearest its own (``nearest_correspond`` on the images, each image
    normal radial, turned in where its piece faces in), unless they face opposite ways
    (a cavity's wall facing in): it stays unmatched for births and fill. A source
    particle nearest to none is an orphan (§4.2.3). Sweep lines are taken in
    the planes of the destination sets' true mean normals.

    Args:
        source, destination: the systems (source in the macro-aligned frame, or
            ``source_positions`` given).
        source_positions: (Ns, 3) positions to use instead of source.positions.
        rounds: smoothing steps of each image (:func:`spherical_image`).
        min_coverage: the least :func:`coverage` both images must reach.

    Returns:
        Correspondence, or None when a system's largest piece holds less than
        :data:`ONE_SHEET` of it or an image covers less than ``min_coverage`` of the
        sphere (not one sheet of genus 0).
    """
    if not isinstance(source, ParticleSystem) or not isinstance(destination, ParticleSystem):
        raise ValidationError("spherical_correspond needs two ParticleSystems")
    if source.n == 0 or destination.n == 0:
        raise ValidationError("cannot correspond an empty system")
    sp = source.positions if source_positions is None else np.asarray(source_positions, dtype=np.float64)
    for pos, sizes in ((sp, source.sizes), (destination.positions, destination.sizes)):
        if np.bincount(components(pos, sizes)).max() < ONE_SHEET * pos.shape[0]:
            return None
    us, fs = spherical_image(sp, source.normals, source.sizes, rounds)
    ud, fd = spherical_image(destination.positions, destination.normals, destination.sizes, rounds)
    if min(coverage(us), coverage(ud)) < min_coverage:
        return None
    s_img = source.copy()
    s_img.positions, s_img.normals = us, us * fs[:, None]
    d_img = destination.copy()
    d_img.positions, d_img.normals = ud, ud * fd[:, None]
    return nearest_correspond(s_img, d_img)


def uneven_sizes(system: ParticleSystem) -> bool:
    """Whether the system's sizes vary (not ``correspond.one_size``: a heterogeneous
    merge, §7.1, spans 1-3.2)."""
    return system.n > 0 and not one_size(*system.size_range())


def _nearest(source: ParticleSystem, destination: ParticleSystem) -> Correspondence:
    """The nearest map of a morph: from the source's positions moment-matched to the
    destination's where the matching stretch is anisotropic
    (``correspond.moment_matched``, ``MOMENT_ANISOTROPY``)."""
    return nearest_correspond(source, destination, moment_matched(
        source.positions, destination.positions, min_anisotropy=MOMENT_ANISOTROPY))


def particle_map(source: ParticleSystem, destination: ParticleSystem, params,
                 seeds=None) -> tuple[Correspondence, str]:
    """The morph's map (§4.2.1-4.2.3 and beyond): which one, and the map itself.

    ``params.correspondence`` 'wedge', 'nearest' and 'spherical' ask for those maps (the
    user's seed pairs: the wedge growth from them). 'auto' takes:

    - the spherical map between two folded sheets (:func:`folded_share` of both over
      ``params.spherical_folded``), each one piece whose image covers
      ``params.spherical_coverage`` of the sphere;
    - else the wedge growth from automatic seeds, or the nearest map where the growth
      leaves more than ``params.auto_unmatched`` of the destination unmatched: where one
      side is star-shaped the maps of §4.2 keep the sheet (README "Real shapes"); the
      nearest map at once where either side's sizes vary (:func:`uneven_sizes`: the
      growth matches counts, not areas);
    - but the spherical map for a folded source whose map above would pull more than
      ``params.tear_slowdown`` of its neighbour pairs apart in its first step
      (``pace.first_step_tearing``), if both sheets have one: the scanned bunny onto a
      sphere (2.8 % of its pairs) opened along the wedge map's seams into holes (18.9 %
      of a frame's pixels seen from behind at worst; 8.5 % through the spherical map);
      the MNI brain onto a sphere (0.7 %) keeps its map.

    Args:
        source: the source in the macro-aligned frame.
        destination: the destination.
        params: MorphParams.
        seeds: the user's seed pairs (given, the wedge growth runs from them).

    Returns:
        (Correspondence, 'wedge', 'nearest' or 'spherical').

    Raises:
        ValidationError: 'spherical' asked for and the systems are not two such sheets.
    """
    from .pace import first_step_tearing
    from .passes import destination_sets

    mode = params.correspondence
    if seeds is None and mode == "nearest":
        return _nearest(source, destination), "nearest"
    auto = seeds is None and mode == "auto"
    source_folded = folded_share(source.positions, source.normals) > params.spherical_folded
    tried = False
    if seeds is None and (mode == "spherical" or (
            auto and source_folded
            and folded_share(destination.positions, destination.normals) > params.spherical_folded)):
        c = spherical_correspond(source, destination, min_coverage=params.spherical_coverage)
        if c is not None:
            return c, "spherical"
        if mode == "spherical":
            raise ValidationError(
                "correspondence='spherical' needs two sheets, each one piece (its largest "
                f"piece {ONE_SHEET:.0%} of it) whose spherical image covers "
                f"{params.spherical_coverage:.0%} of the sphere (genus 0); these are not: "
                "use correspondence='nearest' or 'auto'")
        tried = True
    if auto and (uneven_sizes(source) or uneven_sizes(destination)):
        # the wedge growth matches particle for particle, so where one side's sizes vary
        # it matches counts, not areas (sphere -> the merged bone by it: 13.5 % loose at
        # worst, the sheet down to a fifth of its count; by the nearest map 0.2 %)
        c, chosen = _nearest(source, destination), "nearest"
    else:
        c = correspond(source, destination, auto_seeds(source, destination) if seeds is None else seeds,
                       wedges=params.wedges, neighbor_r=params.neighbor_r)
        chosen = "wedge"
        if auto and float(np.mean(c.dst_pair < 0)) > params.auto_unmatched:
            c, chosen = _nearest(source, destination), "nearest"
    if auto and source_folded and not tried:
        stacked = np.column_stack([destination.positions, destination.normals, destination.sizes])
        _, center, _, _ = destination_sets(c.dst_pair, stacked, c.n_pairs)
        if first_step_tearing(source, c.src_pair, center, params) > params.tear_slowdown:
            unfolded = spherical_correspond(source, destination,
                                            min_coverage=params.spherical_coverage)
            if unfolded is not None:
                return unfolded, "spherical"
    return c, chosen
