"""Validators shared across the library: three-vectors, particle sizes, thresholds.

Each takes a user value at an API boundary and returns it as the type the code works in,
or raises :class:`surfels.ValidationError` with a message that names the value.
"""

from __future__ import annotations

import numpy as np

from .errors import ValidationError


def vec3(name: str, value, limit: float | None = None) -> np.ndarray:
    """Three finite numbers as a (3,) float64 array.

    Args:
        name: what the value is, for the message (e.g. ``"center"``).
        value: anything numpy reads as three numbers.
        limit: with a limit, every coordinate must also lie within +-limit (e.g.
            ``surfels.system.COORDINATE_LIMIT``).

    Raises:
        ValidationError: not three numbers, not finite, or beyond ``limit``.
    """
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must be three finite numbers, got {value!r}") from exc
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValidationError(f"{name} must be three finite numbers, got {value!r}")
    if limit is not None and np.max(np.abs(v)) > limit:
        raise ValidationError(f"{name} {v.tolist()} lies beyond the coordinate limit of "
                              f"+-{limit:g}")
    return v


def particle_size(size) -> float:
    """A particle size: a finite number > 0 (not a bool), as float.

    Raises:
        ValidationError: anything else.
    """
    if isinstance(size, bool) or not isinstance(size, (int, float, np.number)) \
            or not np.isfinite(size) or size <= 0:
        raise ValidationError(f"particle size must be a finite number > 0, got {size!r}")
    return float(size)


def hetero_threshold(threshold) -> float:
    """The normal standard-deviation threshold of the heterogeneous pass (§7.1): a finite
    number > 0 (not a bool), as float.

    Raises:
        ValidationError: anything else.
    """
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float, np.number)) \
            or not np.isfinite(threshold) or threshold <= 0:
        raise ValidationError(f"the heterogeneous threshold must be a finite number > 0, "
                              f"got {threshold!r}")
    return float(threshold)
