"""`egospeedup segment`: robot phase boundaries from the recorded data.

The grasp and release boundaries come from the gripper command in the actions (its last
dimension, or ``--gripper``), the onset of manipulation from the object state in the
observations (see :func:`egospeedup.events.segment_events`); for data without object
observations (an imported LeRobot dataset) from the gripper state settling or the arm
state moving (:func:`egospeedup.events.signal_onset`). Needs numpy and h5py only.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from egospeedup.atomic import check_output_path
from egospeedup.episodes import episode_names, open_robot_file, read_actions
from egospeedup.errors import InputError, UsageError
from egospeedup.events import (  # noqa: F401 (the events, re-exported)
    GRIP_THRESHOLD,
    MOTION_TOLERANCE,
    ROBOMIMIC_OBJECT,
    SegmentationError,
    gripper_events,
    object_keys,
    object_points,
    segment_events,
    signal_onset,
)
from egospeedup.phases import write_phase_table

GENERIC_PHASE_NAMES: tuple[str, ...] = ("approach", "grasp", "manipulate", "release")
"""Names of the four segmented phases for a file without ``/data`` ``phase_names``."""


def phase_names_of(robot_path: str | Path) -> tuple[str, ...]:
    """The robot file's ``/data`` ``phase_names`` when it has four, else the generic names."""
    from egospeedup.episodes import decode_names

    with open_robot_file(Path(robot_path)) as f:
        attrs = f["data"].attrs
        names = decode_names(attrs["phase_names"]) if "phase_names" in attrs else None
    return tuple(names) if names and len(names) == 4 else GENERIC_PHASE_NAMES


ONSETS = ("auto", "object", "gripper", "motion")
"""Where the manipulation onset comes from: object motion (an obs/*_poses or *_keypoints
key), the gripper state settling, or the arm state moving; auto picks the first that the
file has."""


@dataclass(frozen=True)
class SegmentPlan:
    """What segmentation reads: the gripper channel of the actions and the onset source."""

    grip_index: int
    onset: str
    key: str | None
    """The obs key of the onset signal (object state, gripper state or arm state)."""
    channel: int | None
    """Channel of ``key`` holding the gripper state: the onset signal (``gripper``), or
    the channel left out of the arm state (``motion``)."""
    fallback: bool = False
    """``--onset auto`` found no object or gripper state and fell back to arm motion."""

    def describe(self, action_names: list[str] | None = None) -> str:
        g = action_names[self.grip_index] if action_names else f"index {self.grip_index}"
        src = {
            "object": f"object motion in obs/{self.key}",
            "gripper": f"the gripper state settling (obs/{self.key}[{self.channel}])",
            "motion": f"the arm state moving (obs/{self.key})"
            + (
                "; no object observation found (--object-key names one: an arm that starts "
                "carrying late gives a long grasp)"
                if self.fallback
                else ""
            ),
        }[self.onset]
        return f"grasp/release from the gripper command (action {g}); manipulation onset from {src}"


def _lerobot_names(data) -> dict:
    """Feature names recorded by import-lerobot: {'action': [...], 'obs/<key>': [...]}."""
    import json

    if "lerobot_features" not in data.attrs:
        return {}
    meta = json.loads(data.attrs["lerobot_features"])
    return {
        meta["map"].get(k, k): list(f.get("names") or [])
        for k, f in meta.get("features", {}).items()
        if isinstance(f.get("names"), list)
    }


