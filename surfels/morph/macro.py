"""Macro alignment (thesis §4.1): a rigid transform that best fits source onto destination.

RIGID (§4.1.1): align the centroids and the unit vectors from each centroid towards a
chosen particle. EIGEN (§4.1.2): align the principal axes of the second-moment matrix
of the positions about the centroid (EQ 1), largest with largest, then the next; the
third is their cross product in both systems, so handedness always agrees and the
result is a proper rotation.

An axis' sign is not given by the eigenvectors. Aligning the axes leaves four proper
rotations (flip the first two axes' signs in pairs; the third follows as their cross
product), and ``eigen_align`` takes the one whose rotated source lies closest to the
destination: the symmetric mean nearest-neighbour distance, on up to 2,000 points of
each. Where two choices fit within 1 %, the third moment (skewness) along each axis
decides (else the smaller turn), which turns with the object, so a rotated copy yields exactly the rotation
that made it; for objects symmetric along an axis (skew ~ 0) a fixed rule (largest
component of the axis positive) keeps it deterministic. The result is always a proper
rotation (det +1). A destination that is a mirror image of the source is reported:
``MacroTransform.mirrored`` is True (and ``note`` says so) when a reflection would fit
much better than every rotation; no rotation can undo a mirror, so the micro morph
does the rest.

The transform is applied incrementally (§4.1.1, §4.0): at fraction f the centroid has
moved by f of the translation and the object has turned by f of the rotation angle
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
    residual: float = float("nan")
    """Symmetric mean nearest-neighbour distance of the aligned source to the destination
    (length units; nan when not measured)."""
    mirrored: bool = False
    """True when the destination looks like a mirror image of the source (a reflection
    fits far better than any rotation); the rotation is still proper."""
    note: str = ""
    """What the alignment found worth saying (a mirror image, a chosen RIGID pair)."""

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
        # (the morph asks for the same fraction several times an iteration, and for 1
        # from the macro's end on; scipy's Rotation costs about 0.1 ms a call)
        key = (f,) + tuple(np.asarray(a, dtype=np.float64).tobytes()
                           for a in (self.rotation, self.src_centroid, self.dst_centroid))
        memo = self.__dict__.get("_partial_memo")
        if memo is None or memo[0] != key:
            rv = Rotation.from_matrix(self.rotation).as_rotvec()
            rf = Rotation.from_rotvec(f * rv).as_matrix()
            memo = (key, rf, self.src_centroid + f * (self.dst_centroid - self.src_centroid))
            self.__dict__["_partial_memo"] = memo
        return memo[1].copy(), memo[2].copy()

    def display(self, points: np.ndarray, fraction: float, center=None,
                drift: float = 1.0) -> np.ndarray:
        """Points of the aligned (destination) frame shown at ``fraction`` of the macro morph.

        The micro morph runs in the aligned frame; frame i is shown after i/n of the
        macro transform (§4.0: "the i-th step model in the micro morph in the i-th
        position of the macro transformation"). fraction = 1 is the identity.

        Args:
            points: (N, 3) points of the aligned frame.
            fraction: 0..1 of the macro transform.
            center: (3,) the micro state's own centroid, or None. Given, the object is
                carried about it: its centroid is shown at c_src + f (c_dst - c_src)
                plus f x drift of its offset from the destination's centroid, so the
                centroid travels the straight line at the macro's pace while the shape
                changes about it, and fraction 1 with drift 1 is the identity.
            drift: 0..1, how much of that offset shows (0: the centroid is held on the
                line; ``Morph.frame`` raises it to 1 as the shape arrives).
        """
        m, pivot, cf = self.display_map(fraction, center, drift)
        return (np.asarray(points) - pivot) @ m.T + cf

    def display_map(self, fraction: float, center=None,
                    drift: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The affine map of :meth:`display`: (M (3, 3), pivot (3,), c (3,)) with shown
        points (x - pivot) M^T + c (arguments as :meth:`display`)."""
        rf, cf = self.partial(fraction)
        pivot = self.dst_centroid
        if center is not None:
            a = float(np.clip(fraction, 0.0, 1.0)) * float(np.clip(drift, 0.0, 1.0))
            pivot = self.dst_centroid + (1.0 - a) * (np.asarray(center, dtype=np.float64) - self.dst_centroid)
        return rf @ self.rotation.T, np.asarray(pivot, dtype=np.float64), cf

    def display_vectors(self, vectors: np.ndarray, fraction: float) -> np.ndarray:
        """Directions (normals) of the aligned frame shown at ``fraction``."""
        rf, _ = self.partial(fraction)
        return np.asarray(vectors) @ (rf @ self.rotation.T).T

    @property
    def angle_deg(self) -> float:
        """Rotation angle of R in degrees."""
        return float(np.degrees(np.arccos(np.clip((np.trace(self.rotation) - 1) / 2, -1, 1))))


def _subsample(pos: np.ndarray, k: int = 2000) -> np.ndarray:
    if len(pos) <= k:
        return pos
    return pos[np.linspace(0, len(pos) - 1, k).astype(np.int64)]


def _fit_to(destination_points: np.ndarray):
    """fit_residual against one destination, its subsample and tree built once."""
    from scipy.spatial import cKDTree

    b = _subsample(destination_points)
    tree_b = cKDTree(b)

    def residual(source_points: np.ndarray) -> float:
        a = _subsample(source_points)
        return 0.5 * float(tree_b.query(a)[0].mean() + cKDTree(a).query(b)[0].mean())

    return residual


def fit_residual(source_points: np.ndarray, destination_points: np.ndarray) -> float:
    """Symmetric mean nearest-neighbour distance between two point sets (length units)."""
    return _fit_to(destination_points)(source_points)


def eigen_align(source, destination) -> MacroTransform:
    """EIGEN macro alignment (§4.1.2), always a proper rotation.

    Args:
        source, destination: ParticleSystems or (N, 3) position arrays.

    Returns:
        MacroTransform whose rotation maps the source's principal axes (largest, next,
        their cross product) onto the destination's, with the axes' signs that fit the
        rotated source best to the destination (module docstring). For a destination
        that is a rotated and translated copy of the source, it is that rotation (to
        rounding). ``residual`` is the fit; ``mirrored`` / ``note`` report a mirror image.
    """
    ps, pd = _positions(source), _positions(destination)
    cs, es, _ = principal_axes(ps)
    cd, ed, _ = principal_axes(pd)
    xs, xd = ps - cs, pd - cd
    skew_rule = ed @ es.T
    fit = _fit_to(xd)
    choices = []
    for sa, sb in ((1, 1), (-1, -1), (1, -1), (-1, 1)):
        rot = ed @ np.diag([sa, sb, sa * sb]).astype(np.float64) @ es.T
        choices.append((fit(xs @ rot.T), rot))
    least = min(c[0] for c in choices)
    close = [c for c in choices if c[0] <= 1.01 * least + 1e-12]
    by_skew = [c for c in close if np.allclose(c[1], skew_rule)]
    # equal fits (a symmetric destination): the skew rule, else the smallest turn
    res, rot = by_skew[0] if by_skew else min(close, key=lambda c: (np.trace(c[1]) * -1.0, c[0]))
    out = MacroTransform(rot, cs, cd, residual=res)
    # a mirror: some reflection (an improper sign choice) fits far better than any rotation
    mirror = min(fit(xs @ (ed @ np.diag(d).astype(np.float64) @ es.T).T)
                 for d in ((1, 1, -1), (1, -1, 1), (-1, 1, 1), (-1, -1, -1)))
    scale = float(np.sqrt(np.mean(np.sum(xd * xd, axis=1)))) or 1.0
    if mirror < 0.5 * res and res > 0.02 * scale:
        out.mirrored = True
        out.note = (f"the destination is a mirror image of the source: a reflection fits it "
                    f"{res / max(mirror, 1e-300):.1f}x better than any rotation; the best proper "
                    f"rotation was taken and the micro morph does the rest")
    return out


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


def rigid_pair(source, destination) -> tuple[int, int]:
    """The chosen particles RIGID aligns when the user gave none.

    The destination particle farthest from its centroid along its largest principal
    axis, and the source particle that the EIGEN alignment carries nearest to it: the
    two "tips" that EIGEN would put together, so RIGID's one vector alignment turns the
    object the way the shapes suggest.

    Returns:
        (source index, destination index), 0-based.
    """
    from scipy.spatial import cKDTree

    ps, pd = _positions(source), _positions(destination)
    cd, ed, _ = principal_axes(pd)
    j = int(np.argmax(np.abs((pd - cd) @ ed[:, 0])))
    e = eigen_align(ps, pd)
    i = int(cKDTree(e.apply(ps)).query(pd[j])[1])
    if np.linalg.norm(ps[i] - ps.mean(axis=0)) < 1e-12 or np.linalg.norm(pd[j] - cd) < 1e-12:
        raise ValidationError("RIGID alignment needs a particle away from each system's centroid; "
                              "give macro_particles=(i, j) (script: CORRESPOND SEED i j)")
    return i, j


def rigid_align(source, destination, source_particle: int | None = None,
                destination_particle: int | None = None) -> MacroTransform:
    """RIGID macro alignment (§4.1.1): centroid -> chosen-particle vectors.

    Args:
        source, destination: ParticleSystems or (N, 3) positions.
        source_particle, destination_particle: 0-based indices of the chosen particles;
            None (both) picks them with :func:`rigid_pair` and says so in ``note``.

    Returns:
        MacroTransform with the smallest rotation taking the source's unit vector from its
        centroid to its chosen particle onto the destination's.
    """
    note = ""
    if source_particle is None or destination_particle is None:
        if source_particle is not None or destination_particle is not None:
            raise ValidationError("RIGID alignment takes both chosen particles or neither")
        source_particle, destination_particle = rigid_pair(source, destination)
        note = (f"RIGID alignment chose source particle {source_particle} and destination "
                f"particle {destination_particle} (the tips of the largest axes)")
    ps, pd = _positions(source), _positions(destination)
    for name, i, n in (("source", source_particle, len(ps)), ("destination", destination_particle, len(pd))):
        if int(i) != i or not 0 <= i < n:
            raise ValidationError(f"{name} particle index {i} out of range 0..{n - 1}")
    cs, cd = ps.mean(axis=0), pd.mean(axis=0)
    u, v = ps[int(source_particle)] - cs, pd[int(destination_particle)] - cd
    if np.linalg.norm(u) < 1e-12 or np.linalg.norm(v) < 1e-12:
        raise ValidationError("a chosen particle sits at its system's centroid: pick another one")
    rot = _rotation_between(u, v)
    return MacroTransform(rot, cs, cd, residual=fit_residual((ps - cs) @ rot.T, pd - cd), note=note)
