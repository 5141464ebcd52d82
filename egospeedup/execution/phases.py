"""The phase of a running trial, online, over any declared phase schema.

A phase schema is the ordered phase names (a tempo table's ``phase_name`` column, a
task's phases) and, for each phase after the first, the event that starts it:

- ``close``: the gripper command executed rises above the threshold (the grasp);
- ``motion``: some object point has moved more than the tolerance from where it was when
  the previous phase began (the onset of manipulation);
- ``open``: the gripper command executed falls back to or below the threshold after a
  close (the release);
- ``external``: the control loop says so (``Executor.step(obs, phase=...)``), for a phase
  no signal can tell.

These are the rules of ``egospeedup segment`` (:mod:`egospeedup.events`) applied causally:
a phase starts once its event has been seen, so fed a recorded episode step by step the
tracker gives the segmented phase of every step. A gripper event may pass over ``motion``
phases whose motion was never seen (the object did not move before the release), as an
offline segmentation would fail on them; it never passes over a ``close``, ``open`` or
``external`` phase.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from egospeedup.errors import UsageError
from egospeedup.events import GRIP_THRESHOLD, MOTION_TOLERANCE, is_closed, object_points

EVENTS: tuple[str, ...] = ("close", "motion", "open", "external")
"""The events that can start a phase after the first (module docstring)."""

FOUR_PHASE_EVENTS: tuple[str, ...] = ("start", "close", "motion", "open")
"""The paper's schema (Sec. V-A): approach, grasp (close), manipulation (object motion),
release (open); the first phase starts with the trial."""


@dataclass(frozen=True)
class PhaseSchema:
    """Ordered phases and the event that starts each.

    Attributes:
        names: the phases' names, in order (distinct, >= 1).
        starts: per phase its start event; the first is ``"start"``, every other one of
            :data:`EVENTS`.
        motion_tolerance: metres of object motion a ``motion`` event needs (one value, or
            one per phase; phases without a ``motion`` start ignore theirs).
    """

    names: tuple[str, ...]
    starts: tuple[str, ...]
    motion_tolerance: float | tuple[float, ...] = MOTION_TOLERANCE

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        starts = tuple(str(s) for s in self.starts)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "starts", starts)
        if not names:
            raise UsageError("a phase schema needs at least one phase")
        if len(set(names)) < len(names):
            raise UsageError(f"a phase schema repeats a phase name: {', '.join(names)}")
        if len(starts) != len(names):
            raise UsageError(
                f"a phase schema of {len(names)} phases ({', '.join(names)}) needs "
                f"{len(names)} start events, got {len(starts)} ({', '.join(starts)})"
            )
        if starts[0] != "start":
            raise UsageError(
                f"the first phase {names[0]!r} starts with the trial; its event must be "
                f"'start', got {starts[0]!r}"
            )
        for n, s in zip(names[1:], starts[1:]):
            if s not in EVENTS:
                raise UsageError(
                    f"phase {n!r} starts on {s!r}; expected one of {', '.join(EVENTS)}"
                )
        tol = self.motion_tolerance
        tols = (float(tol),) * len(names) if np.isscalar(tol) else tuple(float(t) for t in tol)
        if len(tols) != len(names) or not all(np.isfinite(t) and t > 0 for t in tols):
            raise UsageError(
                f"motion_tolerance must be one positive number or one per phase "
                f"({len(names)}), got {tol}"
            )
        object.__setattr__(self, "motion_tolerance", tols)

    @classmethod
    def parse(cls, spec: str, tolerance: float = MOTION_TOLERANCE) -> PhaseSchema:
        """A schema from text: ``name:event,name:event,...``, the first event ``start``
        (may be left out), ``motion@0.05`` for a motion event with its own tolerance (m;
        ``tolerance`` where none is given).

        Example: ``reach,move:close,release:open``.
        """
        names, starts, tols = [], [], []
        for i, part in enumerate(p.strip() for p in str(spec).split(",")):
            if not part:
                raise UsageError(f"phase schema {spec!r} has an empty entry; expected name:event")
            name, _, event = part.partition(":")
            event = event.strip() or ("start" if i == 0 else "")
            ev, _, tol = event.partition("@")
            try:
                tols.append(float(tol) if tol else float(tolerance))
            except ValueError:
                raise UsageError(
                    f"phase schema {spec!r}: {part!r} has tolerance {tol!r}; expected metres"
                ) from None
            names.append(name.strip())
            starts.append(ev.strip())
        return cls(tuple(names), tuple(starts), tuple(tols))

    @classmethod
    def four_phase(cls, names: Sequence[str]) -> PhaseSchema:
        """The paper's schema (:data:`FOUR_PHASE_EVENTS`) under the given four names."""
        return cls(tuple(names), FOUR_PHASE_EVENTS)

    def __len__(self) -> int:
        return len(self.names)

    def index(self, phase: int | str) -> int:
        """A phase's index from its index or its name.

        Raises:
            UsageError: neither an index of the schema nor one of its names.
        """
        if isinstance(phase, (int, np.integer)) and not isinstance(phase, bool):
            if 0 <= int(phase) < len(self.names):
                return int(phase)
        elif isinstance(phase, str) and phase in self.names:
            return self.names.index(phase)
        raise UsageError(
            f"phase {phase!r} is not in the schema; expected 0..{len(self.names) - 1} or "
            f"one of {', '.join(self.names)}"
        )

    @property
    def needs_objects(self) -> bool:
        """Whether a ``motion`` event needs object observations."""
        return "motion" in self.starts

    def describe(self) -> str:
        return ", ".join(f"{n}:{s}" for n, s in zip(self.names, self.starts))

    def record(self) -> dict:
        return {
            "names": list(self.names),
            "starts": list(self.starts),
            "motion_tolerance": list(self.motion_tolerance),
        }


