"""Eq. (2) on a predicted chunk: the entries a policy's chunk gives at a tempo ``v``.

Training-free speed-up: at every re-plan the predicted chunk (H entries at the pace the
policy was trained at) is resampled with the window's tempo ``v`` (entry ``j`` taken at
``(j+1) v - 1``, linearly interpolated; declared rotation components on the rotation
group, :mod:`egospeedup.execution.rotations`), and fewer of its entries are executed,
so that the re-plan interval in the policy's own time stays the same.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from egospeedup.errors import UsageError
from egospeedup.execution.rotations import RotationSlice, interpolate_rotations
from egospeedup.retime import interpolate_actions, retime_indices


def check_tempo(tempo: float, what: str = "execution tempo") -> float:
    """``tempo`` as a float if it is a finite number >= 1; else UsageError."""
    try:
        v = float(tempo)
    except (TypeError, ValueError):
        v = float("nan")
    if not (math.isfinite(v) and v >= 1.0):
        raise UsageError(f"{what} {tempo!r} is invalid; expected a finite number >= 1")
    return v


def entries_per_plan(tempo: float, plan_steps: int, horizon: int) -> int:
    """How many resampled chunk entries to execute per plan at tempo ``v``.

    ``n = max(1, floor(K / v + 1/2))`` with ``K`` the re-plan interval in the policy's own
    steps (``--action-steps``), so a plan covers about ``K`` of its steps whatever ``v``;
    at most ``floor(H / v)``, the entries whose index ``(j+1) v - 1`` stays inside the
    chunk. At ``v = 1`` this is ``K``.

    Args:
        tempo: v >= 1.
        plan_steps: K >= 1, the policy's own steps per plan.
        horizon: H, the chunk's entries.
    """
    tempo = check_tempo(tempo)
    n = max(1, math.floor(plan_steps / tempo + 0.5))
    return max(1, min(n, math.floor(horizon / tempo + 1e-9)))


def exec_indices(tempo: float, entries: int) -> NDArray[np.float64]:
    """Fractional chunk indices of Eq. (2) for one window: ``(j+1) v - 1``, ``j < n``.

    The same index function as ``retime`` (:func:`egospeedup.retime.retime_indices`, the
    window starting at 0). Returns (n,) float64.
    """
    return retime_indices(np.array([float(tempo)]), entries)[0]


def exec_chunk(
    chunk: ArrayLike,
    tempo: float,
    entries: int,
    rotations: Sequence[RotationSlice] = (),
) -> NDArray[np.floating]:
    """The entries of a predicted chunk executed at tempo ``v`` (Eq. 2 on the chunk).

    ``out[j] = c((j+1) v - 1)``, linearly interpolated between chunk entries, clamped to
    the last entry (:func:`egospeedup.retime.interpolate_actions`); the components of
    each of ``rotations`` by spherical interpolation between the same two entries
    (:func:`egospeedup.execution.rotations.interpolate_rotations`), exact where the index
    is whole.

    Args:
        chunk: (H, A) predicted chunk at the policy's own pace.
        tempo: v >= 1.
        entries: n, how many entries to take (:func:`entries_per_plan`).
        rotations: the action components that are rotations.

    Returns:
        (n, A) actions, in the chunk's dtype.
    """
    return chunk_at(chunk, exec_indices(tempo, entries), rotations)


def chunk_at(
    chunk: ArrayLike, indices: ArrayLike, rotations: Sequence[RotationSlice] = ()
) -> NDArray[np.floating]:
    """A chunk at fractional indices: linear between entries, clamped to the last, the
    components of each of ``rotations`` by spherical interpolation (exact where an index
    is whole). (H, A) and (n,) -> (n, A) in the chunk's dtype."""
    c = np.asarray(chunk)
    s = np.asarray(indices, dtype=np.float64)
    values, _ = interpolate_actions(c, s)
    if rotations:
        last = c.shape[0] - 1
        s = np.clip(s, 0.0, last)
        i0 = np.floor(s).astype(np.int64)
        i1 = np.minimum(i0 + 1, last)
        f = s - i0
        frac = f > 1e-12
        for rot in rotations:
            if rot.stop > c.shape[-1]:
                raise UsageError(
                    f"a {rot.kind} rotation at action components {rot.start}:{rot.stop} does "
                    f"not fit actions of {c.shape[-1]} components"
                )
            part = c[:, rot.start : rot.stop]
            r = interpolate_rotations(part, i0, i1, f, rot.kind)
            values[:, rot.start : rot.stop] = np.where(frac[:, None], r, part[i0])
    return values
