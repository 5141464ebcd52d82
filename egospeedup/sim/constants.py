"""Names and constants of the simulated UR5e set-up, in one place.

Units: metres, seconds, radians, newtons. ``SIM_DT`` is the physics step; ``CTRL_DT``
the robot's control (and recording) period, 10 Hz as in the paper; ``HUMAN_DT`` the
recording period of the human demonstrations, 20 Hz.
"""

from __future__ import annotations

from egospeedup.events import GRIP_THRESHOLD

SIM_DT = 0.002
"""Physics time step (s)."""
CTRL_DT = 0.1
"""Robot control and recording period (s): 10 Hz."""
HUMAN_DT = 0.05
"""Human recording period (s): 20 Hz."""

ARM_JOINTS: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
FINGER_JOINTS: tuple[str, ...] = ("finger_left", "finger_right")
TCP_SITE = "tcp"
HOME_QPOS: tuple[float, ...] = (-1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)

# The arm's rated joint speeds and the limits its servo keeps: egospeedup.sim.servo
# (RATED_JOINT_SPEED, ArmLimits), defined there once.
TYPICAL_TCP_SPEED = 1.0
"""The UR5e's typical TCP speed (m/s) in the same specification: a reference for the
executed TCP speed, not a limit."""
ARM_KP: tuple[float, ...] = (12000.0, 12000.0, 8000.0, 1500.0, 1500.0, 800.0)
"""Position gains of the joint servo (N m / rad): much stiffer than Menagerie's defaults
(2000 / 500), which lag the reference by about 0.2 s."""
ARM_KV: tuple[float, ...] = (600.0, 600.0, 350.0, 40.0, 40.0, 20.0)
"""Velocity gains (N m s / rad), acting on the reference velocity error (feed-forward)."""
ARM_TORQUE_LIMIT: tuple[float, ...] = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
"""Torque limits as in the Menagerie model (N m)."""

GRIPPER_STROKE = 0.05
"""Hand-E stroke: 50 mm between open fingers, 25 mm per finger."""
GRIPPER_SPEED = 0.15
"""Hand-E maximum finger speed (m/s)."""
GRIPPER_FORCE = 60.0
"""Maximum grip force per finger (N)."""
GRIPPER_KP = 4000.0
"""Finger position gain (N/m)."""

ACTION_DIM = 7
"""6 joint-position targets and 1 gripper command (0 open, 1 closed)."""
ARM_ACTION = slice(0, 6)
"""The joint-position targets in an action."""
GRIPPER_ACTION = 6
"""Index of the gripper command in an action."""
GRIPPER_CLOSED_THRESHOLD = GRIP_THRESHOLD
"""A gripper command above this counts as 'closed' (:func:`egospeedup.events.is_closed`,
the one rule, :data:`egospeedup.events.GRIP_THRESHOLD` its one value)."""
TCP_OFFSET = 0.165
"""Tool centre point: between the fingertips, this far from the flange along its axis (m)."""
GRIPPER_SETTLE = 0.5
"""Seconds the operator waits after a gripper command for the fingers to travel (the full
stroke takes 0.025 m / 0.15 m/s = 0.17 s, plus force build-up), before any further wait."""

CTRL_ARM = slice(0, 6)
"""Actuators 0-5: the arm's position servos (their reference is the joint target)."""
CTRL_ARM_VEL = slice(6, 12)
"""Actuators 6-11: the arm's velocity feed-forward."""
CTRL_FINGERS = slice(12, 14)
"""Actuators 12-13: the two fingers' position servos (opening per finger, m)."""
OBJECT_SETTLE_S = 0.3
"""Seconds simulated after a reset, the arm holding still, for objects to rest on the table."""
