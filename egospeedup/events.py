"""The events of the phase schema: the gripper's close and open, the onset of object motion.

The rules that cut a demonstration into its phases (the paper, Sec. V-A), as pure NumPy
functions: ``egospeedup segment`` applies them to a recorded episode, the online phase
tracker of :mod:`egospeedup.execution` causally to a running trial. Nothing here reads a
file.
"""

from __future__ import annotations

import numpy as np

# --------------------------------------------------------------------------------------
# The maths: segmentation of recorded episodes into the shared phase schema
# --------------------------------------------------------------------------------------

#: Default threshold on the gripper command: above it counts as closed.
GRIP_THRESHOLD = 0.5


def is_closed(command, threshold: float = GRIP_THRESHOLD):
    """The one rule for a gripper command: closed when strictly above ``threshold``
    (scalars or arrays; at the threshold it is open)."""
    return np.asarray(command) > threshold if np.ndim(command) else float(command) > threshold


#: Default object displacement (m) from its pose at the grasp that marks the onset of
#: manipulation.
MOTION_TOLERANCE = 0.01


class SegmentationError(ValueError):
    """The events needed for the 4-phase schema were not found (message says which)."""


ROBOMIMIC_OBJECT = "object"
"""robomimic's object-state observation: per object its position (3), quaternion (4) and
its position (3) and, in most tasks, quaternion (4) relative to the end effector; 10 or
14 values per object (Lift: 10; PickPlaceCan, NutAssemblySquare: 14)."""

_ROBOT_PARTS = ("robot", "eef", "tcp", "ee_", "gripper", "joint", "finger", "hand")
"""Name parts of a position observation that belongs to the robot, not an object."""


def object_keys(keys: list[str]) -> list[str]:
    """The observation keys that may hold object state, best first: ``*_poses`` and
    ``*_keypoints``, robomimic's ``object``, then ``*_pos`` / ``*_position`` keys that do
    not name a part of the robot (``robot0_eef_pos``, ``tcp_pos`` are left out)."""
    first = [k for k in keys if k.endswith(("_poses", "_keypoints"))]
    robo = [k for k in keys if k == ROBOMIMIC_OBJECT]
    pos = [
        k
        for k in keys
        if k.endswith(("_pos", "_position")) and not any(p in k.lower() for p in _ROBOT_PARTS)
    ]
    return first + robo + pos


def object_points(key: str, values: np.ndarray) -> np.ndarray:
    """(T, K, 3) object points from an observation: ``*_poses`` (T, 7K: pos + quat per
    object), robomimic's ``object`` (T, 14K or 10K: the first 3 of each object's block,
    its position; :data:`ROBOMIMIC_OBJECT`) or ``*_keypoints`` / ``*_pos`` (T, 3K)."""
    v = np.asarray(values, dtype=np.float64)
    v = v.reshape(v.shape[0], -1)
    if key == ROBOMIMIC_OBJECT:
        D = v.shape[1]
        block = 14 if D % 14 == 0 else 10 if D % 10 == 0 else None
        if block is None:
            raise SegmentationError(
                f"obs/{key} has {D} values per step; expected robomimic's object state, 10 or "
                "14 per object (position, quaternion, and relative to the end effector); pass "
                "--object-key with an observation of object positions"
            )
        return v.reshape(v.shape[0], -1, block)[:, :, :3]
    if key.endswith("_poses"):
        if v.shape[1] % 7:
            raise SegmentationError(
                f"{key} has {v.shape[1]} values per step; expected 7 per object"
            )
        return v.reshape(v.shape[0], -1, 7)[:, :, :3]
    if v.shape[1] % 3:
        raise SegmentationError(f"{key} has {v.shape[1]} values per step; expected 3 per point")
    return v.reshape(v.shape[0], -1, 3)


