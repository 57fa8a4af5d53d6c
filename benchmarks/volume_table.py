"""Heterogeneous sampling of real data (thesis §7.2, issue 16): reduction and coverage.

Each row samples one real volume or scanned mesh twice, homogeneous and heterogeneous
(the same size and settling iterations K), and judges the heterogeneous system against
the homogeneous one with :func:`surfels.coverage.coverage`: a homogeneous particle is
covered when it lies on a heterogeneous disc (lateral <= 1.16 rad, off the plane
<= 0.5 r(1,1)). Columns: the counts and reduction, the size range, the coverage right
after the merge and after settling, the largest distance of a heterogeneous centre to
the homogeneous surface (tangent plane of the nearest homogeneous particle, in r(1,1)),
the largest size ratio between touching particles, and the time.

Data (nothing downloaded, see surfels/datasets.py): nibabel's ``anatomical.nii``
(33 x 41 x 25, 2 mm), nilearn's MNI152 brain at 2 and 1 mm (iso 0.5, the outer brain
surface) and pymeshlab's scanned bunny (open at its base), bone and cow.

Run:  NUMBA_NUM_THREADS=1 python benchmarks/volume_table.py [--rows anatomical,mni2]
      [--iterations 20] [--thresholds 0.25] [--free] [--thesis]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import surfels
from surfels import datasets
from surfels.coverage import coverage
from surfels.hetero import Rules, heterogenize_groups, touching_size_ratio
from surfels.volume import normalize_scale


@dataclasses.dataclass(frozen=True)
class Row:
    """One data set of the table: ``load()`` gives a Volume or a trimesh, sampled at
    ``size`` (voxels for volumes, mesh units for meshes) and ``iso``."""

    name: str
    kind: str
    size: float
    iso: float | None = None

    def load(self):
        if self.name == "anatomical":
            return surfels.read_volume(datasets.anatomical())
        if self.name.startswith("mni"):
            return datasets.mni_brain(resolution=float(self.name[3:]))
        return surfels.read_mesh(datasets.scanned_mesh(self.name))


ROWS = {
    "anatomical": Row("anatomical", "volume", 0.5),
    "mni2": Row("mni2", "volume", 1.0, 0.5),
    "mni1": Row("mni1", "volume", 1.0, 0.5),
    "bunny": Row("bunny", "mesh", 0.15),
    "bone": Row("bone", "mesh", 0.008),
    "cow": Row("cow", "mesh", 0.015),
}


def sample(row: Row, data, hetero, iterations, attach, keep_coverage, rules):
    if row.kind == "volume":
        return surfels.sample_volume(data, size=row.size, hetero=hetero, iterations=iterations,
                                     iso=row.iso, attach=attach, keep_coverage=keep_coverage,
                                     rules=rules)
    return surfels.sample_mesh(data, size=row.size, hetero=hetero, iterations=iterations,
                               attach=attach, keep_coverage=keep_coverage, rules=rules)


def measure(row: Row, threshold: float, iterations: int, attach: bool = True,
            keep_coverage: bool = True, rules: dict | None = None) -> dict:
    """Homogeneous and heterogeneous sampling of one row and the figures of the table."""
    data = row.load()
    t0 = time.perf_counter()
    homo = sample(row, data, None, iterations, attach, keep_coverage, rules)
    t_h = time.perf_counter() - t0
    t0 = time.perf_counter()
    het = sample(row, data, threshold, iterations, attach, keep_coverage, rules)
    t = time.perf_counter() - t0
    merged, _ = heterogenize_groups(homo, threshold, **(rules or {}))   # before settling
    normalize_scale(merged)
    after = coverage(homo, het)
    return {"row": row, "threshold": threshold, "homogeneous": homo.n, "heterogeneous": het.n,
            "sizes": (float(het.sizes.min()), float(het.sizes.max())),
            "merge coverage": coverage(homo, merged).fraction, "coverage": after.fraction,
            "max centre distance": after.max_centre_distance,
            "max touching ratio": touching_size_ratio(het), "time": t, "time homogeneous": t_h}


def format_row(m: dict) -> str:
    r = m["row"]
    unit = "vox" if r.kind == "volume" else ""
    return (f"| {r.name} | {r.size:g}{unit} | {m['threshold']:g} | {m['homogeneous']} | "
            f"{m['heterogeneous']} | {m['homogeneous'] / m['heterogeneous']:.2f}x | "
            f"{m['sizes'][0]:.0f}-{m['sizes'][1]:.1f} | {100 * m['merge coverage']:.2f} % | "
            f"{100 * m['coverage']:.2f} % | {m['max centre distance']:.2f} | "
            f"{m['max touching ratio']:.2f} | {m['time']:.1f} ({m['time homogeneous']:.1f}) |")


HEADER = ("| data | size | threshold | homogeneous | heterogeneous | reduction | sizes | "
          "covered after merge | covered after settling | centre off surface, max (r11) | "
          "touching size ratio, max | time s (homog.) |\n"
          "|---|---:|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", default="anatomical,mni2,mni1,bunny,bone,cow",
                    help=f"comma-separated rows of {', '.join(ROWS)}")
    ap.add_argument("--iterations", type=int, default=20, help="settling iterations K")
    ap.add_argument("--thresholds", default="0.25", help="comma-separated thresholds")
    ap.add_argument("--free", action="store_true",
                    help="settle without the surface constraint (the thesis' free smoothing)")
    ap.add_argument("--no-keep", action="store_true",
                    help="settle the heterogeneous system without the coverage constraint")
    ap.add_argument("--thesis", action="store_true",
                    help="§7.1 as written: no coverage, flatness or grading test "
                         "(implies --no-keep)")
    args = ap.parse_args()
    rules = dataclasses.asdict(Rules.thesis()) if args.thesis else None
    keep = not (args.no_keep or args.thesis)
    print(f"K = {args.iterations}, {'free settling' if args.free else 'settling on the surface'}"
          f", {'coverage kept while settling' if keep else 'no coverage constraint'}, "
          f"{'thesis rules' if args.thesis else 'default rules'}\n")
    print(HEADER, flush=True)
    for name in args.rows.split(","):
        for thr in (float(x) for x in args.thresholds.split(",")):
            m = measure(ROWS[name], thr, args.iterations, attach=not args.free,
                        keep_coverage=keep, rules=rules)
            print(format_row(m), flush=True)


if __name__ == "__main__":
    main()
