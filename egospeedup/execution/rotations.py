"""Rotations on the group: interpolation of unit quaternions and rotation vectors.

A chunk resampled at a fractional index (Eq. 2) blends two neighbouring entries. For a
rotation a linear blend of its components leaves the group: two rotation vectors on
either side of the half turn average to a short vector near the identity, two
quaternions to one that is not unit. Declared rotation components are interpolated by
the spherical linear interpolation on SO(3) instead:
``slerp(q0, q1, f) = q0 (q0^-1 q1)^f``, taken along the shorter arc.

Conventions: quaternions ``(w, x, y, z)`` or ``(x, y, z, w)`` (``scalar_first``),
rotation vectors ``theta * axis`` (rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from egospeedup.errors import UsageError

KINDS: tuple[str, ...] = ("quat_wxyz", "quat_xyzw", "rotvec")
"""How a rotation is stored in an action (:class:`RotationSlice`)."""


@dataclass(frozen=True)
class RotationSlice:
    """Action components ``start:start + size`` that hold one rotation of ``kind``.

    ``size`` is 4 for the quaternions and 3 for a rotation vector.
    """

    start: int
    kind: str

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise UsageError(f"rotation kind {self.kind!r}; expected one of {', '.join(KINDS)}")
        if self.start < 0:
            raise UsageError(f"a rotation's first action index must be >= 0, got {self.start}")

    @property
    def size(self) -> int:
        return 3 if self.kind == "rotvec" else 4

    @property
    def stop(self) -> int:
        return self.start + self.size


def rotvec_to_quat(r: ArrayLike) -> NDArray[np.float64]:
    """(..., 3) rotation vectors -> (..., 4) unit quaternions (w, x, y, z)."""
    r = np.asarray(r, dtype=np.float64)
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * theta
    # sin(theta/2)/theta, with its series near 0
    k = np.where(
        theta > 1e-8, np.sin(half) / np.where(theta > 1e-8, theta, 1.0), 0.5 - theta**2 / 48
    )
    return np.concatenate([np.cos(half), k * r], axis=-1)


def quat_to_rotvec(q: ArrayLike) -> NDArray[np.float64]:
    """(..., 4) quaternions (w, x, y, z) -> (..., 3) rotation vectors, angle in [0, pi]."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    q = np.where(q[..., :1] < 0, -q, q)  # w >= 0: the angle in [0, pi]
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    theta = 2.0 * np.arctan2(s, q[..., :1])
    k = np.where(s > 1e-12, theta / np.where(s > 1e-12, s, 1.0), 2.0)
    return k * q[..., 1:]


def slerp(q0: ArrayLike, q1: ArrayLike, f: ArrayLike) -> NDArray[np.float64]:
    """Spherical linear interpolation of unit quaternions, the shorter arc.

    ``q(f) = sin((1-f) w) / sin w * q0 + sin(f w) / sin w * q1'`` with ``q1' = ±q1``
    (the sign that makes ``q0 . q1' >= 0``) and ``cos w = q0 . q1'``; a linear blend,
    normalised, where ``w`` is below 1e-6.

    Args:
        q0, q1: (..., 4) unit quaternions (any fixed component order).
        f: (...,) fractions in [0, 1].

    Returns:
        (..., 4) unit quaternions; ``q0`` at f = 0, ``±q1`` at f = 1.
    """
    q0 = np.asarray(q0, dtype=np.float64)
    q1 = np.asarray(q1, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    w = np.arccos(dot)
    sw = np.sin(w)
    small = w < 1e-6
    safe = np.where(small, 1.0, sw)
    a = np.where(small, 1.0 - f, np.sin((1.0 - f) * w) / safe)
    b = np.where(small, f, np.sin(f * w) / safe)
    out = a * q0 + b * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def interpolate_rotations(
    values: ArrayLike, i0: ArrayLike, i1: ArrayLike, f: ArrayLike, kind: str
) -> NDArray[np.float64]:
    """Rotations ``values`` (N, 3 or 4) at fractional positions, on the group.

    Entry ``k`` of the result is ``slerp(values[i0[k]], values[i1[k]], f[k])`` in the
    representation ``kind`` (:data:`KINDS`); a rotation vector comes back with its angle
    in [0, pi] (the same rotation as the input's at f = 0 or 1).
    """
    v = np.asarray(values, dtype=np.float64)
    if kind == "rotvec":
        q = rotvec_to_quat(v)
    elif kind == "quat_xyzw":
        q = v[:, [3, 0, 1, 2]]
    else:
        q = v
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    out = slerp(q[np.asarray(i0)], q[np.asarray(i1)], f)
    if kind == "rotvec":
        return quat_to_rotvec(out)
    if kind == "quat_xyzw":
        return out[..., [1, 2, 3, 0]]
    return out
