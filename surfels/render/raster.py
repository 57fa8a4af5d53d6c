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

from .._jit import twin

KIND_NONE = 0
"""Index-buffer kind of an empty pixel."""
KIND_DISC = 1
"""Index-buffer kind of a pixel covered by a particle disc."""
KIND_TRIANGLE = 2
"""Index-buffer kind of a pixel covered by a mesh triangle."""

STRIP_ROWS = 8
"""Rows per strip: the unit of parallel work."""

_SQRT2 = float(np.sqrt(2.0))

PARALLEL_PIXELS = 1 << 20
"""Buffer pixels from which the rasterizers and ``resolve`` run their parallel build
(``surfels._jit``): about a 1024x1024 buffer (a 512x512 image at 2x supersampling)."""


def _pixels(buf, *_):
    """The pixel count of an (H, W, ...) buffer, a twin's problem size."""
    return buf.shape[0] * buf.shape[1]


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


@twin(size=lambda pos, *_: pos.shape[0], cache=True)
def disc_setup(pos, nrm, circ, albedo, rot, eye, perspective, w, h, f, near, light,
               ambient, diffuse, back_color, back_mix):
    """Per-disc camera-space geometry, shaded color and pixel box, in one pass.

    Args:
        pos: (N, 3) world centers.
        nrm: (N, 3) world normals (any length > 0).
        circ: (N,) octagon circumradius, world units.
        albedo: (N, 3) front color in [0, 1].
        rot: (3, 3) world -> camera rotation (rows right, up, forward).
        eye: (3,) eye position.
        perspective: projection flag.
        w, h: image size in pixels.
        f: focal length (perspective) or pixels per unit (orthographic).
        near: nearest depth drawn; discs reaching in front of it are dropped.
        light: (3,) camera-space unit direction towards the light.
        ambient, diffuse: shading weights.
        back_color: (3,) tint of back faces; back_mix: how far they lean to it.

    Returns:
        centers, normals, t1, t2 (N, 3) camera space; apothem (N,); rgb (N, 3)
        float32 shaded color of the side the camera sees; box (N, 4) int64 pixel box
        x0, x1, y0, y1 half-open (y1 = -1 when the disc is culled).
    """
    n = pos.shape[0]
    centers = np.empty((n, 3))
    normals = np.empty((n, 3))
    t1 = np.empty((n, 3))
    t2 = np.empty((n, 3))
    apothem = np.empty(n)
    rgb = np.empty((n, 3), np.float32)
    box = np.empty((n, 4), np.int64)
    cosp8 = np.cos(np.pi / 8.0)
    for i in prange(n):
        ln = np.sqrt(nrm[i, 0] ** 2 + nrm[i, 1] ** 2 + nrm[i, 2] ** 2)
        wn0, wn1, wn2 = nrm[i, 0] / ln, nrm[i, 1] / ln, nrm[i, 2] / ln
        # tangent: cross(n, axis of n's smallest component), world space (stable)
        a0, a1, a2 = abs(wn0), abs(wn1), abs(wn2)
        if a0 <= a1 and a0 <= a2:
            u0, u1, u2 = 0.0, wn2, -wn1
        elif a1 <= a2:
            u0, u1, u2 = -wn2, 0.0, wn0
        else:
            u0, u1, u2 = wn1, -wn0, 0.0
        lu = np.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        u0, u1, u2 = u0 / lu, u1 / lu, u2 / lu
        v0 = wn1 * u2 - wn2 * u1
        v1 = wn2 * u0 - wn0 * u2
        v2 = wn0 * u1 - wn1 * u0
        d0, d1, d2 = pos[i, 0] - eye[0], pos[i, 1] - eye[1], pos[i, 2] - eye[2]
        for r in range(3):
            centers[i, r] = rot[r, 0] * d0 + rot[r, 1] * d1 + rot[r, 2] * d2
            normals[i, r] = rot[r, 0] * wn0 + rot[r, 1] * wn1 + rot[r, 2] * wn2
            t1[i, r] = rot[r, 0] * u0 + rot[r, 1] * u1 + rot[r, 2] * u2
            t2[i, r] = rot[r, 0] * v0 + rot[r, 1] * v1 + rot[r, 2] * v2
        apothem[i] = circ[i] * cosp8
        # the side seen is constant over a planar disc
        if perspective:
            facing = (normals[i, 0] * centers[i, 0] + normals[i, 1] * centers[i, 1]
                      + normals[i, 2] * centers[i, 2])
        else:
            facing = normals[i, 2]
        sgn = -1.0 if facing < 0.0 else 1.0  # -1: front
        lam = -sgn * (normals[i, 0] * light[0] + normals[i, 1] * light[1]
                      + normals[i, 2] * light[2])
        shade = ambient + diffuse * max(lam, 0.0)
        for c in range(3):
            alb = albedo[i, c]
            if sgn > 0.0:
                alb = (1.0 - back_mix) * alb + back_mix * back_color[c]
            rgb[i, c] = min(1.0, alb * shade)
        # conservative box: the camera-space AABB of the circle, projected
        ex = circ[i] * np.sqrt(max(0.0, 1.0 - normals[i, 0] ** 2))
        ey = circ[i] * np.sqrt(max(0.0, 1.0 - normals[i, 1] ** 2))
        ez = circ[i] * np.sqrt(max(0.0, 1.0 - normals[i, 2] ** 2))
        cx, cy, cz = centers[i, 0], centers[i, 1], centers[i, 2]
        if perspective:
            if cz - ez <= near:
                box[i, 0], box[i, 1], box[i, 2], box[i, 3] = 0, 0, 0, -1
                continue
            zlo, zhi = cz - ez, cz + ez
            xl, xh = cx - ex, cx + ex
            yl, yh = cy - ey, cy + ey
            umin = min(xl / zlo, xl / zhi)
            umax = max(xh / zlo, xh / zhi)
            vmin = min(yl / zlo, yl / zhi)
            vmax = max(yh / zlo, yh / zhi)
            # screen x = w/2 + f x/z, row = h/2 - f y/z
            sx0, sx1 = w / 2.0 + f * umin, w / 2.0 + f * umax
            sy0, sy1 = h / 2.0 - f * vmax, h / 2.0 - f * vmin
        else:
            sx0, sx1 = w / 2.0 + f * (cx - ex), w / 2.0 + f * (cx + ex)
            sy0, sy1 = h / 2.0 - f * (cy + ey), h / 2.0 - f * (cy - ey)
        # pixels whose centers (p + 0.5) fall in [s0, s1]
        box[i, 0] = min(max(int(np.ceil(sx0 - 0.5)), 0), w)
        box[i, 1] = min(max(int(np.floor(sx1 - 0.5)) + 1, 0), w)
        box[i, 2] = min(max(int(np.ceil(sy0 - 0.5)), 0), h)
        box[i, 3] = min(max(int(np.floor(sy1 - 0.5)) + 1, 0), h)
        if box[i, 1] <= box[i, 0]:
            box[i, 3] = -1
    return centers, normals, t1, t2, apothem, rgb, box


