"""Params: every physical constant of the particle system (thesis §5.1–5.3).

Lennard-Jones with sizes (EQ 25–31):

    phi_LJ(r) = B (k/r)^n - A (k/r)^m,   k = (s_a + s_b) / 2

We fix the exponents n = 12, m = 6 (the classic pair) and a well depth
``lj_depth`` = 1, and derive A and B so that the minimum sits at
r(1,1) = sqrt(3) = 1.73205 for k = 1 (EQ 27: r = (nB / mA)^(1/(n-m))):

    B = depth * m * r11^n / (n - m) = 729,   A = depth * n * r11^m / (n - m) = 54

so phi_LJ(r11 k) = -depth for every pair of sizes.

The thesis gives no weights. Ours were chosen by measuring settled shapes (sphere of
radius 10, torus 8/3, jittered sheet, 1500 steps): co-normality and co-planarity give
the sheet its bending stiffness but also pull a torus toward the Clifford ratio
(they integrate to a Willmore-like energy), while co-circularity is neutral for every
sphere and cylinder. c_P = 2, c_N = 0.2, c_C = 4 kept the sphere's radial spread at
2.4 % of its radius and the torus tube within 15 % (all ones: 2.8 % and 27 %).

The orientation potentials (EQ 8–10) use the size-normalised drop-off
psi(r) = exp(-(r/k)^2 / (2 sigma^2)) (EQ 11, 33).

Every field is checked against ``RANGES`` (dt in (0, 0.1], weights in [0, 1e4], sigma in
[0.05, 20], cutoff in [1.2, 10], ...) and two stability limits measured on settling
spheres and tori (600 steps): dt^2 x c_lj x lj_depth <= 0.025 (c_lj 10 at dt 0.05 is
stable, 15 collapses the sphere, 20 blows it up; at c_lj 1 a torus flings particles off
at dt 0.15 and a sphere at 0.2) and dt^2 x (c_p + c_n + c_c) <= 0.5 (c_c 200 at dt 0.05
is stable, 400 is not). An error names the field, its value and the allowed range.

| field        | default | meaning                                              | thesis      |
|--------------|---------|------------------------------------------------------|-------------|
| lj_n, lj_m   | 12, 6   | LJ repulsive / attractive exponents                  | EQ 25       |
| lj_depth     | 1.0     | LJ well depth; A, B follow (properties lj_a, lj_b)   | EQ 27, 31   |
| c_lj         | 1.0     | weight of Lennard-Jones                              | EQ 12       |
| c_p          | 2.0     | weight of co-planarity                               | EQ 8, 12    |
| c_n          | 0.2     | weight of co-normality                               | EQ 9, 12    |
| c_c          | 4.0     | weight of co-circularity                             | EQ 10, 12   |
| sigma        | 1.0     | width of psi                                          | EQ 11       |
| damping      | 2.0     | beta of the velocity-dependent damping -beta v       | EQ 14       |
| dt           | 0.05    | integration step delta                               | §5.2        |
| force_cap    | 50.0    | cap on each pair's force magnitude (no catapults)    | §5.1        |
| cutoff       | 3.0     | neighbors within cutoff * r(s_a, s_b)                | §5.2        |
| skin         | 0.5     | neighbor-list skin (length units)                    | §5.5        |
| heat_radius  | 2.0     | heat spreads to neighbors within this * r(1,1) * s    | §5.2 end    |
| precision    | "double"| "mixed": float32 pair arithmetic, float64 sums/steps |             |
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

from .errors import ValidationError


RANGES: dict[str, tuple[float, bool, float]] = {
    # name: (low, low excluded, high): where the physics and the kernels are sound
    "lj_n": (0.0, True, 64.0), "lj_m": (0.0, True, 32.0), "lj_depth": (0.0, True, 1e4),
    "c_lj": (0.0, False, 1e4), "c_p": (0.0, False, 1e4), "c_n": (0.0, False, 1e4),
    "c_c": (0.0, False, 1e4), "sigma": (0.05, False, 20.0), "damping": (0.0, False, 1e4),
    "dt": (0.0, True, 0.1), "force_cap": (0.0, True, 1e12), "cutoff": (1.2, False, 10.0),
    "skin": (0.0, False, 10.0), "heat_radius": (0.0, False, 100.0),
}
"""Allowed range of every field: (low, whether low itself is excluded, high included)."""
PRECISIONS = ("double", "mixed")
"""Values of ``Params.precision``."""
LJ_STABILITY = 0.025
"""Largest dt^2 x c_lj x lj_depth: beyond, the LJ stiffness makes the step unstable."""
ORIENTATION_STABILITY = 0.5
"""Largest dt^2 x (c_p + c_n + c_c): beyond, the orientation stiffness does."""


@dataclass(frozen=True)
class Params:
    """Physical constants; see the module docstring for the table."""

    lj_n: float = 12.0
    """LJ repulsive exponent n (EQ 25)."""
    lj_m: float = 6.0
    """LJ attractive exponent m (EQ 25)."""
    lj_depth: float = 1.0
    """LJ well depth: phi_LJ at the natural spacing is -lj_depth (EQ 27, 31)."""
    c_lj: float = 1.0
    """Weight c_LJ of the Lennard-Jones potential (EQ 12)."""
    c_p: float = 2.0
    """Weight c_P of co-planarity (n_i . r)^2 psi (EQ 8, 12)."""
    c_n: float = 0.2
    """Weight c_N of co-normality |n_i - n_j|^2 psi (EQ 9, 12)."""
    c_c: float = 4.0
    """Weight c_C of co-circularity ((n_i + n_j) . r)^2 psi (EQ 10, 12)."""
    sigma: float = 1.0
    """sigma_r of psi(r) = exp(-r_norm^2 / (2 sigma^2)), r_norm = r / k (EQ 11, 33)."""
    damping: float = 2.0
    """beta of the damping term -beta v on positions and normals (EQ 14)."""
    dt: float = 0.05
    """Integration step delta of v += a delta, p += v delta (§5.2)."""
    force_cap: float = 50.0
    """Largest magnitude of one pair's positional force (§5.1: limit the catapult)."""
    cutoff: float = 3.0
    """Neighbors interact within cutoff * r(s_a, s_b) (§5.2: "some constant (e.g. 3.0)")."""
    skin: float = 0.5
    """Extra distance stored in the neighbor list; rebuilt when a particle moved skin/2 (§5.5)."""
    heat_radius: float = 2.0
    """Heating a particle also heats neighbors within heat_radius * r(s, s) (§5.2 end)."""
    precision: str = "double"
    """Arithmetic of the pair kernel: "double" (float64 throughout, every published figure)
    or "mixed" (each pair's energy and forces in float32, as GPU MD codes and LAMMPS'
    KOKKOS/INTEL packages do; their sums, the energy and the integration in float64)."""

    def __post_init__(self):
        if not isinstance(self.precision, str) or self.precision not in PRECISIONS:
            raise ValidationError(f"Params.precision must be one of {', '.join(PRECISIONS)}, "
                                  f"got {self.precision!r}")
        for f in fields(self):
            if f.name == "precision":
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValidationError(f"Params.{f.name} must be a finite number, got {v!r}")
        for name, (lo, lo_open, hi) in RANGES.items():
            v = getattr(self, name)
            if (v <= lo if lo_open else v < lo) or v > hi:
                raise ValidationError(f"Params.{name} = {v:g} is out of range: allowed "
                                      f"{'(' if lo_open else '['}{lo:g}, {hi:g}]")
        if self.lj_n <= self.lj_m:
            raise ValidationError(f"Params.lj_n ({self.lj_n:g}) must exceed lj_m ({self.lj_m:g})")
        stiff = self.dt ** 2 * self.c_lj * self.lj_depth
        if stiff > LJ_STABILITY * (1 + 1e-9):
            raise ValidationError(
                f"Params: dt^2 x c_lj x lj_depth = {stiff:.3g} exceeds {LJ_STABILITY:g}, where the "
                f"integration blows up (dt = {self.dt:g}, c_lj = {self.c_lj:g}, lj_depth = "
                f"{self.lj_depth:g}); use dt <= {math.sqrt(LJ_STABILITY / (self.c_lj * self.lj_depth)):.3g}")
        stiff = self.dt ** 2 * (self.c_p + self.c_n + self.c_c)
        if stiff > ORIENTATION_STABILITY * (1 + 1e-9):
            raise ValidationError(
                f"Params: dt^2 x (c_p + c_n + c_c) = {stiff:.3g} exceeds {ORIENTATION_STABILITY:g}, "
                f"where the integration blows up (dt = {self.dt:g}); use dt <= "
                f"{math.sqrt(ORIENTATION_STABILITY / (self.c_p + self.c_n + self.c_c)):.3g} or "
                "smaller weights")

    @property
    def r11(self) -> float:
        """Natural spacing of two size-1 particles, sqrt(3) (EQ 27)."""
        return math.sqrt(3.0)

    @property
    def lj_b(self) -> float:
        """B of EQ 25, chosen so the minimum sits at r11 with depth lj_depth."""
        return self.lj_depth * self.lj_m * self.r11 ** self.lj_n / (self.lj_n - self.lj_m)

    @property
    def lj_a(self) -> float:
        """A of EQ 25, chosen so the minimum sits at r11 with depth lj_depth."""
        return self.lj_depth * self.lj_n * self.r11 ** self.lj_m / (self.lj_n - self.lj_m)

    def replace(self, **changes) -> "Params":
        """A copy with some fields changed (validated)."""
        names = {f.name for f in fields(self)}
        unknown = set(changes) - names
        if unknown:
            raise ValidationError(f"unknown Params field(s): {', '.join(sorted(unknown))}; "
                                  f"known: {', '.join(sorted(names))}")
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """Fields as a plain dict."""
        return asdict(self)
