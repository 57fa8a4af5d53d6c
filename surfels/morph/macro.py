"""Macro alignment (thesis §4.1): a rigid transform that best fits source onto destination.

RIGID (§4.1.1): align the centroids and the unit vectors from each centroid towards a
chosen particle. EIGEN (§4.1.2): align the principal axes of the second-moment matrix
of the positions about the centroid (EQ 1), largest with largest, then the next; the
third is their cross product in both systems, so handedness always agrees and the
result is a proper rotation.

Signs of the axes are fixed by the third moment (skewness) of the positions along each
axis, which turns with the object, so a rotated copy yields exactly the rotation that
made it. For objects symmetric along an axis (skew ~ 0) the sign is chosen by a fixed
rule (largest component of the axis positive): deterministic, and any choice is a valid
alignment of a symmetric object.

The transform is applied incrementally over frames (§4.1.1): at fraction f the centroid
has moved by f of the translation and the object has turned by f of the rotation angle
about the same axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..system import ParticleSystem

_SKEW_TOL = 1e-6


def _positions(obj) -> np.ndarray:
    pos = obj.positions if isinstance(obj, ParticleSystem) else np.asarray(obj, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 3 or pos.shape[0] < 1:
        raise ValidationError(f"need (N, 3) positions with N >= 1, got {pos.shape}")
    return pos


def principal_axes(positions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Principal axes of the second-moment matrix about the centroid (EQ 1).

    Args:
        positions: (N, 3) points or a ParticleSystem.

    Returns:
        centroid (3,), axes (3, 3) whose *columns* are unit axes ordered by decreasing
        eigenvalue, right-handed (axes[:, 2] = axes[:, 0] x axes[:, 1]), and the
        eigenvalues (3,) in that order (length^2 units, summed over particles).
    """
    pos = _positions(positions)
    c = pos.mean(axis=0)
    x = pos - c
    m = x.T @ x
    w, v = np.linalg.eigh(m)
    order = np.argsort(w)[::-1]
    w, v = w[order], v[:, order]
    scale = max(float(np.sqrt(np.mean(np.sum(x * x, axis=1)))), 1e-300)
    for k in range(2):
        t = x @ v[:, k] / scale
        skew = float(np.mean(t ** 3))
        if abs(skew) > _SKEW_TOL:
            sign = np.sign(skew)
        else:
            sign = np.sign(v[np.argmax(np.abs(v[:, k])), k])
        v[:, k] *= sign
    v[:, 2] = np.cross(v[:, 0], v[:, 1])
    return c, v, w


@dataclass
class MacroTransform:
    """A rigid map x -> R (x - c_src) + c_dst, applied incrementally (§4.1.1).

    Attributes:
        rotation: (3, 3) proper rotation R.
        src_centroid: (3,) centroid of the source.
        dst_centroid: (3,) centroid of the destination.
    """

    rotation: np.ndarray
    src_centroid: np.ndarray
    dst_centroid: np.ndarray

    @staticmethod
    def identity(centroid=(0.0, 0.0, 0.0)) -> "MacroTransform":
        c = np.asarray(centroid, dtype=np.float64).reshape(3)
        return MacroTransform(np.eye(3), c.copy(), c.copy())

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map (N, 3) source-space points into the destination's frame."""
        return (np.asarray(points) - self.src_centroid) @ self.rotation.T + self.dst_centroid

    def partial(self, fraction: float) -> tuple[np.ndarray, np.ndarray]:
        """Rotation and centroid after ``fraction`` (0..1) of the transform.

        Returns:
            (R_f (3, 3), c_f (3,)): the object has turned by fraction of the angle about the
            axis of R and its centroid sits at c_src + fraction (c_dst - c_src).
        """
        from scipy.spatial.transform import Rotation

        f = float(np.clip(fraction, 0.0, 1.0))
        rv = Rotation.from_matrix(self.rotation).as_rotvec()
        rf = Rotation.from_rotvec(f * rv).as_matrix()
        return rf, self.src_centroid + f * (self.dst_centroid - self.src_centroid)

    def display(self, points: np.ndarray, fraction: float) -> np.ndarray:
        """Points of the aligned (destination) frame shown at ``fraction`` of the macro morph.

        The micro morph runs in the aligned frame; frame i is shown after i/n of the
        macro transform (§4.0: "the i-th step model in the micro morph in the i-th
        position of the macro transformation"). fraction = 1 is the identity.
        """
        rf, cf = self.partial(fraction)
        return (np.asarray(points) - self.dst_centroid) @ (rf @ self.rotation.T).T + cf

    def display_vectors(self, vectors: np.ndarray, fraction: float) -> np.ndarray:
        """Directions (normals) of the aligned frame shown at ``fraction``."""
        rf, _ = self.partial(fraction)
        return np.asarray(vectors) @ (rf @ self.rotation.T).T

    @property
    def angle_deg(self) -> float:
        """Rotation angle of R in degrees."""
        return float(np.degrees(np.arccos(np.clip((np.trace(self.rotation) - 1) / 2, -1, 1))))


def eigen_align(source, destination) -> MacroTransform:
    """EIGEN macro alignment (§4.1.2).

    Args:
        source, destination: ParticleSystems or (N, 3) position arrays.

    Returns:
        MacroTransform whose rotation maps the source's principal axes (largest, next,
        their cross product) onto the destination's. For a destination that is a rotated
        and translated copy of the source, it is that rotation (to rounding).
    """
    cs, es, _ = principal_axes(source)
    cd, ed, _ = principal_axes(destination)
    return MacroTransform(ed @ es.T, cs, cd)


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    u = u / np.linalg.norm(u)
    v = v / np.linalg.norm(v)
    axis = np.cross(u, v)
    s, c = np.linalg.norm(axis), float(np.dot(u, v))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(u, np.eye(3)[np.argmin(np.abs(u))])
        perp /= np.linalg.norm(perp)
        return 2 * np.outer(perp, perp) - np.eye(3)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def rigid_align(source, destination, source_particle: int, destination_particle: int) -> MacroTransform:
    """RIGID macro alignment (§4.1.1): centroid -> chosen-particle vectors.

    Args:
        source, destination: ParticleSystems or (N, 3) positions.
        source_particle, destination_particle: 0-based indices of the chosen particles.

    Returns:
        MacroTransform with the smallest rotation taking the source's unit vector from its
        centroid to its chosen particle onto the destination's.
    """
    ps, pd = _positions(source), _positions(destination)
    for name, i, n in (("source", source_particle, len(ps)), ("destination", destination_particle, len(pd))):
        if int(i) != i or not 0 <= i < n:
            raise ValidationError(f"{name} particle index {i} out of range 0..{n - 1}")
    cs, cd = ps.mean(axis=0), pd.mean(axis=0)
    u, v = ps[int(source_particle)] - cs, pd[int(destination_particle)] - cd
    if np.linalg.norm(u) < 1e-12 or np.linalg.norm(v) < 1e-12:
        raise ValidationError("a chosen particle sits at its system's centroid: pick another one")
    return MacroTransform(_rotation_between(u, v), cs, cd)