@twin(size=lambda vertices, faces, *_: faces.shape[0], cache=True)
def triangle_setup(vertices, faces, vnormals, smooth, rot, eye, perspective, w, h, f, near):
    """Per-triangle screen corners, depths, visible-side normals and pixel boxes.

    Args:
        vertices: (V, 3) world positions.
        faces: (T, 3) int64 vertex indices (counter-clockwise seen from the front).
        vnormals: (V, 3) world vertex normals (used when ``smooth``).
        smooth: (T,) bool per face: interpolate vertex normals; else the face's own normal.
        rot, eye, perspective, w, h, f, near: as in ``disc_setup``.

    Returns:
        sx, sy (T, 3) screen coordinates; sz (T, 3) camera depth; vn (T, 3, 3)
        camera-space normals flipped to the side seen; front (T,) bool; box (T, 4)
        int64 pixel box (y1 = -1 when culled: behind the near plane or off screen).
    """
    nv = vertices.shape[0]
    cam = np.empty((nv, 3))
    for i in prange(nv):
        d0, d1, d2 = vertices[i, 0] - eye[0], vertices[i, 1] - eye[1], vertices[i, 2] - eye[2]
        for r in range(3):
            cam[i, r] = rot[r, 0] * d0 + rot[r, 1] * d1 + rot[r, 2] * d2
    t = faces.shape[0]
    sx = np.empty((t, 3))
    sy = np.empty((t, 3))
    sz = np.empty((t, 3))
    vn = np.empty((t, 3, 3))
    front = np.empty(t, np.bool_)
    box = np.empty((t, 4), np.int64)
    for k in prange(t):
        a, b, c = faces[k, 0], faces[k, 1], faces[k, 2]
        # face normal from the winding, in world space (camera space is left-handed)
        e10 = vertices[b, 0] - vertices[a, 0]
        e11 = vertices[b, 1] - vertices[a, 1]
        e12 = vertices[b, 2] - vertices[a, 2]
        e20 = vertices[c, 0] - vertices[a, 0]
        e21 = vertices[c, 1] - vertices[a, 1]
        e22 = vertices[c, 2] - vertices[a, 2]
        g0 = e11 * e22 - e12 * e21
        g1 = e12 * e20 - e10 * e22
        g2 = e10 * e21 - e11 * e20
        gl = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        if gl > 0.0:
            g0, g1, g2 = g0 / gl, g1 / gl, g2 / gl
        n0 = rot[0, 0] * g0 + rot[0, 1] * g1 + rot[0, 2] * g2
        n1 = rot[1, 0] * g0 + rot[1, 1] * g1 + rot[1, 2] * g2
        n2 = rot[2, 0] * g0 + rot[2, 1] * g1 + rot[2, 2] * g2
        if perspective:
            facing = n0 * cam[a, 0] + n1 * cam[a, 1] + n2 * cam[a, 2]
        else:
            facing = n2
        front[k] = facing < 0.0
        sgn = 1.0 if facing < 0.0 else -1.0
        zmin = np.inf
        xlo, xhi, ylo, yhi = np.inf, -np.inf, np.inf, -np.inf
        for q in range(3):
            v = faces[k, q]
            z = cam[v, 2]
            sz[k, q] = z
            zmin = min(zmin, z)
            zs = max(z, near)
            if perspective:
                sx[k, q] = w / 2.0 + f * cam[v, 0] / zs
                sy[k, q] = h / 2.0 - f * cam[v, 1] / zs
            else:
                sx[k, q] = w / 2.0 + f * cam[v, 0]
                sy[k, q] = h / 2.0 - f * cam[v, 1]
            xlo, xhi = min(xlo, sx[k, q]), max(xhi, sx[k, q])
            ylo, yhi = min(ylo, sy[k, q]), max(yhi, sy[k, q])
            if smooth[k]:
                for r in range(3):
                    vn[k, q, r] = sgn * (rot[r, 0] * vnormals[v, 0] + rot[r, 1] * vnormals[v, 1]
                                         + rot[r, 2] * vnormals[v, 2])
            else:
                vn[k, q, 0], vn[k, q, 1], vn[k, q, 2] = sgn * n0, sgn * n1, sgn * n2
        # pixels whose centers (p + 0.5) fall in the triangle's screen box
        box[k, 0] = min(max(int(np.ceil(max(xlo, -1.0) - 0.5)), 0), w)
        box[k, 1] = min(max(int(np.floor(min(xhi, w + 1.0) - 0.5)) + 1, 0), w)
        box[k, 2] = min(max(int(np.ceil(max(ylo, -1.0) - 0.5)), 0), h)
        box[k, 3] = min(max(int(np.floor(min(yhi, h + 1.0) - 0.5)) + 1, 0), h)
        if zmin <= near or box[k, 1] <= box[k, 0]:
            box[k, 3] = -1
    return sx, sy, sz, vn, front, box


