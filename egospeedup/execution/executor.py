"""The one object a control loop calls: a chunk policy executed at a tempo.

:class:`Executor` owns everything between the newest observation and the action sent:
the observation history, the queue of entries still to execute from the last chunk, the
tempo of the current phase, Eq. (2) on each chunk, the online phase and the gripper's
decoding. It asks the policy for a chunk only when the queue is empty::

    ex = Executor(my_policy, horizon=16, obs_steps=2, tempo=2.0, history="interpolated")
    ex.reset()
    while running:
        action = ex.step(robot.observe())   # once per control period
        robot.send(action)

``my_policy`` is any callable from an (S, D) observation history (oldest first, the
policy's own spacing) to an (H, A) chunk at the pace it was trained at.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence

import numpy as np

from egospeedup.errors import UsageError
from egospeedup.events import GRIP_THRESHOLD, object_keys
from egospeedup.execution.chunk import chunk_at, entries_per_plan, exec_chunk
from egospeedup.execution.gripper import GripperDecoder
from egospeedup.execution.history import HISTORIES, interpolated_history
from egospeedup.execution.limits import limit_walk, plan_disagreement
from egospeedup.execution.phases import PhaseSchema, PhaseTracker
from egospeedup.execution.rotations import RotationSlice
from egospeedup.execution.tempo import ExecTempo, TempoFn

ChunkFn = Callable[[np.ndarray], np.ndarray]
"""A chunk policy: (S, D) observation history, oldest first -> (H, A) chunk."""


def as_exec_tempo(
    tempo: ExecTempo | float | TempoFn | None,
    history: str | None = None,
    entries: int | None = None,
    phase_names: Sequence[str] | None = None,
) -> ExecTempo | None:
    """An :class:`ExecTempo` from a number, a callable or an ExecTempo (None stays None);
    ``history`` and ``entries`` override an ExecTempo's where given."""
    if tempo is None:
        return None
    if isinstance(tempo, ExecTempo):
        if history is None and entries is None:
            return tempo
        return ExecTempo(
            tempo.tempi,
            tempo.phase_names,
            tempo.source,
            history or tempo.history,
            entries if entries is not None else tempo.entries,
            tempo.fn,
        )
    names = tuple(phase_names) if phase_names is not None else None
    if callable(tempo):
        return ExecTempo((), names, "", history or "recorded", entries, tempo)
    return ExecTempo((float(tempo),), None, f"{float(tempo):g}", history or "recorded", entries)


