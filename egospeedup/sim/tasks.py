"""The Block and Rope tasks: objects, configurations, plans, success and failure.

Both have four phases, approach, grasp, manipulation (Block: place, Rope: straighten) and
release (``constants.TASK_PHASES``). Success and failure
are read from the simulator state only (object poses, finger contacts); nothing here
knows which method produced the motion.

Block: a yellow base block carries a loose tower of two red blocks; it is picked and
carried into a tray. Success: the base rests inside the tray, both red blocks still
stacked on it, the gripper open and off the blocks. Failure: ``picking`` (the base is not
in the tray: never lifted, or dropped) or ``unstable_placement`` (the base is in the tray
but the tower fell).

Rope: a rope of capsules joined by ball joints lies in a curve; it is grasped near one
end and pulled straight. Success: end-to-end distance >= ``STRAIGHT_FRACTION`` of its
length, gripper open and off the rope. Failure: ``grasping`` (the rope never followed the
gripper) or ``straightening`` (it did, but ended not straight enough).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np
from numpy.typing import NDArray

from egospeedup.sim import constants as C


@dataclass(frozen=True)
class Waypoint:
    """A TCP target of a plan: position (3,), yaw, gripper command, and the move's kind.

    ``kind`` describes the movement for the demonstrators' timing models: ``free``
    (travel), ``precise`` (a short move to a tight target), ``carry`` (with a load),
    ``grip`` (gripper change only), with ``width`` the target tolerance in metres
    (Fitts' W) and ``phase`` the phase the move belongs to.
    """

    pos: tuple[float, float, float]
    yaw: float
    grip: float
    kind: str
    width: float
    phase: int


def _free_joint_addr(model: mujoco.MjModel, body: str) -> tuple[int, int]:
    b = model.body(body)
    j = model.body_jntadr[b.id]
    return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])


def wrap_half_turn(angle: float) -> float:
    """An angle (rad) wrapped to [-pi/2, pi/2): the two fingers are symmetric, so a grasp
    yaw and the same yaw plus pi are one grasp."""
    return float((angle + np.pi / 2) % np.pi - np.pi / 2)


def _yaw_quat(yaw: float) -> NDArray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def _contacts(data: mujoco.MjData, a: set[int], b: set[int]) -> bool:
    for i in range(data.ncon):
        c = data.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        if (g1 in a and g2 in b) or (g1 in b and g2 in a):
            return True
    return False


# ------------------------------------------------------------------------------ Block
BASE_HALF = (0.02, 0.02, 0.015)
RED_HALF = (0.012, 0.012, 0.02)
"""Half sizes of the red blocks: a slender tower (2.4 x 2.4 x 8 cm) that tips under sustained
horizontal acceleration above about g * 2.4 / 8 = 2.9 m/s^2."""
TRAY_INNER = 0.075  # half size of the tray's inner floor
TRAY_WALL = (0.005, 0.03)  # half thickness, height
TRAY_FLOOR = 0.005


class BlockTask:
    """Pick a base block carrying a two-block tower and place it in a tray."""

    name = "block"
    phase_names = C.TASK_PHASES["block"]
    failure_kinds: tuple[str, ...] = ("picking", "unstable_placement")
    time_limit = 40.0

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        G = mujoco.mjtGeom
        w = spec.worldbody
        base = w.add_body(name="base_block", pos=[0, 0.5, BASE_HALF[2]])
        base.add_freejoint(name="base_block_free")
        base.add_geom(
            name="base_block",
            type=G.mjGEOM_BOX,
            size=list(BASE_HALF),
            rgba=[0.95, 0.8, 0.1, 1],
            mass=0.12,
            friction=[0.9, 0.01, 0.001],
            condim=4,
        )
        for i in (1, 2):
            z = 2 * BASE_HALF[2] + (2 * i - 1) * RED_HALF[2]
            b = w.add_body(name=f"red_{i}", pos=[0, 0.5, z])
            b.add_freejoint(name=f"red_{i}_free")
            b.add_geom(
                name=f"red_{i}",
                type=G.mjGEOM_BOX,
                size=list(RED_HALF),
                rgba=[0.85, 0.1, 0.1, 1],
                mass=0.04,
                friction=[0.6, 0.005, 0.0005],
                condim=4,
            )
        # a mocap body: static in the physics, but its pose is part of the simulator
        # state, so a recorded state restores where the tray was
        tray = w.add_body(name="tray", pos=[0.1, 0.5, 0], mocap=True)
        tray.add_geom(
            name="tray_floor",
            type=G.mjGEOM_BOX,
            size=[TRAY_INNER + 2 * TRAY_WALL[0]] * 2 + [TRAY_FLOOR / 2],
            pos=[0, 0, TRAY_FLOOR / 2],
            rgba=[0.3, 0.45, 0.7, 1],
        )
        t, h = TRAY_WALL
        for k, (dx, dy) in enumerate(((1, 0), (-1, 0), (0, 1), (0, -1))):
            size = [t, TRAY_INNER + 2 * t, h / 2] if dx else [TRAY_INNER + 2 * t, t, h / 2]
            tray.add_geom(
                name=f"tray_wall_{k}",
                type=G.mjGEOM_BOX,
                size=size,
                pos=[dx * (TRAY_INNER + t), dy * (TRAY_INNER + t), h / 2],
                rgba=[0.3, 0.45, 0.7, 1],
            )

    def bind(self, model: mujoco.MjModel) -> None:
        self.addr = {n: _free_joint_addr(model, n) for n in ("base_block", "red_1", "red_2")}
        self.body = {n: model.body(n).id for n in ("base_block", "red_1", "red_2", "tray")}
        self.block_geoms = {model.geom(n).id for n in ("base_block", "red_1", "red_2")}
        self.finger_geoms = {model.geom(f"{n}_pad").id for n in C.FINGER_JOINTS}
        self.tray_body = self.body["tray"]
        self.tray_mocap = int(model.body_mocapid[self.tray_body])

    # configurations
    def sample_config(self, rng: np.random.Generator) -> dict:
        return {
            "block_xy": [float(rng.uniform(-0.30, -0.16)), float(rng.uniform(0.42, 0.56))],
            "block_yaw": float(rng.uniform(-0.4, 0.4)),
            "tray_xy": [float(rng.uniform(0.08, 0.16)), float(rng.uniform(0.42, 0.56))],
            "tcp_start": [
                float(rng.uniform(-0.2, 0.0)),
                float(rng.uniform(0.40, 0.55)),
                float(rng.uniform(0.22, 0.32)),
            ],
        }

    def apply_config(self, model: mujoco.MjModel, data: mujoco.MjData, config: dict) -> None:
        x, y = config["block_xy"]
        q = _yaw_quat(config["block_yaw"])
        zs = {
            "base_block": BASE_HALF[2],
            "red_1": 2 * BASE_HALF[2] + RED_HALF[2] + 0.0005,
            "red_2": 2 * BASE_HALF[2] + 3 * RED_HALF[2] + 0.001,
        }
        for n, z in zs.items():
            qa, _ = self.addr[n]
            data.qpos[qa : qa + 3] = [x, y, z]
            data.qpos[qa + 3 : qa + 7] = q
        data.mocap_pos[self.tray_mocap] = [*config["tray_xy"], 0.0]

    def object_obs(self, data: mujoco.MjData) -> dict[str, NDArray]:
        poses = np.concatenate(
            [
                data.qpos[self.addr[n][0] : self.addr[n][0] + 7]
                for n in ("base_block", "red_1", "red_2")
            ]
        )
        return {"block_poses": poses, "tray_pos": data.xpos[self.tray_body].copy()}

    def relative_obs(self, data: mujoco.MjData, tcp: NDArray, tcp_yaw: float) -> dict[str, NDArray]:
        """The base block's and the tray's positions minus the TCP position (m)."""
        return {
            "block_rel": data.xpos[self.body["base_block"]] - tcp,
            "tray_rel": data.xpos[self.tray_body] - tcp,
        }

    def motion_key(self) -> str:
        return "block_poses"

    def object_point(self, data: mujoco.MjData) -> NDArray:
        """(3,) the manipulated object's centre, as a tracker would follow it: the base
        block (the one the gripper takes)."""
        return data.xpos[self.body["base_block"]].copy()

    # plan for the demonstrators
    def plan(self, config: dict, data: mujoco.MjData) -> list[Waypoint]:
        x, y = config["block_xy"]
        yaw = config["block_yaw"]
        tx, ty = config["tray_xy"]
        z_grasp = 0.02
        z_pre = 0.16
        z_carry = 0.18
        z_place = TRAY_FLOOR + z_grasp + 0.004
        return [
            Waypoint((x, y, z_pre), yaw, 0.0, "free", 0.02, 0),
            Waypoint((x, y, z_grasp), yaw, 0.0, "precise", 0.004, 0),
            Waypoint((x, y, z_grasp), yaw, 1.0, "grip", 0.0, 1),
            Waypoint((x, y, z_carry), yaw, 1.0, "carry", 0.02, 2),
            Waypoint((tx, ty, z_carry), yaw, 1.0, "carry", 0.03, 2),
            Waypoint((tx, ty, z_place), yaw, 1.0, "precise", 0.005, 2),
            Waypoint((tx, ty, z_place), yaw, 0.0, "grip", 0.0, 3),
            Waypoint((tx, ty, z_carry + 0.04), yaw, 0.0, "free", 0.05, 3),
        ]

    # outcome
    def monitor(self, data: mujoco.MjData) -> BlockMonitor:
        return BlockMonitor(self, data)


@dataclass
class BlockMonitor:
    """Tracks a Block episode step by step; :meth:`outcome` classifies it."""

    task: BlockTask
    data: mujoco.MjData
    base_z0: float = 0.0
    lifted: bool = False

    def __post_init__(self) -> None:
        self.base_z0 = float(self.data.xpos[self.task.body["base_block"]][2])

    def update(self) -> None:
        if self.data.xpos[self.task.body["base_block"]][2] > self.base_z0 + 0.02:
            self.lifted = True

    def _state(self) -> tuple[bool, bool, bool]:
        d, t = self.data, self.task
        base = d.xpos[t.body["base_block"]]
        tray = d.xpos[t.tray_body]
        in_tray = bool(
            np.all(np.abs(base[:2] - tray[:2]) < TRAY_INNER)
            and base[2] < TRAY_FLOOR + BASE_HALF[2] + 0.01
        )
        r1, r2 = d.xpos[t.body["red_1"]], d.xpos[t.body["red_2"]]
        stacked = bool(
            np.linalg.norm(r1[:2] - base[:2]) < 0.015
            and np.linalg.norm(r2[:2] - r1[:2]) < 0.015
            and abs(r1[2] - base[2] - (BASE_HALF[2] + RED_HALF[2])) < 0.008
            and abs(r2[2] - r1[2] - 2 * RED_HALF[2]) < 0.008
        )
        released = not _contacts(d, t.finger_geoms, t.block_geoms)
        return in_tray, stacked, released

    def success(self) -> bool:
        in_tray, stacked, released = self._state()
        return in_tray and stacked and released

    def outcome(self) -> tuple[bool, str | None]:
        in_tray, stacked, released = self._state()
        if in_tray and stacked and released:
            return True, None
        if not in_tray or not self.lifted:
            return False, "picking"
        return False, "unstable_placement"


# ------------------------------------------------------------------------------- Rope
ROPE_SEGMENTS = 16
ROPE_SEG_LEN = 0.03
ROPE_RADIUS = 0.008
ROPE_LENGTH = ROPE_SEGMENTS * ROPE_SEG_LEN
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


class RopeTask:
    """Grasp a curved rope near one end and straighten it."""

    name = "rope"
    phase_names = C.TASK_PHASES["rope"]
    failure_kinds: tuple[str, ...] = ("grasping", "straightening")
    time_limit = 40.0

    def add_objects(self, spec: mujoco.MjSpec) -> None:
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
                    damping=0.002,
                    stiffness=0.0,
                    armature=1e-5,
                    frictionloss=1e-4,
                )
            b.add_geom(
                name=f"rope_{i}",
                type=G.mjGEOM_CAPSULE,
                fromto=[0, 0, 0, ROPE_SEG_LEN, 0, 0],
                size=[ROPE_RADIUS, 0, 0],
                mass=0.008,
                rgba=[0.2, 0.55, 0.25, 1],
                friction=[0.7, 0.005, 0.0005],
                condim=4,
            )
            parent = b

    def bind(self, model: mujoco.MjModel) -> None:
        self.free_q, _ = _free_joint_addr(model, "rope_0")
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
            "tcp_start": [
                float(rng.uniform(-0.2, 0.0)),
                float(rng.uniform(0.40, 0.55)),
                float(rng.uniform(0.22, 0.32)),
            ],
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
        data.qpos[self.free_q + 3 : self.free_q + 7] = _yaw_quat(config["heading"])
        for qa, t in zip(self.ball_q, config["turns"]):
            data.qpos[qa : qa + 4] = _yaw_quat(t)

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
        kp = self.keypoints(data)
        g = self.grasp_point(kp)
        yaw = self.grasp_yaw(kp)  # the demonstrator starts at yaw 0: a turn of at most 90 deg
        far = kp[-1, :2]
        away = g[:2] - far
        away /= np.linalg.norm(away) + 1e-9
        goal = far + away * (ROPE_LENGTH * DRAG_REACH)
        z_grasp, z_pre, z_drag = 0.019, 0.08, 0.05
        return [
            Waypoint((g[0], g[1], z_pre), yaw, 0.0, "free", 0.02, 0),
            Waypoint((g[0], g[1], z_grasp), yaw, 0.0, "precise", 0.004, 0),
            Waypoint((g[0], g[1], z_grasp), yaw, 1.0, "grip", 0.0, 1),
            Waypoint((g[0], g[1], z_drag), yaw, 1.0, "carry", 0.02, 2),
            Waypoint((goal[0], goal[1], z_drag), yaw, 1.0, "free", 0.05, 2),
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
        released = not _contacts(d, t.finger_geoms, t.rope_geoms)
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


TASKS = {"block": BlockTask, "rope": RopeTask}

EVAL_SEED_KEY = 915_273_641
"""Root of the held-out evaluation configurations; demonstrations never draw from it."""


def eval_configs(task: str, n: int) -> list[dict]:
    """The task's fixed held-out evaluation configurations (the first ``n`` of them)."""
    t = TASKS[task]()
    return [t.sample_config(np.random.default_rng([EVAL_SEED_KEY, i])) for i in range(n)]


def make_task(name: str):
    """A task by name; raises UsageError listing the valid names."""
    return TASKS[C.check_task(name)]()