def plan_segmentation(
    robot_path: Path,
    data,
    first: str,
    *,
    object_key: str | None = None,
    gripper: str | None = None,
    onset: str = "auto",
) -> SegmentPlan:
    """Resolve the gripper channel and the onset source once, from the first episode.

    ``gripper``: an action index (``"-1"``, the default, is the last) or a feature name
    recorded by ``import-lerobot`` (``gripper.pos``).
    """
    if onset not in ONSETS:
        raise UsageError(f"--onset {onset!r}; expected one of {', '.join(ONSETS)}")
    names = _lerobot_names(data)
    grp = data[first]
    A = grp["actions"].shape[1]
    act_names = names.get("actions") or []
    if gripper is None or gripper.lstrip("-").isdigit():
        gi = int(gripper or -1)
        if not -A <= gi < A:
            raise UsageError(f"--gripper-index {gi} is outside the {A} action dimensions")
    elif gripper in act_names:
        gi = act_names.index(gripper)
    else:
        raise UsageError(
            f"--gripper {gripper!r} is not an action name of {robot_path}; names: "
            + (", ".join(act_names) or "none recorded (give an index)")
        )
    gi %= A
    obs = grp.get("obs")
    keys = list(obs) if obs is not None else []
    if onset in ("auto", "object"):
        found = [object_key] if object_key else object_keys(keys)
        if object_key and object_key not in keys:
            raise InputError(
                robot_path,
                f"episode {first!r}",
                f"has no obs/{object_key}; observation keys: {', '.join(keys) or 'none'}",
            )
        if found:
            return SegmentPlan(gi, "object", found[0], None)
        if onset == "object":
            raise InputError(
                robot_path,
                f"episode {first!r}",
                "no object-state observation (obs/*_poses, *_keypoints, object, or an "
                f"object's *_pos) among {', '.join(keys) or 'none'}; "
                "pass --object-key, or --onset gripper or motion",
            )
    if onset in ("auto", "gripper") and act_names:
        gname = act_names[gi]
        for k in keys:
            if gname in names.get(f"obs/{k}", []):
                return SegmentPlan(gi, "gripper", k, names[f"obs/{k}"].index(gname))
        if onset == "gripper":
            raise InputError(
                robot_path, "", f"no observation channel named {gname!r} (the gripper state)"
            )
    elif onset == "gripper":
        raise InputError(robot_path, "", "no recorded feature names to find the gripper state by")
    arm = next((k for k in ("state", "joint_pos") if k in keys), None) or next(
        (k for k in keys if obs[k].ndim == 2 and np.issubdtype(obs[k].dtype, np.floating)), None
    )
    if arm is None:
        raise InputError(
            robot_path, f"episode {first!r}", "has no numeric observation to find the onset in"
        )
    gname = act_names[gi] if act_names else None
    arm_names = names.get(f"obs/{arm}", [])
    skip = arm_names.index(gname) if gname in arm_names else None  # not the gripper itself
    return SegmentPlan(gi, "motion", arm, skip, fallback=onset == "auto")


def _segmentable(robot_path: Path, data) -> list[str]:
    """The episodes of ``/data``, in natural order, each with its actions.

    Raises:
        InputError: no episodes, or one without ``actions``.
    """
    names = episode_names(data)
    if not names:
        raise InputError(robot_path, "/data", "holds no episodes")
    for name in names:
        if "actions" not in data[name]:
            raise InputError(
                robot_path, f"episode {name!r}", "has no 'actions' dataset; expected actions (T, A)"
            )
    return names


def segment_file(
    robot_path: str | Path,
    *,
    object_key: str | None = None,
    threshold: float = GRIP_THRESHOLD,
    tolerance: float = MOTION_TOLERANCE,
    gripper: str | None = None,
    onset: str = "auto",
) -> tuple[dict[str, np.ndarray], str]:
    """Boundaries ``[0, close, onset, open, T]`` of every episode, in natural order, and a
    line saying which signals were used (:class:`SegmentPlan`).

    Raises:
        InputError: an unreadable file, a missing observation, or an episode whose events
            cannot be found (named, with the reason).
        UsageError: a bad --gripper / --onset.
    """
    robot_path = Path(robot_path)
    if tolerance <= 0:
        raise UsageError(f"--tolerance must be > 0, got {tolerance}")
    out: dict[str, np.ndarray] = {}
    with open_robot_file(robot_path) as f:
        data = f["data"]
        names = _segmentable(robot_path, data)
        plan = plan_segmentation(
            robot_path, data, names[0], object_key=object_key, gripper=gripper, onset=onset
        )
        for name in names:
            grp = data[name]
            actions = read_actions(f, robot_path, name)
            obs = grp.get("obs")
            if obs is None or plan.key not in obs:
                raise InputError(robot_path, f"episode {name!r}", f"has no obs/{plan.key}")
            values = obs[plan.key][()]
            if len(values) != len(actions):
                raise InputError(
                    robot_path,
                    f"episode {name!r}",
                    f"obs/{plan.key} has {len(values)} steps but actions have {len(actions)}",
                )
            grip = actions[:, plan.grip_index]
            try:
                if plan.onset == "object":
                    out[name] = segment_events(
                        grip, object_points(plan.key, values), threshold, tolerance
                    )
                else:
                    close, open_ = gripper_events(grip, threshold)
                    sig = values.reshape(len(values), -1)
                    if plan.onset == "gripper":
                        sig = sig[:, plan.channel]
                    elif plan.channel is not None:
                        sig = np.delete(sig, plan.channel, axis=1)
                    on = signal_onset(sig, close, open_, plan.onset)
                    out[name] = np.array([0, close, on, open_, len(actions)], dtype=np.int64)
            except SegmentationError as exc:
                raise InputError(
                    robot_path, f"episode {name!r}", f"cannot segment: {exc}"
                ) from None
        desc = plan.describe(_lerobot_names(data).get("actions"))
    return out, desc