class Executor:
    """A chunk policy executed at a tempo in the caller's control loop.

    At each re-plan (the queue empty) the history is built for the tempo ``v`` of the
    current phase (:data:`~egospeedup.execution.history.HISTORIES`), the policy predicts
    a chunk, and ``entries_per_plan(v, plan_steps, H)`` of its entries resampled by Eq.
    (2) are queued (:func:`~egospeedup.execution.chunk.exec_chunk`); each :meth:`step`
    sends the next one. Without a tempo, or at tempo 1 with the default entries, the
    first ``plan_steps`` entries of each chunk are executed as predicted.

    Args:
        policy: the chunk policy (:data:`ChunkFn`).
        horizon: H, the entries of its chunks.
        obs_steps: S, the observations it conditions on.
        plan_steps: K, its own steps executed per plan (1 <= K <= H).
        tempo: a number >= 1, a callable of the phase index (:data:`TempoFn`), an
            :class:`~egospeedup.execution.tempo.ExecTempo` (a tempo table's), or None.
        history: the history at a tempo (default: the ExecTempo's, else ``recorded``).
        schema: the phases and their start events
            (:class:`~egospeedup.execution.phases.PhaseSchema`), for a per-phase tempo
            whose phase is tracked online; without one the caller passes ``phase`` to
            every :meth:`step`.
        object_key: the observation the schema's ``motion`` event reads (default: the
            first of :func:`egospeedup.events.object_keys` of the first observation).
        gripper: decode the gripper command with hysteresis (None: pass it through).
        gripper_index: the action component of the gripper command (the decoder's index
            where given), which the phase tracker reads.
        grip_threshold: the command level above which the gripper counts as closed.
        rotations: action components that are rotations, resampled on the group.
        obs_keys: for dict observations, the keys concatenated (in order) into the
            history's vector; ``flatten`` instead for any other mapping.
        flatten: observation -> (D,) vector (default: ``obs_keys``, or the array itself).
        ctrl_dt: the control period (s), for the ``substep`` history.
        action_dim: A, checked on every chunk (default: the first chunk's).
        on_reset: called with the trial's seed at every :meth:`reset` (a policy that
            samples reseeds its noise there).
    """

    def __init__(
        self,
        policy: ChunkFn,
        *,
        horizon: int,
        obs_steps: int = 1,
        plan_steps: int | None = None,
        tempo: ExecTempo | float | TempoFn | None = None,
        history: str | None = None,
        schema: PhaseSchema | None = None,
        object_key: str | None = None,
        gripper: GripperDecoder | None = None,
        gripper_index: int = -1,
        grip_threshold: float = GRIP_THRESHOLD,
        rotations: Sequence[RotationSlice] = (),
        obs_keys: Sequence[str] | None = None,
        flatten: Callable[[object], np.ndarray] | None = None,
        ctrl_dt: float = 0.1,
        action_dim: int | None = None,
        on_reset: Callable[[int | None], None] | None = None,
    ) -> None:
        if not callable(policy):
            raise UsageError(f"the policy {policy!r} is not callable")
        if int(horizon) < 1 or int(obs_steps) < 1:
            raise UsageError(f"horizon and obs_steps must be >= 1, got {horizon}, {obs_steps}")
        self.policy = policy
        self.horizon, self.obs_steps = int(horizon), int(obs_steps)
        plan_steps = min(8, self.horizon) if plan_steps is None else int(plan_steps)
        if not 1 <= plan_steps <= self.horizon:
            raise UsageError(
                f"plan_steps {plan_steps} must be between 1 and the policy horizon {self.horizon}"
            )
        self.plan_steps = plan_steps
        if history is not None and history not in HISTORIES:
            raise UsageError(f"history {history!r}; expected one of {', '.join(HISTORIES)}")
        names = schema.names if schema is not None else None
        et = as_exec_tempo(tempo, history, phase_names=names)
        if et is not None and et.is_identity:
            et = None  # tempo 1: the plain execution, bit for bit
        if et is not None and et.history == "substep" and self.obs_steps > 2:
            raise UsageError(
                f"the substep history rebuilds one observation back; the policy conditions "
                f"on {self.obs_steps} (use the interpolated history)"
            )
        if (
            et is not None
            and et.per_phase
            and schema is not None
            and tuple(et.phase_names) != tuple(schema.names)
        ):
            raise UsageError(
                f"the tempo's phases ({', '.join(et.phase_names)}) are not the schema's "
                f"({', '.join(schema.names)})"
            )
        self.exec_tempo = et
        self.schema = schema
        self.object_key = object_key
        self.gripper = gripper
        self.gripper_index = gripper.index if gripper is not None else int(gripper_index)
        self.grip_threshold = float(grip_threshold)
        self.rotations = tuple(rotations)
        if obs_keys is not None and flatten is not None:
            raise UsageError("give obs_keys or flatten, not both")
        self.obs_keys = tuple(obs_keys) if obs_keys is not None else None
        self._flatten = flatten
        self.ctrl_dt = float(ctrl_dt)
        self.action_dim = action_dim
        self.on_reset = on_reset
        self._history: deque[np.ndarray] = deque(maxlen=self.obs_steps)
        self._queue: deque[np.ndarray] = deque()
        self._grip_closed = False
        self._tracker: PhaseTracker | None = None
        self._first_plan = True
        self.last_tempo: float | None = None
        self._advances: deque[float] = deque()  # per queued entry: its advance (limit walk)
        self._advance = 1.0  # the last executed period's advance, in the policy's steps
        self._sent: deque[np.ndarray] = deque(maxlen=2)  # the last two actions sent
        self._last_plan: tuple[np.ndarray, float] | None = None  # chunk, last index sent
        self.last_disagreement: float | None = None

    # ---------------------------------------------------------------- the loop
    def act(self, obs, past: dict | None = None) -> np.ndarray:
        """:meth:`step` without a phase from the loop (the interface of the tool's
        evaluation loop, ``policy.act(obs, past)``)."""
        return self.step(obs, past=past)

    def reset(self, seed: int | None = None) -> None:
        """Forget the history, the queued entries and the phase (start of a trial);
        ``seed`` goes to ``on_reset`` (the policy's own sampling seed), where given."""
        if self.on_reset is not None:
            self.on_reset(seed)
        self._history.clear()
        self._queue.clear()
        self._grip_closed = False
        if self._tracker is not None:
            self._tracker.reset()
        self._first_plan = True
        self.last_tempo = None
        self._advances.clear()
        self._advance = 1.0
        self._sent.clear()
        self._last_plan = None
        self.last_disagreement = None

    @property
    def phase(self) -> int | None:
        """The phase the tempo follows (None for a tempo that does not read it)."""
        return None if self._tracker is None else self._tracker.phase

    @property
    def queued(self) -> int:
        """Entries of the last chunk still to execute (0: the next step re-plans)."""
        return len(self._queue)

    def observe_back(self) -> tuple[float, ...]:
        """Seconds before the next observation at which the ``substep`` history wants the
        state (before a step after which it re-plans; else empty). The loop observes
        there and passes the observations to :meth:`step` as ``past``, by seconds back."""
        if self.exec_tempo is None or self._queue:
            return ()
        return self.exec_tempo.observe_back(self.ctrl_dt)

    def step(self, obs, phase: int | str | None = None, past: dict | None = None) -> np.ndarray:
        """The action (A,) to send for the newest observation.

        Args:
            obs: the observation (a dict of arrays, or an array).
            phase: the current phase as the loop knows it (index or name; a per-phase
                tempo without a schema needs it at every step), overriding the tracker.
            past: the observations :meth:`observe_back` asked for.

        Raises:
            UsageError: an observation without a key the policy or the tracker reads, a
                phase outside the schema, a per-phase tempo with no phase, a chunk of the
                wrong shape or not finite.
        """
        vec = self.flatten(obs)
        if not self._history:
            self._history.extend([vec] * self.obs_steps)
        else:
            self._history.append(vec)
        if self.exec_tempo is None:
            if not self._queue:
                chunk = self._predict(np.stack(self._history))
                self._queue.extend(chunk[: self.plan_steps])
            return self._decode(self._queue.popleft())
        return self._step_at_tempo(obs, phase, past)

    def _step_at_tempo(self, obs, phase, past) -> np.ndarray:
        et = self.exec_tempo
        tracker = self._phase_tracker(obs, phase)
        if tracker is not None:
            tracker.observe(obs)
            if phase is not None:
                tracker.set(phase)
        if not self._queue:
            p = tracker.phase if tracker is not None else None
            v = et.tempo(p if p is not None else (0 if et.per_phase else None))
            self.last_tempo = v
            if et.limits is None:
                hist = self._history_at(v, past)
                self._first_plan = False
                chunk = self._predict(hist)
                n = et.entries or entries_per_plan(v, self.plan_steps, self.horizon)
                self._queue.extend(exec_chunk(chunk, v, n, self.rotations))
            else:
                self._plan_within_limits(v, past)
        action = self._decode(self._queue.popleft())
        if self._advances:
            self._advance = self._advances.popleft()
        self._sent.append(action)
        if tracker is not None:
            tracker.executed(float(action[self.gripper_index]))
        return action

    def _plan_within_limits(self, cap: float, past) -> None:
        """A plan of the limit-aware tempo: the history at the spacing the last period
        had, the chunk walked as fast as the limits allow up to ``cap``
        (:func:`egospeedup.execution.limits.limit_walk`)."""
        et = self.exec_tempo
        hist = self._history_at(max(self._advance, 1.0), past)
        self._first_plan = False
        chunk = self._predict(hist)
        if et.unsure is not None and self._last_plan is not None:
            d = plan_disagreement(*self._last_plan, chunk, et.limits.joints)
            self.last_disagreement = d
            cap = 1.0 + (cap - 1.0) * float(np.exp(-d / et.unsure))
            self.last_tempo = cap
        current = self._sent[-1] if self._sent else None
        last = self._sent[-1] - self._sent[-2] if len(self._sent) == 2 else None
        s = limit_walk(
            chunk,
            self.exec_tempo.limits,
            self.plan_steps,
            self.ctrl_dt,
            cap,
            current=current,
            last_step=last,
            start_tempo=self._advance,
        )
        self._queue.extend(chunk_at(chunk, s, self.rotations))
        self._advances.extend(np.diff(np.concatenate([[-1.0], s])))
        self._last_plan = (chunk, float(s[-1]))

    def _phase_tracker(self, obs, phase) -> PhaseTracker | None:
        """The tracker, made at the first step that needs one."""
        if self._tracker is not None:
            return self._tracker
        et = self.exec_tempo
        if not et.per_phase and et.fn is None:
            return None
        schema = self.schema
        if schema is None:
            if et.phase_names is None:
                return None  # a callable of no phase: it gets None
            if phase is None:
                raise UsageError(
                    f"a per-phase tempo ({', '.join(et.phase_names)}) needs the phase: pass "
                    "phase= to every step, or give the executor a phase schema"
                )
            schema = PhaseSchema(
                et.phase_names, ("start",) + ("external",) * (len(et.phase_names) - 1)
            )
        key = self.object_key
        if schema.needs_objects and key is None:
            found = object_keys(list(obs)) if isinstance(obs, dict) else []
            if not found:
                have = ", ".join(obs) if isinstance(obs, dict) else "an array"
                raise UsageError(
                    f"the phase schema ({schema.describe()}) finds a phase from object "
                    f"motion; the observation has no object key (*_poses, *_keypoints, "
                    f"object, *_pos; it has {have}); pass object_key"
                )
            key = found[0]
        self._tracker = PhaseTracker(
            schema, key if schema.needs_objects else None, self.grip_threshold
        )
        return self._tracker

    def _history_at(self, v: float, past: dict | None) -> np.ndarray:
        """The (S, D) history for a plan at tempo ``v``."""
        hist = np.stack(self._history)
        history = self.exec_tempo.history
        if history == "recorded" or self.obs_steps == 1 or v == 1.0:
            return hist
        if history == "interpolated":
            return interpolated_history(hist, v, self.obs_steps)
        back = self.ctrl_dt / v
        if past is None or back not in past:
            if self._first_plan:
                return hist  # the trial's first plan: the history is the first observation
            raise UsageError(
                f"the substep history needs the observation {back:.4f} s back (the control "
                "loop passes observe_back() to the robot or simulation and its observations "
                "to step as past)"
            )
        out = hist.copy()
        out[-2] = self.flatten(past[back])
        return out

    # ---------------------------------------------------------------- pieces
    def flatten(self, obs) -> np.ndarray:
        """One observation -> the (D,) vector of the history."""
        if self._flatten is not None:
            return self._flatten(obs)
        if isinstance(obs, dict):
            if self.obs_keys is None:
                raise UsageError(
                    "dict observations need obs_keys (the keys the policy reads, in order) "
                    f"or flatten; the observation has {', '.join(obs)}"
                )
            missing = [k for k in self.obs_keys if k not in obs]
            if missing:
                raise UsageError(
                    f"the observation has no {', '.join(missing)}; the policy reads "
                    f"{', '.join(self.obs_keys)} (it has {', '.join(obs)})"
                )
            return np.concatenate([np.asarray(obs[k]).reshape(-1) for k in self.obs_keys])
        return np.asarray(obs).reshape(-1)

    def _predict(self, hist: np.ndarray) -> np.ndarray:
        chunk = np.asarray(self.policy(hist))
        A = (
            self.action_dim
            if self.action_dim is not None
            else (chunk.shape[-1] if chunk.ndim == 2 else None)
        )
        if chunk.ndim != 2 or chunk.shape != (self.horizon, A):
            raise UsageError(
                f"the policy returned a chunk of shape {chunk.shape}; expected "
                f"({self.horizon}, {A if A is not None else 'A'}): the horizon's entries of "
                "one action each"
            )
        if not np.issubdtype(chunk.dtype, np.floating):
            chunk = chunk.astype(np.float64)
        if not np.isfinite(chunk).all():
            raise UsageError("the policy returned a chunk with NaN or infinite values")
        self.action_dim = A
        return chunk

    def _decode(self, action: np.ndarray) -> np.ndarray:
        if self.gripper is None:
            return action
        out, self._grip_closed = self.gripper.decode(action, self._grip_closed)
        return out
