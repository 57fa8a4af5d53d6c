"""Numba z-buffer kernels: oriented octagonal discs and triangles, in camera space.

Camera space is x right, y up, z depth (forward). The depth buffer holds camera-space
z, so discs and triangles share one buffer whatever the projection. A pixel (i, j)
samples its center (i + 0.5, j + 0.5); row 0 is the top of the image.

Work is split into horizontal strips of rows; every item is binned into the strips
its bounding box touches and each strip is drawn by one thread, so no two threads
ever write the same pixel and the result does not depend on the thread count.
Within a strip items are drawn in index order and a fragment wins only if strictly
nearer, so ties go to the lower index.

Discs are drawn exactly, not as triangle fans: each pixel's ray is intersected with
the disc's plane and the hit point is tested against the octagon in the disc's own
tangent frame (thesis §8.0: "an oriented octagonal planar disc"; §10 suggests six
triangles per octagon, which covers the same area).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

KIND_NONE = 0
"""Index-buffer kind of an empty pixel."""
KIND_DISC = 1
"""Index-buffer kind of a pixel covered by a particle disc."""
KIND_TRIANGLE = 2
"""Index-buffer kind of a pixel covered by a mesh triangle."""

STRIP_ROWS = 8
"""Rows per strip: the unit of parallel work."""

_SQRT2 = float(np.sqrt(2.0))


@njit(cache=True)
def bin_rows(y0, y1, strip_rows, n_strips):
    """Counting sort of items into row strips.

    Args:
        y0: (N,) int64 first row of each item's box (clipped to the image).
        y1: (N,) int64 one past its last row; items with y1 <= y0 are skipped.
        strip_rows: rows per strip.
        n_strips: number of strips.

    Returns:
        (offsets (n_strips+1,), ids (M,)): the items of strip s are
        ids[offsets[s]:offsets[s+1]], in increasing index order.
    """
    counts = np.zeros(n_strips + 1, np.int64)
    for i in range(y0.shape[0]):
        if y1[i] > y0[i]:
            for s in range(y0[i] // strip_rows, (y1[i] - 1) // strip_rows + 1):
                counts[s + 1] += 1
    offsets = np.cumsum(counts)
    fill = offsets[:-1].copy()
    ids = np.empty(offsets[-1], np.int64)
    for i in range(y0.shape[0]):
        if y1[i] > y0[i]:
            for s in range(y0[i] // strip_rows, (y1[i] - 1) // strip_rows + 1):
                ids[fill[s]] = i
                fill[s] += 1
    return offsets, ids


@njit(parallel=True, cache=True)
def raster_discs(color, depth, kind, index, offsets, ids, strip_rows, box,
                 centers, normals, t1, t2, apothem, rgb, perspective, cx, cy, f, near):
    """Draw octagonal discs into the buffers with a depth test.

    Args:
        color: (H, W, 3) float32 color buffer, written where a disc wins.
        depth: (H, W) float64 camera-space z buffer (+inf where empty).
        kind: (H, W) int8 kind buffer (KIND_DISC written).
        index: (H, W) int32 item index buffer.
        offsets, ids: strip bins from ``bin_rows``.
        strip_rows: rows per strip.
        box: (N, 4) int64 pixel box x0, x1, y0, y1 (half-open) of each disc.
        centers: (N, 3) camera-space centers.
        normals: (N, 3) camera-space unit normals.
        t1, t2: (N, 3) camera-space unit tangents: the octagon's own axes.
        apothem: (N,) center-to-side distance of each octagon (world units).
        rgb: (N, 3) float32 shaded color of the side each disc shows.
        perspective: True for a pinhole at the origin, False for rays along +z.
        cx, cy: principal point in pixels (width/2, height/2).
        f: focal length in pixels (perspective) or pixels per world unit (orthographic).
        near: nearest depth drawn.
    """
    h = depth.shape[0]
    n_strips = offsets.shape[0] - 1
    for s in prange(n_strips):
        r0 = s * strip_rows
        r1 = min(h, r0 + strip_rows)
        for k in range(offsets[s], offsets[s + 1]):
            i = ids[k]
            ya = max(box[i, 2], r0)
            yb = min(box[i, 3], r1)
            nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
            c0, c1, c2 = centers[i, 0], centers[i, 1], centers[i, 2]
            a = apothem[i]
            a2 = a * _SQRT2
            for py in range(ya, yb):
                sy = -(py + 0.5 - cy) / f
                for px in range(box[i, 0], box[i, 1]):
                    sx = (px + 0.5 - cx) / f
                    if perspective:
                        ox, oy = 0.0, 0.0
                        dx, dy = sx, sy
                    else:
                        ox, oy = sx, sy
                        dx, dy = 0.0, 0.0
                    den = nx * dx + ny * dy + nz
                    if abs(den) < 1e-12:
                        continue
                    t = (nx * (c0 - ox) + ny * (c1 - oy) + nz * c2) / den
                    if t < near or t >= depth[py, px]:
                        continue
                    qx = ox + t * dx - c0
                    qy = oy + t * dy - c1
                    qz = t - c2
                    u = qx * t1[i, 0] + qy * t1[i, 1] + qz * t1[i, 2]
                    v = qx * t2[i, 0] + qy * t2[i, 1] + qz * t2[i, 2]
                    au, av = abs(u), abs(v)
                    if au > a or av > a or au + av > a2:
                        continue
                    depth[py, px] = t
                    color[py, px, 0] = rgb[i, 0]
                    color[py, px, 1] = rgb[i, 1]
                    color[py, px, 2] = rgb[i, 2]
                    kind[py, px] = 1
                    index[py, px] = i


@njit(parallel=True, cache=True)
def raster_triangles(color, depth, kind, index, offsets, ids, strip_rows, box,
                     sx, sy, sz, vnormals, front, albedo_front, albedo_back,
                     light, ambient, diffuse, fill, wire, wire_rgb, wire_half, background,
                     perspective, near):
    """Draw triangles into the buffers with a depth test, shaded and/or as wireframe.

    Args:
        color, depth, kind, index, offsets, ids, strip_rows: as in ``raster_discs``.
        box: (T, 4) int64 pixel box x0, x1, y0, y1 (half-open) of each triangle.
        sx, sy: (T, 3) screen coordinates of the corners, pixels.
        sz: (T, 3) camera-space depth of the corners.
        vnormals: (T, 3, 3) camera-space unit normal at each corner (the face normal
            thrice for flat shading), flipped to the side the camera sees.
        front: (T,) bool, True where the camera sees the triangle's front side.
        albedo_front, albedo_back: (T, 3) float32 colors of the two sides.
        light: (3,) unit direction towards the light, camera space.
        ambient, diffuse: shading weights.
        fill: shade the interior (else it takes the background color but still hides
            what is behind it: hidden-line wireframe).
        wire: draw edges.
        wire_rgb: (3,) float32 edge color.
        wire_half: half the edge width, pixels.
        background: (3,) float32 background color.
        perspective: interpolate depth and normals perspective-correctly.
        near: nearest depth drawn.
    """
    h = depth.shape[0]
    n_strips = offsets.shape[0] - 1
    for s in prange(n_strips):
        r0 = s * strip_rows
        r1 = min(h, r0 + strip_rows)
        for k in range(offsets[s], offsets[s + 1]):
            i = ids[k]
            x0, y0, x1, y1, x2, y2 = sx[i, 0], sy[i, 0], sx[i, 1], sy[i, 1], sx[i, 2], sy[i, 2]
            area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
            if abs(area) < 1e-12:
                continue
            inv = 1.0 / area
            l0 = np.sqrt((x2 - x1) ** 2 + (y2 - y1) ** 2)
            l1 = np.sqrt((x0 - x2) ** 2 + (y0 - y2) ** 2)
            l2 = np.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
            z0, z1, z2 = sz[i, 0], sz[i, 1], sz[i, 2]
            ya = max(box[i, 2], r0)
            yb = min(box[i, 3], r1)
            for py in range(ya, yb):
                qy = py + 0.5
                for px in range(box[i, 0], box[i, 1]):
                    qx = px + 0.5
                    # signed areas opposite each corner, normalised: screen barycentrics
                    e0 = ((x2 - x1) * (qy - y1) - (y2 - y1) * (qx - x1)) * inv
                    e1 = ((x0 - x2) * (qy - y2) - (y0 - y2) * (qx - x2)) * inv
                    e2 = 1.0 - e0 - e1
                    if e0 < 0.0 or e1 < 0.0 or e2 < 0.0:
                        continue
                    if perspective:
                        w0, w1, w2 = e0 / z0, e1 / z1, e2 / z2
                        zs = 1.0 / (w0 + w1 + w2)
                        w0 *= zs
                        w1 *= zs
                        w2 *= zs
                    else:
                        w0, w1, w2 = e0, e1, e2
                        zs = e0 * z0 + e1 * z1 + e2 * z2
                    if zs < near or zs >= depth[py, px]:
                        continue
                    depth[py, px] = zs
                    kind[py, px] = 2
                    index[py, px] = i
                    # distance to the nearest edge in pixels: barycentric x altitude
                    dmin = min(e0 * abs(area) / l0, e1 * abs(area) / l1, e2 * abs(area) / l2)
                    if wire and dmin <= wire_half:
                        for c in range(3):
                            color[py, px, c] = wire_rgb[c]
                        continue
                    if not fill:
                        for c in range(3):
                            color[py, px, c] = background[c]
                        continue
                    nx = w0 * vnormals[i, 0, 0] + w1 * vnormals[i, 1, 0] + w2 * vnormals[i, 2, 0]
                    ny = w0 * vnormals[i, 0, 1] + w1 * vnormals[i, 1, 1] + w2 * vnormals[i, 2, 1]
                    nz = w0 * vnormals[i, 0, 2] + w1 * vnormals[i, 1, 2] + w2 * vnormals[i, 2, 2]
                    nn = np.sqrt(nx * nx + ny * ny + nz * nz)
                    lam = 0.0
                    if nn > 1e-12:
                        lam = (nx * light[0] + ny * light[1] + nz * light[2]) / nn
                    shade = ambient + diffuse * max(lam, 0.0)
                    for c in range(3):
                        alb = albedo_front[i, c] if front[i] else albedo_back[i, c]
                        color[py, px, c] = min(1.0, alb * shade)
