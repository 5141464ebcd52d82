"""`egospeedup segment`: robot phase boundaries from the recorded data.

The grasp and release boundaries come from the gripper command in the actions (its last
dimension), the onset of manipulation from the object state in the observations (see
:func:`egospeedup.phases.segment_events`). Needs numpy and h5py only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from egospeedup.atomic import check_output_path
from egospeedup.episodes import episode_names, open_robot_file, read_actions
from egospeedup.errors import InputError, UsageError
from egospeedup.phases import (
    GRIP_THRESHOLD,
    MOTION_TOLERANCE,
    SegmentationError,
    object_points,
    segment_events,
    write_phase_table,
)

GENERIC_PHASE_NAMES: tuple[str, ...] = ("approach", "grasp", "manipulate", "release")
"""Names of the four segmented phases for a file without ``/data`` ``phase_names``."""


def phase_names_of(robot_path: str | Path) -> tuple[str, ...]:
    """The robot file's ``/data`` ``phase_names`` when it has four, else the generic names."""
    from egospeedup.episodes import decode_names

    with open_robot_file(Path(robot_path)) as f:
        attrs = f["data"].attrs
        names = decode_names(attrs["phase_names"]) if "phase_names" in attrs else None
    return tuple(names) if names and len(names) == 4 else GENERIC_PHASE_NAMES


def _object_key(obs, path: Path, name: str, key: str | None) -> str:
    keys = list(obs) if obs is not None else []
    if key is not None:
        if key not in keys:
            raise InputError(
                path,
                f"episode {name!r}",
                f"has no obs/{key}; observation keys: {', '.join(keys) or 'none'}",
            )
        return key
    found = [k for k in keys if k.endswith(("_poses", "_keypoints"))]
    if not found:
        raise InputError(
            path,
            f"episode {name!r}",
            f"no object-state observation (obs/*_poses or obs/*_keypoints) among {', '.join(keys) or 'none'}; "
            "pass --object-key",
        )
    return found[0]


def segment_file(
    robot_path: str | Path,
    *,
    object_key: str | None = None,
    threshold: float = GRIP_THRESHOLD,
    tolerance: float = MOTION_TOLERANCE,
) -> dict[str, np.ndarray]:
    """Boundaries ``[0, close, onset, open, T]`` of every episode, in natural order.

    Raises:
        InputError: an unreadable file, a missing observation, or an episode whose events
            cannot be found (named, with the reason).
    """
    robot_path = Path(robot_path)
    if tolerance <= 0:
        raise UsageError(f"--tolerance must be > 0, got {tolerance}")
    out: dict[str, np.ndarray] = {}
    with open_robot_file(robot_path) as f:
        data = f["data"]
        names = episode_names(data)
        if not names:
            raise InputError(robot_path, "/data", "holds no episodes")
        for name in names:
            grp = data[name]
            if "actions" not in grp:
                raise InputError(
                    robot_path,
                    f"episode {name!r}",
                    "has no 'actions' dataset; expected actions (T, A)",
                )
            actions = read_actions(f, robot_path, name)
            obs = grp.get("obs")
            key = _object_key(obs, robot_path, name, object_key)
            values = obs[key][()]
            if len(values) != len(actions):
                raise InputError(
                    robot_path,
                    f"episode {name!r}",
                    f"obs/{key} has {len(values)} steps but actions have {len(actions)}",
                )
            try:
                out[name] = segment_events(
                    actions[:, -1], object_points(key, values), threshold, tolerance
                )
            except SegmentationError as exc:
                raise InputError(
                    robot_path, f"episode {name!r}", f"cannot segment: {exc}"
                ) from None
    return out


def segment_to_csv(robot_path: str | Path, out_path: str | Path, **kwargs) -> dict[str, np.ndarray]:
    """Segment a robot file and write the phase table CSV (phase names as the schema)."""
    check_output_path(out_path, [robot_path])
    boundaries = segment_file(robot_path, **kwargs)
    write_phase_table(out_path, boundaries, phase_names_of(robot_path))
    return boundaries
