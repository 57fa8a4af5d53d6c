"""The camera of the offscreen renderer: where the eye is, where it looks, how it projects.

World coordinates are z-up. A view direction is given by azimuth and elevation in
degrees: azimuth 0, elevation 0 puts the eye on the -y side looking along +y with
+x to the right; positive azimuth swings the eye counter-clockwise seen from +z
(towards +x), positive elevation lifts it above the xy plane.

Camera space (what the rasterizer sees): x right, y up, z forward (the depth, along
the viewing direction). Screen space: pixel (col, row) with row 0 at the top.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ValidationError
from ..validate import vec3 as _vec3

DEFAULT_AZIMUTH = 30.0
"""Azimuth (degrees) of the default view: a three-quarter view."""
DEFAULT_ELEVATION = 25.0
"""Elevation (degrees) of the default view."""
_MAX_ELEVATION = 89.9


def direction(azimuth: float, elevation: float) -> np.ndarray:
    """Unit vector from the target towards the eye for a z-up view (see module docstring).

    Args:
        azimuth: degrees.
        elevation: degrees, in [-90, 90].

    Returns:
        (3,) unit vector.
    """
    a, e = math.radians(azimuth), math.radians(elevation)
    return np.array([math.cos(e) * math.sin(a), -math.cos(e) * math.cos(a), math.sin(e)])


def bounding_sphere(points: np.ndarray, radii: np.ndarray | None = None):
    """A sphere holding every point (grown by its radius): center of the bounding box.

    Not the minimal sphere, but within a factor sqrt(3) of it and stable from frame
    to frame, which is what framing an animation needs.

    Args:
        points: (N, 3) positions.
        radii: (N,) extra radius around each point, or None.

    Returns:
        (center (3,), radius float). An empty input gives the unit sphere at the origin.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if points.shape[0] == 0:
        return np.zeros(3), 1.0
    r = np.zeros(points.shape[0]) if radii is None else np.asarray(radii, np.float64)
    lo = (points - r[:, None]).min(axis=0)
    hi = (points + r[:, None]).max(axis=0)
    center = (lo + hi) / 2.0
    radius = float(np.max(np.linalg.norm(points - center, axis=1) + r))
    return center, max(radius, 1e-9)