def gripper_events(grip: np.ndarray, threshold: float = GRIP_THRESHOLD) -> tuple[int, int]:
    """(close, open) steps of a gripper command: the first step above ``threshold`` and
    the first later step back at or below it.

    Raises:
        SegmentationError: the gripper never closes, is closed from the start, or never
            opens again.
    """
    g = np.asarray(grip, dtype=np.float64).reshape(-1)
    closed = is_closed(g, threshold)
    if not closed.any():
        raise SegmentationError("the gripper never closes (no grasp event)")
    close = int(np.argmax(closed))
    if close == 0:
        raise SegmentationError("the gripper is closed from the first step (no approach)")
    reopen = np.nonzero(~closed[close:])[0]
    if reopen.size == 0:
        raise SegmentationError("the gripper never opens again (no release event)")
    return close, close + int(reopen[0])


def signal_onset(
    signal: np.ndarray, close: int, open_: int, mode: str, rel_tol: float = 0.05
) -> int:
    """Onset of manipulation without object observations, between the close and open.

    ``mode="motion"``: the first step after the close at which some channel of the arm's
    state has moved more than ``rel_tol`` of its range over the episode from its value
    at the close (the arm starts carrying). ``mode="gripper"``: the first step after the
    close at which the gripper *state* has settled (its step-to-step change below
    ``rel_tol`` of its range after it moved): the fingers stopped on the object.

    Args:
        signal: (T, D) the arm state (motion) or (T,) / (T, 1) the gripper state.

    Returns:
        onset step with ``close < onset < open_``.

    Raises:
        SegmentationError: no such step.
    """
    x = np.asarray(signal, dtype=np.float64).reshape(len(signal), -1)
    span = x.max(0) - x.min(0)
    span = np.where(span > 0, span, 1.0)
    if mode == "motion":
        moved = (np.abs(x[close + 1 : open_] - x[close]) / span).max(1) > rel_tol
        if not moved.any():
            raise SegmentationError(
                f"the arm state moves less than {rel_tol:.0%} of its range between grasp and release"
            )
        return close + 1 + int(np.argmax(moved))
    if mode == "gripper":
        step = (np.abs(np.diff(x, axis=0)) / span).max(1)  # step[t] = |x[t+1] - x[t]|
        started = False
        for t in range(close, open_ - 1):
            started = started or step[t] >= rel_tol
            if started and step[t] < rel_tol:
                return max(t + 1, close + 1)
        raise SegmentationError("the gripper state never settles between grasp and release")
    raise ValueError(f"mode must be 'motion' or 'gripper', got {mode!r}")


def segment_events(
    grip: np.ndarray,
    points: np.ndarray,
    threshold: float = GRIP_THRESHOLD,
    tolerance: float = MOTION_TOLERANCE,
) -> np.ndarray:
    """Phase boundaries (approach, grasp, manipulate, release) from recorded signals.

    As in the paper (Sec. V-A): the grasp starts at the gripper *close* event (the first
    step whose command exceeds ``threshold``), manipulation at the *onset of object
    motion* (the first later step at which some object point has moved more than
    ``tolerance`` from where it was at the close event), and the release at the gripper
    *open* event (the first step after the close whose command is back at or below the
    threshold).

    Args:
        grip: (T,) gripper command per step (0 open, 1 closed).
        points: (T, K, 3) object points per step.
        threshold: command level separating open from closed.
        tolerance: displacement in metres that counts as object motion.

    Returns:
        (5,) int64 boundaries ``[0, close, onset, open, T]``.

    Raises:
        SegmentationError: an event is missing or the phases would be empty.
    """
    close, open_ = gripper_events(grip, threshold)
    T = np.asarray(grip).reshape(-1).shape[0]
    pts = np.asarray(points, dtype=np.float64)
    moved = np.linalg.norm(pts[close + 1 : open_] - pts[close], axis=-1).max(axis=-1) > tolerance
    if not moved.any():
        raise SegmentationError(
            f"no object point moves more than {tolerance} m between the grasp and the release"
        )
    onset = close + 1 + int(np.argmax(moved))
    if not (0 < close < onset < open_ < T):
        raise SegmentationError(
            f"events out of order: close {close}, onset {onset}, open {open_}, T {T}"
        )
    return np.array([0, close, onset, open_, T], dtype=np.int64)