def table_phase_names(
    robot_path: str | Path, phase_names: tuple[str, ...] | None = None
) -> tuple[str, ...]:
    """The phase names a robot phase table gets: ``phase_names`` (four distinct names)
    where given, else the file's (:func:`phase_names_of`).

    Raises:
        UsageError: not four distinct names, or names other than the four the robot file
            already records (its schema, which every other table must follow).
    """
    if phase_names is None:
        return phase_names_of(robot_path)
    names = tuple(n.strip() for n in phase_names)
    if len(names) != 4 or len(set(names)) != 4 or not all(names):
        raise UsageError(
            f"--phase-names {','.join(names)!r}: expected four distinct names (approach, "
            "grasp, manipulation and release phases); another schema is declared with "
            "--schema, e.g. reach,move:close,release:open"
        )
    from egospeedup.episodes import decode_names

    with open_robot_file(Path(robot_path)) as f:
        attrs = f["data"].attrs
        own = decode_names(attrs["phase_names"]) if "phase_names" in attrs else None
    if own and tuple(own) != names:
        raise UsageError(
            f"--phase-names {','.join(names)}: {robot_path} names its phases "
            f"{','.join(own)} (its schema); leave --phase-names out or give those"
        )
    return names


def _schema_names(robot_path: str | Path, schema) -> tuple[str, ...]:
    """A schema's names, which must be the robot file's own where it records some.

    Raises:
        UsageError: names (or an order) other than the file's ``phase_names``.
    """
    from egospeedup.episodes import decode_names

    with open_robot_file(Path(robot_path)) as f:
        attrs = f["data"].attrs
        own = decode_names(attrs["phase_names"]) if "phase_names" in attrs else None
    if own and tuple(own) != tuple(schema.names):
        raise UsageError(
            f"--schema names {','.join(schema.names)}: {robot_path} names its phases "
            f"{','.join(own)} (its schema); give those, in that order"
        )
    return tuple(schema.names)


def segment_to_csv(
    robot_path: str | Path,
    out_path: str | Path,
    phase_names: tuple[str, ...] | None = None,
    **kwargs,
) -> tuple[dict[str, np.ndarray], str, tuple[str, ...]]:
    """Segment a robot file and write the phase table CSV; its phase names are
    ``phase_names`` where given, else the file's schema (:func:`table_phase_names`); with
    ``schema=`` (a :class:`~egospeedup.execution.phases.PhaseSchema`), its phases and
    events (:func:`segment_schema_file`). Returns the boundaries, what the onset was read
    from, and the names written."""
    check_output_path(out_path, [robot_path])
    schema = kwargs.pop("schema", None)
    if schema is not None:
        names = _schema_names(robot_path, schema)
        kwargs.pop("tolerance", None)
        kwargs.pop("onset", None)
        boundaries, desc = segment_schema_file(robot_path, schema, **kwargs)
        write_phase_table(out_path, boundaries, names)
        return boundaries, desc, names
    names = table_phase_names(robot_path, phase_names)
    boundaries, desc = segment_file(robot_path, **kwargs)
    write_phase_table(out_path, boundaries, names)
    return boundaries, desc, names


