"""numpy references for the compiled morph passes' tests (tests/morph/test_passes.py,
test_micro.py): the forms the kernels replaced, bit for bit."""

import numpy as np

from surfels.morph.graph import set_means


def unit_rows_numpy(v):
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), v)


def morph_forces_numpy(positions, normals, pair_of, dst_center, dst_normal, eps, gain, max_step):
    """``micro.morph_forces`` as it was written in numpy, the facing-away turn included."""
    eps_normal = min(eps, 1.0)
    cnt, src_c = set_means(pair_of, positions, dst_center.shape[0])
    _, src_n = set_means(pair_of, normals, dst_center.shape[0])
    src_n = unit_rows_numpy(src_n)
    dc = dst_center - src_c
    dn = dst_normal - src_n
    resid = np.linalg.norm(dc, axis=1)
    resid[cnt == 0] = np.nan
    f = np.zeros_like(positions)
    g = np.zeros_like(normals)
    ok = pair_of >= 0
    k = pair_of[ok]
    step = eps * dc[k]
    ln = np.linalg.norm(step, axis=1)
    cap = max_step[ok]
    over = ln > cap
    step[over] *= (cap[over] / ln[over])[:, None]
    f[ok] = gain * step
    g[ok] = gain * eps_normal * dn[k]
    nt = dst_normal[k]
    ni = normals[ok]
    cos = np.einsum("ij,ij->i", ni, nt)
    away = cos < 0.0
    if away.any():
        ni, nt, cos = ni[away], nt[away], cos[away]
        t = nt - cos[:, None] * ni
        tl = np.linalg.norm(t, axis=1)
        ang = np.arccos(np.clip(cos, -1.0, 1.0))
        rows = np.flatnonzero(ok)[away]
        g[rows] = gain * eps_normal * (ang / tl)[:, None] * t
    return f, g, resid, src_c, src_n