@dataclass
class Camera:
    """An orthographic or perspective camera with look-at, orbit, fit-to-scene and reset.

    Attributes:
        eye: (3,) eye position, world units.
        target: (3,) point looked at.
        up: (3,) approximate up direction (the world's z by default).
        projection: ``"perspective"`` or ``"orthographic"``.
        fov: vertical field of view in degrees (perspective).
        ortho_height: half the height of the view in world units (orthographic).
        near: nearest depth drawn, world units (fragments closer are clipped).
        margin: factor by which ``fit`` enlarges the scene's bounding sphere.
    """

    eye: np.ndarray = field(default_factory=lambda: direction(DEFAULT_AZIMUTH,
                                                              DEFAULT_ELEVATION) * 10.0)
    target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    projection: str = "perspective"
    fov: float = 35.0
    ortho_height: float = 5.0
    near: float = 1e-3
    margin: float = 1.05
    _home: dict | None = field(default=None, repr=False, compare=False)
    _fitted: tuple | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        self.eye = _vec3("eye", self.eye)
        self.target = _vec3("target", self.target)
        self.up = _vec3("up", self.up)
        if self.projection not in ("perspective", "orthographic"):
            raise ValidationError(
                f"projection must be 'perspective' or 'orthographic', got {self.projection!r}")
        if not (0.1 <= float(self.fov) <= 170.0):
            raise ValidationError(f"fov must be in [0.1, 170] degrees, got {self.fov}")
        if not (np.isfinite(self.ortho_height) and self.ortho_height > 0):
            raise ValidationError(f"ortho_height must be > 0, got {self.ortho_height}")
        if not (np.isfinite(self.near) and self.near > 0):
            raise ValidationError(f"near must be > 0, got {self.near}")
        if not (np.isfinite(self.margin) and self.margin > 0):
            raise ValidationError(f"margin must be > 0, got {self.margin}")
        if np.linalg.norm(self.eye - self.target) < 1e-12:
            raise ValidationError("eye and target coincide: the camera has no direction")
        if np.linalg.norm(self.up) < 1e-12:
            raise ValidationError("up must not be the zero vector")
        if self._home is None:
            self._home = self._state()

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_view(cls, azimuth: float = DEFAULT_AZIMUTH, elevation: float = DEFAULT_ELEVATION,
                  distance: float = 10.0, target=(0.0, 0.0, 0.0), **kw) -> "Camera":
        """A z-up camera at the given azimuth/elevation (degrees) and distance from target."""
        if not (np.isfinite(distance) and distance > 0):
            raise ValidationError(f"distance must be > 0, got {distance}")
        el = float(np.clip(elevation, -_MAX_ELEVATION, _MAX_ELEVATION))
        t = _vec3("target", target)
        return cls(eye=t + direction(azimuth, el) * distance, target=t, **kw)

    def copy(self) -> "Camera":
        """An independent copy (home and fitted scene included)."""
        return copy.deepcopy(self)

    def _state(self) -> dict:
        return {"eye": self.eye.copy(), "target": self.target.copy(), "up": self.up.copy(),
                "projection": self.projection, "fov": float(self.fov),
                "ortho_height": float(self.ortho_height), "near": float(self.near)}

    # -- the basis ----------------------------------------------------------------
    @property
    def distance(self) -> float:
        """Distance from eye to target, world units."""
        return float(np.linalg.norm(self.eye - self.target))

    def basis(self) -> np.ndarray:
        """Rows right, up, forward (3, 3): world -> camera rotation."""
        fwd = self.target - self.eye
        fwd /= np.linalg.norm(fwd)
        up = self.up / np.linalg.norm(self.up)
        right = np.cross(fwd, up)
        if np.linalg.norm(right) < 1e-9:  # looking along up: pick any perpendicular
            alt = np.array([0.0, 1.0, 0.0]) if abs(fwd[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
            right = np.cross(fwd, alt)
        right /= np.linalg.norm(right)
        true_up = np.cross(right, fwd)
        return np.stack([right, true_up, fwd])

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) -> camera space (N, 3): x right, y up, z depth."""
        return (np.asarray(points, np.float64) - self.eye) @ self.basis().T

    def focal(self, height: int) -> float:
        """Pixels per unit of x/z (perspective) for an image ``height`` pixels high."""
        return 0.5 * height / math.tan(math.radians(self.fov) / 2.0)

    def scale(self, height: int) -> float:
        """Pixels per world unit (orthographic) for an image ``height`` pixels high."""
        return 0.5 * height / self.ortho_height

    def project(self, points: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        """World points (N, 3) -> (N, 3) of pixel column, pixel row, depth.

        Pixel centers sit at half-integers: pixel (i, j) covers [i, i+1) x [j, j+1).

        Args:
            points: (N, 3) world positions.
            size: (width, height) in pixels.
        """
        w, h = size
        c = self.to_camera(points)
        out = np.empty_like(c)
        if self.projection == "perspective":
            f = self.focal(h)
            z = np.where(np.abs(c[:, 2]) < 1e-12, 1e-12, c[:, 2])
            out[:, 0] = w / 2.0 + f * c[:, 0] / z
            out[:, 1] = h / 2.0 - f * c[:, 1] / z
        else:
            s = self.scale(h)
            out[:, 0] = w / 2.0 + s * c[:, 0]
            out[:, 1] = h / 2.0 - s * c[:, 1]
        out[:, 2] = c[:, 2]
        return out

    # -- moving it ----------------------------------------------------------------
    def look_at(self, eye, target, up=None) -> "Camera":
        """Put the eye at ``eye`` looking at ``target`` (``up`` kept if not given)."""
        eye, target = _vec3("eye", eye), _vec3("target", target)
        if np.linalg.norm(eye - target) < 1e-12:
            raise ValidationError("eye and target coincide: the camera has no direction")
        self.eye, self.target = eye, target
        if up is not None:
            u = _vec3("up", up)
            if np.linalg.norm(u) < 1e-12:
                raise ValidationError("up must not be the zero vector")
            self.up = u
        return self

    def _frame(self):
        """An orthonormal (a, b, u) with u = up: azimuth/elevation are measured in it."""
        u = self.up / np.linalg.norm(self.up)
        ref = np.array([0.0, -1.0, 0.0])
        if abs(ref @ u) > 0.9:
            ref = np.array([-1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
        b = ref - (ref @ u) * u  # azimuth 0 direction
        b /= np.linalg.norm(b)
        a = np.cross(u, b)  # azimuth 90 direction (+x when up = z)
        return a, b, u

    @property
    def azimuth(self) -> float:
        """Azimuth of the eye around the target, degrees (see module docstring)."""
        a, b, _ = self._frame()
        d = self.eye - self.target
        return math.degrees(math.atan2(d @ a, d @ b))

    @property
    def elevation(self) -> float:
        """Elevation of the eye above the target's horizontal plane, degrees."""
        _, _, u = self._frame()
        d = self.eye - self.target
        return math.degrees(math.asin(float(np.clip(d @ u / np.linalg.norm(d), -1, 1))))

    def set_view(self, azimuth: float, elevation: float, distance: float | None = None) -> "Camera":
        """Put the eye at azimuth/elevation (degrees) around the target (same distance by
        default)."""
        dist = self.distance if distance is None else float(distance)
        if not (np.isfinite(dist) and dist > 0):
            raise ValidationError(f"distance must be > 0, got {distance}")
        el = math.radians(float(np.clip(elevation, -_MAX_ELEVATION, _MAX_ELEVATION)))
        az = math.radians(float(azimuth))
        a, b, u = self._frame()
        d = math.cos(el) * (math.sin(az) * a + math.cos(az) * b) + math.sin(el) * u
        self.eye = self.target + dist * d
        return self

    def orbit(self, d_azimuth: float = 0.0, d_elevation: float = 0.0) -> "Camera":
        """Swing the eye around the target by the given degrees (elevation clamped at the poles)."""
        return self.set_view(self.azimuth + d_azimuth, self.elevation + d_elevation)

    def zoom(self, factor: float) -> "Camera":
        """Move closer (factor > 1) or away; orthographic views shrink their height instead."""
        if not (np.isfinite(factor) and factor > 0):
            raise ValidationError(f"zoom factor must be > 0, got {factor}")
        if self.projection == "perspective":
            self.eye = self.target + (self.eye - self.target) / factor
        else:
            self.ortho_height /= factor
        return self

    def fit(self, points, radii=None, aspect: float = 1.0) -> "Camera":
        """Aim at the bounding sphere of ``points`` and back off until it fits in view.

        The view direction is kept. The fitted sphere is remembered so that
        ``reset()`` frames the same scene again.

        Args:
            points: (N, 3) positions, e.g. every particle of every frame.
            radii: (N,) radius around each point (particle radii), or None.
            aspect: width / height of the image it will be rendered at.
        """
        if not (np.isfinite(aspect) and aspect > 0):
            raise ValidationError(f"aspect must be > 0, got {aspect}")
        center, radius = bounding_sphere(points, radii)
        self.fit_sphere(center, radius, aspect)
        return self

    def fit_sphere(self, center, radius: float, aspect: float = 1.0) -> "Camera":
        """Aim at a sphere (center (3,), radius) and frame it with ``margin`` to spare."""
        center = _vec3("center", center)
        if not (np.isfinite(radius) and radius > 0):
            raise ValidationError(f"radius must be > 0, got {radius}")
        self._fitted = (center.copy(), float(radius), float(aspect))
        r = float(radius) * self.margin
        fwd = (self.target - self.eye) / self.distance
        half_v = math.radians(self.fov) / 2.0
        half = min(half_v, math.atan(math.tan(half_v) * aspect))
        if self.projection == "perspective":
            dist = r / math.sin(half)
        else:
            self.ortho_height = r / min(1.0, aspect)
            dist = 3.0 * r  # eye outside the sphere: nothing behind it is clipped
        self.target = center
        self.eye = center - fwd * dist
        self.near = max(1e-6, min(self.near, 1e-3 * dist))
        return self

    def reset(self) -> "Camera":
        """Back to the initial specification (thesis Appendix A, CAMERA RESET).

        Restores the eye direction, up, projection and field of view the camera was
        created with; if it was fitted to a scene, that scene is framed again.
        """
        st = copy.deepcopy(self._home)
        self.eye, self.target, self.up = st["eye"], st["target"], st["up"]
        self.projection, self.fov = st["projection"], st["fov"]
        self.ortho_height, self.near = st["ortho_height"], st["near"]
        if self._fitted is not None:
            c, r, asp = self._fitted
            self.fit_sphere(c, r, asp)
        return self
