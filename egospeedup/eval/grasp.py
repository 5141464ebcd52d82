"""Grasp timing of a closed-loop trial: how the gripper closed and lifted.

A picking failure (Block) or a grasping failure (Rope) is decided by the physics; these
measurements say *how* the grasp went, so a failure can be read without a separate
script. :class:`GraspTimer` is fed every control step of a trial (the executed action and
the observation it led to; it only reads them) and returns, at the first closing command:

- ``close_h_mm``: TCP height above the grasp target's centre (the base block's centre;
  the rope's grasp point), mm (the Block demonstrator closes at 5 mm);
- ``close_xy_mm``: horizontal distance from the TCP to the grasp target, mm;
- ``close_speed_mm_s``: TCP speed over the control step that ended at the close, mm/s;
- ``close_track_mrad``: the servo's tracking error at the close, the largest
  ``|target - measured|`` over the six joints after that step, mrad;
- ``lift_steps``: control steps from the close until the TCP has risen :data:`RISE_M`
  above its lowest point since the close (the Block demonstrations hold 13 steps);
- ``lift_opening_mm``: finger opening when that rise is reached (Block: 40 mm closed on
  the base block; less: closed on nothing or on an edge);
- ``reopen``: closed-to-open changes of the command during the trial.

A trial that never closes has ``closed: False`` and the other values None. Pure NumPy
over the observation dicts of :class:`egospeedup.sim.env.UR5eEnv`; no mujoco import.
"""

from __future__ import annotations

import statistics

import numpy as np

from egospeedup.events import is_closed
from egospeedup.sim import constants as C
from egospeedup.sim import tasks

RISE_M = 0.01
"""TCP rise (m) above its lowest point since the close that counts as the lift."""

FIELDS: tuple[str, ...] = (
    "close_h_mm",
    "close_xy_mm",
    "close_speed_mm_s",
    "close_track_mrad",
    "lift_steps",
    "lift_opening_mm",
)
"""The measurements of :class:`GraspTimer` that ``report`` summarises, in order."""


class GraspTimer:
    """Collects one trial's grasp timing; see the module docstring.

    Args:
        task: task name; its ``grasp_target_key`` observation is the grasp target
            minus the TCP position (:class:`egospeedup.sim.tasks.base.Task`).
        ctrl_dt: control period (s).
    """

    def __init__(self, task: str, ctrl_dt: float) -> None:
        self.key, self.ctrl_dt = tasks.task_class(task).grasp_target_key, float(ctrl_dt)
        self.rows: list[tuple] = []
        self._prev_tcp: np.ndarray | None = None

    def start(self, obs: dict) -> None:
        """The observation at the trial's start (before the first action)."""
        self._prev_tcp = np.asarray(obs["tcp_pos"], dtype=np.float64).copy()

    def __call__(self, action: np.ndarray, obs: dict) -> None:
        tcp = np.asarray(obs["tcp_pos"], dtype=np.float64)
        prev = tcp if self._prev_tcp is None else self._prev_tcp
        speed = float(np.linalg.norm(tcp - prev)) / self.ctrl_dt
        track = float(np.max(np.abs(np.asarray(action)[C.ARM_ACTION] - obs["joint_pos"])))
        rel = np.asarray(obs[self.key], dtype=np.float64)
        self.rows.append(
            (
                float(action[C.GRIPPER_ACTION]),
                float(obs["gripper"][0]),
                float(tcp[2]),
                *rel[:3],
                speed,
                track,
            )
        )
        self._prev_tcp = tcp.copy()

    def summary(self) -> dict:
        """The trial's measurements (a JSON-ready dict)."""
        out: dict = {"closed": False, **{f: None for f in FIELDS}, "reopen": 0}
        if not self.rows:
            return out
        a = np.asarray(self.rows)
        grip, opening, z, rel, speed, track = a[:, 0], a[:, 1], a[:, 2], a[:, 3:6], a[:, 6], a[:, 7]
        closed = is_closed(grip)
        out["reopen"] = int(np.sum(closed[:-1] & ~closed[1:]))
        if not closed.any():
            return out
        k = int(np.argmax(closed))
        out.update(
            closed=True,
            close_h_mm=round(-1e3 * float(rel[k, 2]), 2),
            close_xy_mm=round(1e3 * float(np.linalg.norm(rel[k, :2])), 2),
            close_speed_mm_s=round(1e3 * float(speed[k]), 1),
            close_track_mrad=round(1e3 * float(track[k]), 2),
        )
        low = np.minimum.accumulate(z[k:])
        risen = np.nonzero(z[k:] > low + RISE_M)[0]
        if risen.size:
            out["lift_steps"] = int(risen[0])
            out["lift_opening_mm"] = round(1e3 * float(opening[k + risen[0]]), 2)
        return out


def grasp_summary(trials: list[dict]) -> dict:
    """Medians over the trials that closed, per measurement, with the count.

    Args:
        trials: trial records (dicts) with a ``grasp`` entry (those without are skipped).

    Returns:
        ``{"trials": n with grasp records, "closed": n that closed, FIELD: median or None}``.
    """
    recs = [t["grasp"] for t in trials if t.get("grasp")]
    shut = [g for g in recs if g["closed"]]
    out: dict = {"trials": len(recs), "closed": len(shut)}
    for f in FIELDS:
        vals = [g[f] for g in shut if g.get(f) is not None]
        out[f] = statistics.median(vals) if vals else None
    return out