class PhaseTracker:
    """The current phase of a trial from what the robot executed and observed.

    Call :meth:`observe` with each observation (before its action is chosen) and
    :meth:`executed` with the gripper command sent; :meth:`set` for an ``external``
    event (or to override). Fed a recorded episode step by step (``observe(obs[t])`` then
    ``executed(action[t])``), :attr:`phase` after step ``t`` is the phase of step ``t``
    of the segmented boundaries; a plan at step ``t`` sees the phase before
    ``executed(action[t])`` (a gripper event takes effect from the next plan).

    Args:
        schema: the phases and their start events.
        object_key: the observation of the object points (``*_poses``: pos + quat per
            object; ``*_keypoints`` / ``*_pos``: 3 per point; robomimic's ``object``); only
            a schema with a ``motion`` event reads it.
        threshold: gripper command level above which the gripper counts as closed.
    """

    def __init__(
        self,
        schema: PhaseSchema,
        object_key: str | None = None,
        threshold: float = GRIP_THRESHOLD,
    ) -> None:
        if schema.needs_objects and not object_key:
            raise UsageError(
                f"the phase schema ({schema.describe()}) starts a phase on object motion; "
                "name the observation of the object points (object_key)"
            )
        self.schema = schema
        self.object_key = object_key
        self.threshold = float(threshold)
        self.reset()

    def reset(self) -> None:
        self.phase = 0
        self._closed = False
        self._last_pts: NDArray | None = None
        self._anchor: NDArray | None = None  # the object points when the phase began

    def _next(self) -> str | None:
        p = self.phase + 1
        return self.schema.starts[p] if p < len(self.schema) else None

    def _enter(self, phase: int) -> None:
        self.phase = phase
        self._anchor = self._last_pts

    def observe(self, obs) -> int:
        """The observation at a control step (before its action); returns the phase.

        Raises:
            UsageError: a schema with a ``motion`` event and an observation without the
                object key.
        """
        if self.object_key is not None:
            try:
                raw = obs[self.object_key]
            except (KeyError, IndexError, TypeError):
                keys = ", ".join(obs) if isinstance(obs, dict) else type(obs).__name__
                raise UsageError(
                    f"the observation has no {self.object_key!r} (the object points the "
                    f"phase tracker reads); it has {keys}"
                ) from None
            pts = object_points(self.object_key, np.asarray(raw)[None])[0]
            if self._anchor is None:
                self._anchor = pts
            self._last_pts = pts
            if self._next() == "motion":
                tol = self.schema.motion_tolerance[self.phase + 1]
                if np.linalg.norm(pts - self._anchor, axis=-1).max() > tol:
                    self._enter(self.phase + 1)
        return self.phase

    def executed(self, gripper_command: float) -> int:
        """The gripper command executed at this step; returns the phase."""
        closed = is_closed(float(gripper_command), self.threshold)
        event = "close" if closed and not self._closed else None
        if not closed and self._closed:
            event = "open"
        self._closed = closed
        if event is not None:
            for q in range(self.phase + 1, len(self.schema)):
                s = self.schema.starts[q]
                if s == event:
                    self._enter(q)
                    break
                if s != "motion":
                    break
        return self.phase

    def set(self, phase: int | str) -> int:
        """The phase as the control loop knows it (an ``external`` event); returns it."""
        p = self.schema.index(phase)
        if p != self.phase:
            self._enter(p)
        return self.phase
