"""Rope: grasp a curved rope at one end and pull it straight.

A rope of capsules joined by ball joints lies in a curve; it is grasped at one end and
pulled straight. Success: end-to-end distance >= ``STRAIGHT_FRACTION`` of its length,
gripper open and off the rope. Failure: ``grasping`` (the rope never followed the
gripper) or ``straightening`` (it did, but ended not straight enough).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from egospeedup.sim import constants as C
from egospeedup.sim.tasks.base import (
    HumanTiming,
    OperatorTiming,
    Task,
    Waypoint,
    contacts,
    free_joint_addr,
    tcp_start,
    wrap_half_turn,
    yaw_quat,
)

if TYPE_CHECKING:
    import mujoco

ROPE_SEGMENTS = 16
ROPE_SEG_LEN = 0.03
ROPE_RADIUS = 0.008
ROPE_LENGTH = ROPE_SEGMENTS * ROPE_SEG_LEN
ROPE_SEG_MASS = 0.008
"""kg per segment: 0.27 kg/m."""
ROPE_JOINT_DAMPING = 0.002
"""Viscous damping of each joint between segments (N m s / rad): a bending resistance
that grows with the bending speed (docs/simulation.md: what it does at speed)."""
MOTIONS = ("drag", "swing")
"""How the demonstrators straighten the rope (:meth:`RopeTask.plan`): ``drag`` it along
the table (the task's), or ``swing`` it (lift the grasped end in an arc and lay it down)."""
SWING_HEIGHT = 0.25
"""Top of the swing's arc (m above the table): about half the rope's length hangs off
the table there."""
STRAIGHT_FRACTION = 0.85
"""Success threshold: end-to-end distance / rope length."""
GRASP_SEGMENT = 0
"""The segment the demonstrators grasp (across its middle): the rope's end segment. A grasp
one segment in (as before) leaves a 45 mm tail that the drag folds back onto the rope:
the robot demonstrator then failed the straightness check in 14 of 30 seeded attempts and
the human model in 5 of 20; on the end segment 2 of 30 and 2 of 20 (the same seeded
configurations; ``bench/rope_demonstrator.py`` measures it)."""
DRAG_REACH = 1.02
"""The demonstrators drag the grasp point to this many rope lengths from where the far end
lay at the start, along the line from the far end through the grasp (just past taut). A
longer drag (1.4) straightened the robot's rope in 30 of 30 attempts but made the human
model's fast swing whip it (1 of 20 straight), so both keep 1.02."""


class RopeTask(Task):
    """Grasp a curved rope near one end and straighten it."""

    name = "rope"
    phase_names = ("approach", "grasp", "straighten", "release")
    failure_kinds = ("grasping", "straightening")
    grasp_failure = "grasping"
    grasp_target_key = "grasp_rel"
    time_limit = 40.0
    paper_nominal_time = 14.76
    paper_tempo = (6.0, 3.6, 4.6, 1.0)
    bundled_demos = (240, 40)  # Nominal underfits on 80 (docs/simulation.md)
    # Set to ~14.8 s (paper_nominal_time); a long, careful approach and grasp check on the
    # thin rope, a brisk release (so that the release tempo clamps to ~1, paper_tempo).
    operator = OperatorTiming(
        speed={"free": (0.115, 0.16), "carry": (0.045, 0.065), "precise": (0.035, 0.045)},
        hesitate_p=0.7,
        hesitate=(0.3, 1.0),
        close_wait=(1.2, 1.8),
        open_wait=(0.1, 0.3),
        final_hold=0.2,
        phase_speed=(1.0, 1.0, 0.52, 2.0),
    )
    # Fast reaching and a fast swing of the rope, a slow, watchful release, so that the
    # tempo profile is ~6, 3.6, 4.6, 1 (paper_tempo).
    human = HumanTiming(
        fitts_a=(0.03, 0.05, 0.06, 0.1),
        fitts_b=(0.04, 0.05, 0.12, 0.15),
        carry_accel=3.0,
        grip_reaction=(0.05, 0.6),
        final_hold=0.6,
    )

    # the demonstrators' drag when none is given (a task beside Rope sets its own)
    default_drag_reach = DRAG_REACH

    def __init__(
        self,
        drag_reach: float | None = None,
        bending_stiffness: float = 0.0,
        table_friction: float | None = None,
        joint_damping: float = ROPE_JOINT_DAMPING,
        mass_per_length: float | None = None,
        motion: str = "drag",
        swing_height: float = SWING_HEIGHT,
    ) -> None:
        """Variants of the rope for the replay study of ``bench/rope_study.py``; the
        defaults are the task's.

        - ``drag_reach``: how far the demonstrators drag, in rope lengths from the far
          end's start (None: the class's ``default_drag_reach``, Rope's :data:`DRAG_REACH`).
        - ``bending_stiffness``: the rope's flexural rigidity EI (N m^2), as a discrete
          elastic rod with a straight rest shape: each ball joint between segments of
          length l is a rotational spring of stiffness EI / l (N m / rad), so that the
          bending energy of a joint turned by theta is (EI / l) theta^2 / 2, the
          discretised integral of EI kappa^2 / 2 with kappa = theta / l. 0: the task's
          chain, which has none.
        - ``table_friction``: the sliding friction coefficient of rope on table (None:
          the task's, the larger of the rope's 0.7 and the table's 0.8, MuJoCo's default
          combination; the pair keeps its torsional and rolling terms). Given, each rope segment meets the table through an explicit
          contact pair with this coefficient, and only there: the fingers and the rest
          of the scene keep theirs.
        - ``joint_damping``: the viscous damping of each joint between segments
          (N m s / rad; :data:`ROPE_JOINT_DAMPING` the task's).
        - ``mass_per_length``: the rope's mass per length (kg/m, > 0; None: the task's,
          ``ROPE_SEG_MASS / ROPE_SEG_LEN`` = 0.27), the same on every segment.
        - ``motion``: how the demonstrators straighten it, one of :data:`MOTIONS`
          (:meth:`plan`); ``swing_height`` the top of the swing's arc (m, > 0).
        """
        for name, v in (
            ("bending_stiffness", bending_stiffness),
            ("table_friction", table_friction),
            ("joint_damping", joint_damping),
        ):
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise ValueError(f"RopeTask: {name} must be finite and >= 0, got {v}")
        for name, v in (("mass_per_length", mass_per_length), ("swing_height", swing_height)):
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"RopeTask: {name} must be finite and > 0, got {v}")
        if motion not in MOTIONS:
            raise ValueError(
                f"RopeTask: motion must be one of {', '.join(MOTIONS)}, got {motion!r}"
            )
        self.drag_reach = self.default_drag_reach if drag_reach is None else drag_reach
        self.bending_stiffness = float(bending_stiffness)
        self.table_friction = table_friction
        self.joint_damping = float(joint_damping)
        self.seg_mass = (
            ROPE_SEG_MASS if mass_per_length is None else float(mass_per_length) * ROPE_SEG_LEN
        )
        self.motion = motion
        self.swing_height = float(swing_height)

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        import mujoco

        G = mujoco.mjtGeom
        parent = spec.worldbody
        for i in range(ROPE_SEGMENTS):
            pos = [0, 0.5, ROPE_RADIUS] if i == 0 else [ROPE_SEG_LEN, 0, 0]
            b = parent.add_body(name=f"rope_{i}", pos=pos)
            if i == 0:
                b.add_freejoint(name="rope_free")
            else:
                b.add_joint(
                    name=f"rope_j{i}",
                    type=mujoco.mjtJoint.mjJNT_BALL,
                    damping=self.joint_damping,
                    stiffness=self.bending_stiffness / ROPE_SEG_LEN,
                    armature=1e-5,
                    frictionloss=1e-4,
                )
            b.add_geom(
                name=f"rope_{i}",
                type=G.mjGEOM_CAPSULE,
                fromto=[0, 0, 0, ROPE_SEG_LEN, 0, 0],
                size=[ROPE_RADIUS, 0, 0],
                mass=self.seg_mass,
                rgba=[0.2, 0.55, 0.25, 1],
                friction=[0.7, 0.005, 0.0005],
                condim=4,
            )
            parent = b
        if self.table_friction is not None:
            for i in range(ROPE_SEGMENTS):
                spec.add_exclude(bodyname1="world", bodyname2=f"rope_{i}")
                spec.add_pair(
                    geomname1=f"rope_{i}",
                    geomname2="table",
                    condim=4,
                    friction=[self.table_friction, self.table_friction, 0.01, 0.001, 0.001],
                )

    def bind(self, model: mujoco.MjModel) -> None:
        self.free_q, _ = free_joint_addr(model, "rope_0")
        self.ball_q = [
            int(model.jnt_qposadr[model.joint(f"rope_j{i}").id]) for i in range(1, ROPE_SEGMENTS)
        ]
        self.seg_body = [model.body(f"rope_{i}").id for i in range(ROPE_SEGMENTS)]
        self.rope_geoms = {model.geom(f"rope_{i}").id for i in range(ROPE_SEGMENTS)}
        self.finger_geoms = {model.geom(f"{n}_pad").id for n in C.FINGER_JOINTS}

    def sample_config(self, rng: np.random.Generator) -> dict:
        # a smooth planar curve: heading changes drawn from a random low-order profile,
        # total turning between ~100 and ~200 degrees (U and S shapes)
        k = np.arange(ROPE_SEGMENTS - 1) / (ROPE_SEGMENTS - 2)
        a, b = rng.uniform(1.8, 3.4) * rng.choice([-1, 1]), rng.uniform(-2.0, 2.0)
        turn = (a + b * np.cos(np.pi * k)) / (ROPE_SEGMENTS - 1)
        return {
            "start_xy": [float(rng.uniform(-0.05, 0.05)), float(rng.uniform(0.42, 0.5))],
            "heading": float(rng.uniform(-np.pi, np.pi)),
            "turns": [float(t) for t in turn],
            "tcp_start": tcp_start(rng),
        }

    def apply_config(self, model: mujoco.MjModel, data: mujoco.MjData, config: dict) -> None:
        pts = self.curve_points(config)
        center = pts.mean(axis=0)
        shift = np.array(config["start_xy"]) - center[:2] + np.array([-0.05, 0.0])
        data.qpos[self.free_q : self.free_q + 3] = [
            pts[0, 0] + shift[0],
            pts[0, 1] + shift[1],
            ROPE_RADIUS,
        ]
        data.qpos[self.free_q + 3 : self.free_q + 7] = yaw_quat(config["heading"])
        for qa, t in zip(self.ball_q, config["turns"]):
            data.qpos[qa : qa + 4] = yaw_quat(t)

    def curve_points(self, config: dict) -> NDArray:
        """(N+1, 2) polyline of the configured curve, starting at the origin."""
        h = config["heading"] + np.concatenate([[0.0], np.cumsum(config["turns"])])
        steps = ROPE_SEG_LEN * np.stack([np.cos(h), np.sin(h)], axis=1)
        return np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)])

    def keypoints(self, data: mujoco.MjData) -> NDArray:
        """(N+1, 3) positions of the segment joints and the far end."""
        pts = [data.xpos[b] for b in self.seg_body]
        last = (
            data.xmat[self.seg_body[-1]].reshape(3, 3)[:, 0] * ROPE_SEG_LEN
            + data.xpos[self.seg_body[-1]]
        )
        return np.vstack([*pts, last])

    def object_obs(self, data: mujoco.MjData) -> dict[str, NDArray]:
        kp = self.keypoints(data)[::2]
        return {"rope_keypoints": kp.ravel().copy()}

    def relative_obs(self, data: mujoco.MjData, tcp: NDArray, tcp_yaw: float) -> dict[str, NDArray]:
        """The task relative to the gripper, as Block's ``block_rel``/``tray_rel``:
        ``grasp_rel`` the grasp point (middle of segment ``GRASP_SEGMENT``) and ``far_rel``
        the rope's far end (the point the straightening pulls away from), minus the TCP
        position (m); ``grasp_yaw`` (1,) the wrist turn (rad, in [-pi/2, pi/2)) from the
        TCP's yaw to the grasp yaw across the grasp segment (:meth:`grasp_yaw`), the turn
        the demonstrator makes on its way down."""
        kp = self.keypoints(data)
        return {
            "grasp_rel": self.grasp_point(kp) - tcp,
            "far_rel": kp[-1] - tcp,
            "grasp_yaw": np.array([wrap_half_turn(self.grasp_yaw(kp) - tcp_yaw)]),
        }

    @staticmethod
    def grasp_point(kp: NDArray) -> NDArray:
        """(3,) the grasp point of the keypoints ``kp`` (N+1, 3): the middle of segment
        ``GRASP_SEGMENT``."""
        return 0.5 * (kp[GRASP_SEGMENT] + kp[GRASP_SEGMENT + 1])

    @staticmethod
    def grasp_yaw(kp: NDArray) -> float:
        """World yaw (rad, in [-pi/2, pi/2)) of a grasp across segment ``GRASP_SEGMENT`` of
        the keypoints ``kp`` (N+1, 3): the fingers close perpendicular to the segment."""
        seg_dir = kp[GRASP_SEGMENT + 1, :2] - kp[GRASP_SEGMENT, :2]
        return wrap_half_turn(np.arctan2(seg_dir[1], seg_dir[0]) + np.pi / 2)

    def motion_key(self) -> str:
        return "rope_keypoints"

    def object_point(self, data: mujoco.MjData) -> NDArray:
        """(3,) the manipulated part's centre, as a tracker would follow it: the grasp
        point (middle of segment ``GRASP_SEGMENT``)."""
        return self.grasp_point(self.keypoints(data))

    def end_to_end(self, data: mujoco.MjData) -> float:
        kp = self.keypoints(data)
        return float(np.linalg.norm(kp[-1, :2] - kp[0, :2]))

    def plan(self, config: dict, data: mujoco.MjData) -> list[Waypoint]:
        """The demonstrators' waypoints: down to the grasp on the end segment, close, then
        straighten, open and lift away. Straighten by ``drag``: lift the end 5 cm and pull
        it along the line from the far end through the grasp to ``drag_reach`` rope
        lengths from the far end, and set it down. By ``swing``: the same line and goal,
        but the end travels an arc, lifted to ``swing_height`` halfway along and lowered
        onto the table at the goal, so that the rope hanging from it is laid down ahead of
        the part still lying (the humans' swing, at whatever speed the arm executes it)."""
        kp = self.keypoints(data)
        g = self.grasp_point(kp)
        yaw = self.grasp_yaw(kp)  # the demonstrator starts at yaw 0: a turn of at most 90 deg
        far = kp[-1, :2]
        away = g[:2] - far
        away /= np.linalg.norm(away) + 1e-9
        goal = far + away * (ROPE_LENGTH * self.drag_reach)
        z_grasp, z_pre, z_drag = 0.019, 0.08, 0.05
        mid = 0.5 * (g[:2] + goal)
        arc = [Waypoint((mid[0], mid[1], self.swing_height), yaw, 1.0, "free", 0.05, 2)]
        straighten = [
            Waypoint((g[0], g[1], z_drag), yaw, 1.0, "carry", 0.02, 2),
            *(arc if self.motion == "swing" else []),
            Waypoint((goal[0], goal[1], z_drag), yaw, 1.0, "free", 0.05, 2),
        ]
        return [
            Waypoint((g[0], g[1], z_pre), yaw, 0.0, "free", 0.02, 0),
            Waypoint((g[0], g[1], z_grasp), yaw, 0.0, "precise", 0.004, 0),
            Waypoint((g[0], g[1], z_grasp), yaw, 1.0, "grip", 0.0, 1),
            *straighten,
            Waypoint((goal[0], goal[1], z_grasp + 0.005), yaw, 1.0, "precise", 0.01, 2),
            Waypoint((goal[0], goal[1], z_grasp + 0.005), yaw, 0.0, "grip", 0.0, 3),
            Waypoint((goal[0], goal[1], 0.12), yaw, 0.0, "free", 0.05, 3),
        ]

    def monitor(self, data: mujoco.MjData) -> RopeMonitor:
        return RopeMonitor(self, data)


@dataclass
class RopeMonitor:
    task: RopeTask
    data: mujoco.MjData
    held: bool = False
    _z0: float = field(default=0.0)

    def __post_init__(self) -> None:
        self._z0 = float(self.data.xpos[self.task.seg_body[GRASP_SEGMENT]][2])

    def update(self) -> None:
        if self.data.xpos[self.task.seg_body[GRASP_SEGMENT]][2] > self._z0 + 0.015:
            self.held = True

    def _state(self) -> tuple[bool, bool]:
        d, t = self.data, self.task
        straight = t.end_to_end(d) >= STRAIGHT_FRACTION * ROPE_LENGTH
        released = not contacts(d, t.finger_geoms, t.rope_geoms)
        return straight, released

    def success(self) -> bool:
        straight, released = self._state()
        return straight and released

    def outcome(self) -> tuple[bool, str | None]:
        straight, released = self._state()
        if straight and released:
            return True, None
        if not self.held:
            return False, "grasping"
        return False, "straightening"


TASK = RopeTask