@njit(cache=True)
def _disc_strip(color, depth, kind, index, ids, k0, k1, r0, r1, box, centers, normals,
                t1, t2, apothem, rgb, perspective, cx, cy, f, near):
    for k in range(k0, k1):
        i = ids[k]
        ya = max(box[i, 2], r0)
        yb = min(box[i, 3], r1)
        xa, xb = box[i, 0], box[i, 1]
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        c0, c1, c2 = centers[i, 0], centers[i, 1], centers[i, 2]
        ax, ay, az = t1[i, 0], t1[i, 1], t1[i, 2]
        bx, by, bz = t2[i, 0], t2[i, 1], t2[i, 2]
        a = apothem[i]
        a2 = a * _SQRT2
        cr, cg, cb = rgb[i, 0], rgb[i, 1], rgb[i, 2]
        nc = nx * c0 + ny * c1 + nz * c2
        inv_f = 1.0 / f
        for py in range(ya, yb):
            sy = -(py + 0.5 - cy) * inv_f
            for px in range(xa, xb):
                sx = (px + 0.5 - cx) * inv_f
                # ray o + t d with d_z = 1: t is the camera-space depth
                if perspective:
                    den = nx * sx + ny * sy + nz
                    if abs(den) < 1e-12:
                        continue
                    t = nc / den
                    qx = t * sx - c0
                    qy = t * sy - c1
                else:
                    if abs(nz) < 1e-12:
                        continue
                    t = (nc - nx * sx - ny * sy) / nz
                    qx = sx - c0
                    qy = sy - c1
                if t < near or t >= depth[py, px]:
                    continue
                qz = t - c2
                u = abs(qx * ax + qy * ay + qz * az)
                v = abs(qx * bx + qy * by + qz * bz)
                if u > a or v > a or u + v > a2:
                    continue
                depth[py, px] = t
                color[py, px, 0] = cr
                color[py, px, 1] = cg
                color[py, px, 2] = cb
                kind[py, px] = 1
                index[py, px] = i


@twin(size=_pixels, min_parallel=PARALLEL_PIXELS, cache=True)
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
        _disc_strip(color, depth, kind, index, ids, offsets[s], offsets[s + 1], r0,
                    min(h, r0 + strip_rows), box, centers, normals, t1, t2, apothem, rgb,
                    perspective, cx, cy, f, near)


@twin(size=_pixels, min_parallel=PARALLEL_PIXELS, cache=True)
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


@twin(size=_pixels, min_parallel=PARALLEL_PIXELS, cache=True)
def resolve(color, ss):
    """Box-filter an (H*ss, W*ss, 3) float color buffer down to (H, W, 3) uint8."""
    h = color.shape[0] // ss
    w = color.shape[1] // ss
    out = np.empty((h, w, 3), np.uint8)
    inv = 255.0 / (ss * ss)
    if ss == 1:
        for y in prange(h):
            for x in range(w):
                for c in range(3):
                    v = min(max(color[y, x, c] * 255.0 + 0.5, 0.0), 255.0)
                    out[y, x, c] = np.uint8(v)
        return out
    for y in prange(h):
        for x in range(w):
            for c in range(3):
                acc = 0.0
                for dy in range(ss):
                    for dx in range(ss):
                        acc += color[y * ss + dy, x * ss + dx, c]
                v = acc * inv + 0.5
                out[y, x, c] = 255 if v >= 255.0 else (0 if v <= 0.0 else np.uint8(v))
    return out