def segment_schema_file(
    robot_path: str | Path,
    schema,
    *,
    object_key: str | None = None,
    threshold: float = GRIP_THRESHOLD,
    gripper: str | None = None,
) -> tuple[dict[str, np.ndarray], str]:
    """Boundaries of every episode under a declared phase schema (any number of phases,
    each with its start event: :class:`egospeedup.execution.phases.PhaseSchema`), and a
    line saying which signals were used.

    Each episode is fed step by step to the execution library's
    :class:`~egospeedup.execution.phases.PhaseTracker` (``observe(obs[t])``, then
    ``executed(action[t])``), the online rule a trial runs; phase ``p`` starts at the
    first step whose phase is ``p`` or later. Under the paper's schema
    (``approach,grasp:close,manipulate:motion,release:open``) this gives the boundaries
    :func:`segment_file` does with ``--onset object``.

    Raises:
        UsageError: a schema with an ``external`` event (no signal in the file shows it).
        InputError: a missing observation, or an episode in which some phase never
            starts (named, with the phase and its event).
    """
    from egospeedup.execution.phases import PhaseTracker

    robot_path = Path(robot_path)
    external = [n for n, e in zip(schema.names, schema.starts) if e == "external"]
    if external:
        raise UsageError(
            f"--schema: phase {external[0]!r} starts on an external event, which no recorded "
            "signal shows; segment supports close, motion and open (write such boundaries "
            "by hand and pass them with --robot-phases)"
        )
    out: dict[str, np.ndarray] = {}
    with open_robot_file(robot_path) as f:
        data = f["data"]
        names = _segmentable(robot_path, data)
        plan = plan_segmentation(
            robot_path,
            data,
            names[0],
            object_key=object_key,
            gripper=gripper,
            onset="object" if schema.needs_objects else "auto",
        )
        key = plan.key if schema.needs_objects else None
        for name in names:
            actions = read_actions(f, robot_path, name)
            obs = data[name].get("obs")
            if key is not None and (obs is None or key not in obs):
                raise InputError(robot_path, f"episode {name!r}", f"has no obs/{key}")
            values = obs[key][()] if key is not None else None
            tracker = PhaseTracker(schema, key, threshold)
            phase = np.empty(len(actions), dtype=np.int64)
            for t in range(len(actions)):
                if key is not None:
                    try:
                        tracker.observe({key: values[t]})
                    except SegmentationError as exc:
                        raise InputError(robot_path, f"episode {name!r}", str(exc)) from None
                phase[t] = tracker.executed(actions[t, plan.grip_index])
            b = [0] + [int(np.searchsorted(phase, p, side="left")) for p in range(1, len(schema))]
            b.append(len(actions))
            for p in range(1, len(schema)):
                if b[p] >= len(actions) or b[p] <= b[p - 1]:
                    raise InputError(
                        robot_path,
                        f"episode {name!r}",
                        f"cannot segment: phase {schema.names[p]!r} "
                        f"({schema.starts[p]}) never starts after {schema.names[p - 1]!r}",
                    )
            out[name] = np.asarray(b, dtype=np.int64)
        g = f"action {plan.grip_index}"
        desc = f"phases {schema.describe()}: gripper events from {g}" + (
            f", object motion in obs/{key}" if key else ""
        )
    return out, desc


DEGENERATE_STEPS = 2
"""A phase of at most this many recorded steps is degenerate (too short to carry a tempo)."""


def degenerate_phases(
    boundaries: dict[str, np.ndarray], names: list[str], max_steps: int = DEGENERATE_STEPS
) -> list[str]:
    """One line per phase that is degenerate (``<= max_steps`` steps) in any episode: its
    name, in how many, which (the first few), and the median length, so a segmentation
    whose onset or threshold misfires is seen before its boundaries feed ``tempo`` (an
    episode with such a phase gets an extreme ratio for it).

    Args:
        boundaries: episode -> (P+1,) boundaries, as :func:`segment_file` returns them.
        names: the P phase names.
    """
    if not boundaries:
        return []
    eps = list(boundaries)
    lengths = np.stack([np.diff(np.asarray(b)) for b in boundaries.values()])  # (E, P)
    out = []
    for p, name in enumerate(names):
        short = [e for e, n in zip(eps, lengths[:, p]) if n <= max_steps]
        if short:
            few = ", ".join(short[:5]) + (
                f", ... ({len(short) - 5} more)" if len(short) > 5 else ""
            )
            out.append(
                f"phase {name!r} has <= {max_steps} steps in {len(short)} of {len(lengths)} "
                f"episodes ({few}; median {float(np.median(lengths[:, p])):g}); check --onset, "
                "--threshold and --tolerance"
            )
    return out
