"""Rope, short drag: Rope's rope, with the demonstrators' pull stopping short of taut.

Everything physical is Rope's (:mod:`egospeedup.sim.tasks.rope`): the rope (16 capsules
on ball joints), its friction, the table, the servo, the success check (end-to-end
distance at least 0.85 of the length, the gripper open and off the rope), the failure
kinds, the phases, the time limit, the held-out configurations and the teleoperator's
pace. What differs: the demonstrators drag the grasped end to :data:`DRAG_REACH` = 0.9
rope lengths from where the far end lay (Rope: 1.02, just past taut), and the human
model's shorter swing is timed so that the tempo profile is the paper's Rope profile, as
Rope's is (``human``). A drag that stops short leaves the rope straight only if its own motion
carries the far end on, the temporal demand the paper chose Rope for ("rapid motion can
facilitate straightening"), which the simulated Rope lacks.

The reach is the configuration of the replay study (``bench/rope_study.py``,
``runs/rope_study/``, docs/simulation.md) in which the demonstrator's own paths,
replayed faster, straighten the rope more often: at 0.9 L, 69 of 100 slow demonstrations
straighten it, the same paths at 4x 87 (18 of the 31 failures rescued, none of the 69
successes lost); a limp elastic rod (bending length 2 cm) gains as well (76 to 87).
Frozen before any policy was trained on it.

A sensitivity case, not evidence that speed straightens a rope: the gain comes from the
rope joints' viscous damping (:data:`~egospeedup.sim.tasks.rope.ROPE_JOINT_DAMPING`, a
bending resistance that grows with speed) at one unsourced value; without damping the
faster replays end more bent, at four times it the slow drag succeeds already
(``runs/rope_study/damping/``, docs/simulation.md "Joint damping").
"""

from __future__ import annotations

from dataclasses import replace

from egospeedup.sim.tasks.rope import RopeTask

DRAG_REACH = 0.9
"""The demonstrators drag the grasp point to this many rope lengths from where the far end
lay at the start, along the line from the far end through the grasp (short of taut)."""


class RopeShortTask(RopeTask):
    """Rope with the demonstrators' drag stopping at 0.9 rope lengths."""

    name = "rope_short"
    # Rope's human with a quicker straighten phase (Fitts a = 0.04 s, b = 0.10 s/bit; Rope:
    # 0.06, 0.12): with Rope's own, the shorter drag gave a straighten tempo of 3.9 (24
    # human and 12 robot demonstrations), with these 4.65 (paper_tempo: 4.6); approach,
    # grasp and release are Rope's (6.6, 4.2, 1.0).
    human = replace(
        RopeTask.human,
        fitts_a=(*RopeTask.human.fitts_a[:2], 0.04, RopeTask.human.fitts_a[3]),
        fitts_b=(*RopeTask.human.fitts_b[:2], 0.10, RopeTask.human.fitts_b[3]),
    )

    default_drag_reach = DRAG_REACH


TASK = RopeShortTask
