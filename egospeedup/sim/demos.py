"""The demonstrators: a careful teleoperator driving the UR5e, and a fast human hand.

**Robot (teleoperation-like).** Moves the TCP through the task's waypoints the way an
operator with a 3D mouse does: velocity control with a trapezoidal speed profile
(``PUCK_RAMP`` s ramps), slowly (free moves 7-10 cm/s, carrying 4.5-6.5 cm/s,
precise moves 2.5-3.5 cm/s), hesitations before
precise moves and gripper actions (0.3-1.0 s, with probability 0.7), a confirmation
wait after closing the gripper (0.6-1.2 s), and low-pass hand noise (1 mm). Each 10 Hz
step the TCP target is turned into joint targets by IK; the recorded action is those
6 joint targets and the gripper command.

**Human.** The same gripper, free-floating (a mocap body, no arm dynamics), recorded at
20 Hz. Every move is a minimum-jerk reach whose duration follows Fitts' law,
``MT = a + b log2(D / W + 1)`` with ``a = 0.1 s``, ``b = 0.15 s/bit`` (typical values for
human reaching), ``D`` the distance and ``W`` the waypoint's tolerance, so precise moves
are slower. Moves carrying a load are also kept under a peak acceleration of
``HUMAN_CARRY_ACCEL`` (people slow down with loose loads). Gripper actions take the time
the fingers need plus a short reaction (0.15 s). Nothing in either model is tuned to a
method's result.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from egospeedup.events import is_closed
from egospeedup.sim import constants as C
from egospeedup.sim.env import UR5eEnv
from egospeedup.sim.ik import TcpIK, down_rotation
from egospeedup.sim.scene import build_hand_spec
from egospeedup.sim.tasks.base import HumanTiming, OperatorTiming, Waypoint


def min_jerk(tau: NDArray) -> NDArray:
    """Minimum-jerk position profile s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 on [0, 1]."""
    t = np.clip(tau, 0.0, 1.0)
    return t**3 * (10 - 15 * t + 6 * t**2)


@dataclass
class Episode:
    """A recorded demonstration."""

    obs: dict[str, NDArray]
    next_obs: dict[str, NDArray] | None
    actions: NDArray
    states: NDArray | None
    success: bool
    failure: str | None
    config: dict


# -------------------------------------------------------------------------------- robot
PUCK_RAMP = 0.3
"""Seconds an operator takes to push the 3D mouse to full deflection (or let it go)."""


def _puck_profile(dist: float, speed: float, dt: float) -> NDArray:
    """Progress s in (0, 1] per 10 Hz step of a 3D-mouse move: the TCP speed ramps up over
    ``PUCK_RAMP`` s, cruises at ``speed``, ramps down (a trapezoid, as velocity control
    with a puck gives), at least 0.5 s long."""
    ramp = min(PUCK_RAMP, dist / max(speed, 1e-6))
    cruise = max(dist / speed - ramp, 0.0)
    total = max(cruise + 2 * ramp, 0.5)
    t = np.arange(1, int(np.ceil(total / dt)) + 1) * dt
    t = np.minimum(t, total)
    r = max(ramp, 1e-6)
    v_peak = dist / (cruise + ramp) if cruise + ramp > 0 else 0.0

    def x(tt: NDArray) -> NDArray:
        a = np.minimum(tt, r)
        up = 0.5 * v_peak * a**2 / r
        mid = v_peak * np.clip(tt - r, 0.0, cruise)
        d = np.clip(tt - r - cruise, 0.0, r)
        down = v_peak * d - 0.5 * v_peak * d**2 / r
        return up + mid + down

    return np.clip(x(t) / max(dist, 1e-9), 0.0, 1.0) if dist > 0 else np.ones_like(t)


def _operator_path(
    plan: list[Waypoint],
    start: NDArray,
    start_yaw: float,
    rng: np.random.Generator,
    timing: OperatorTiming,
) -> list[tuple[NDArray, float, float]]:
    """10 Hz TCP targets (pos, yaw, grip) of a careful operator following ``plan``."""
    dt = C.CTRL_DT
    out: list[tuple[NDArray, float, float]] = []
    pos, yaw, grip = np.array(start, dtype=float), start_yaw, 0.0
    noise = np.zeros(3)
    alpha = 0.3  # low-pass factor of the hand noise

    def hold(seconds: float) -> None:
        for _ in range(round(seconds / dt)):
            out.append((pos.copy(), yaw, grip))

    for wp in plan:
        target = np.array(wp.pos)
        if wp.kind in ("precise", "grip") and rng.random() < timing.hesitate_p:
            hold(rng.uniform(*timing.hesitate))
        if wp.kind == "grip":
            grip = wp.grip
            wait = timing.close_wait if is_closed(wp.grip) else timing.open_wait
            hold(C.GRIPPER_SETTLE + rng.uniform(*wait))
            continue
        lo, hi = timing.speed[wp.kind]
        dist = float(np.linalg.norm(target - pos))
        s = _puck_profile(dist, rng.uniform(lo, hi) * timing.phase_speed[wp.phase], dt)
        p0, y0 = pos.copy(), yaw
        n = len(s)
        for k in range(n):
            noise = (1 - alpha) * noise + alpha * rng.normal(0, 0.001, 3)
            scale = 0.0 if wp.kind == "precise" and k > n - 4 else 1.0
            p = p0 + s[k] * (target - p0) + scale * noise
            out.append((p, y0 + s[k] * (wp.yaw - y0), grip))
        pos, yaw = target, wp.yaw
        out.append((pos.copy(), yaw, grip))
    hold(timing.final_hold)
    return out


def run_robot_demo(env: UR5eEnv, config: dict, rng: np.random.Generator) -> Episode:
    """Run the teleoperator on ``config``; return the recorded episode (at 10 Hz)."""
    task = env.task
    ik = TcpIK(env.model, env.arm_qpos, env.arm_dof, env.tcp_site)
    q_start = env.start_qpos(config)
    obs = env.reset(config, arm_qpos=q_start)
    plan = task.plan(config, env.data)
    path = _operator_path(plan, np.array(config["tcp_start"]), 0.0, rng, task.operator)
    monitor = task.monitor(env.data)
    q = q_start
    rec_obs: dict[str, list] = {k: [] for k in obs}
    actions, states = [], []
    for pos, yaw, grip in path:
        q, _ = ik.solve(pos, yaw, q, iters=30)
        action = np.concatenate([q, [grip]])
        for k, v in obs.items():
            rec_obs[k].append(v)
        states.append(env.get_state())
        actions.append(action)
        obs = env.step(action)
        monitor.update()
        if env.stop is not None:  # a demonstration the arm stopped is discarded
            return Episode(
                {}, None, np.zeros((0, C.ACTION_DIM)), None, False, env.stop.kind, config
            )
    success, failure = monitor.outcome()
    rec = {k: np.asarray(v) for k, v in rec_obs.items()}
    return Episode(
        rec,
        {k: np.concatenate([v[1:], np.asarray(obs[k])[None]]) for k, v in rec.items()},
        np.asarray(actions),
        np.asarray(states),
        success,
        failure,
        config,
    )


# -------------------------------------------------------------------------------- human
class HandEnv:
    """The human stand-in: the gripper on a mocap body, stepped at the physics rate."""

    def __init__(self, task: str) -> None:
        from egospeedup.sim import tasks

        self.task = task = tasks.get(task)
        self.model = build_hand_spec(task.add_objects).compile()
        self.data = mujoco.MjData(self.model)
        self.mocap = int(self.model.body("hand").mocapid[0])
        fid = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, n) for n in C.FINGER_JOINTS]
        self.finger_qpos = np.array([self.model.jnt_qposadr[j] for j in fid])
        self.tcp_site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, C.TCP_SITE)
        task.bind(self.model)
        self.sim_dt = float(self.model.opt.timestep)
        self.pads = [self.model.geom(f"{n}_pad").id for n in C.FINGER_JOINTS]

    def tracks(self) -> NDArray:
        """(9,) what a hand tracker records of this frame (m): the two fingertip pads
        (the "thumb" and "index"), then the manipulated object's centre."""
        d = self.data
        return np.concatenate(
            [d.geom_xpos[self.pads[0]], d.geom_xpos[self.pads[1]], self.task.object_point(d)]
        )

    def set_pose(self, tcp: NDArray, yaw: float) -> None:
        r = down_rotation(yaw)
        flange = tcp - r[:, 2] * C.TCP_OFFSET
        q = np.empty(4)
        mujoco.mju_mat2Quat(q, r.ravel())
        self.data.mocap_pos[self.mocap] = flange
        self.data.mocap_quat[self.mocap] = q

    def reset(self, config: dict) -> None:
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.finger_qpos] = C.GRIPPER_STROKE / 2
        d.ctrl[:] = C.GRIPPER_STROKE / 2
        self.task.apply_config(m, d, config)
        self.set_pose(np.array(config["tcp_start"]), 0.0)
        qa = m.jnt_qposadr[m.joint("hand_free").id]
        d.qpos[qa : qa + 3] = d.mocap_pos[self.mocap]
        d.qpos[qa + 3 : qa + 7] = d.mocap_quat[self.mocap]
        mujoco.mj_forward(m, d)
        for _ in range(int(C.OBJECT_SETTLE_S / self.sim_dt)):
            mujoco.mj_step(m, d)
        d.time = 0.0


def _human_moves(
    plan: list[Waypoint], start: NDArray, timing: HumanTiming
) -> list[tuple[Waypoint, float]]:
    """(waypoint, duration) of each human move under the stated timing model."""
    out = []
    pos = np.array(start, dtype=float)
    for wp in plan:
        if wp.kind == "grip":
            reaction = timing.grip_reaction[0 if is_closed(wp.grip) else 1]
            out.append((wp, C.GRIPPER_STROKE / 2 / C.GRIPPER_SPEED + reaction))
            continue
        dist = float(np.linalg.norm(np.array(wp.pos) - pos))
        dur = timing.fitts_time(dist, wp.width, wp.phase)
        if wp.kind == "carry":  # min-jerk peak acceleration is 5.77 D / T^2
            dur = max(dur, float(np.sqrt(5.77 * dist / timing.carry_accel)))
        out.append((wp, dur))
        pos = np.array(wp.pos)
    return out


def run_human_demo(hand: HandEnv, config: dict) -> Episode:
    """Run the human model on ``config``; record gripper command and object state at 20 Hz."""
    task, m, d = hand.task, hand.model, hand.data
    hand.reset(config)
    plan = task.plan(config, d)
    timing = task.human
    moves = _human_moves(plan, np.array(config["tcp_start"]), timing)
    rec_every = round(C.HUMAN_DT / hand.sim_dt)
    monitor = task.monitor(d)
    pos, yaw, grip = np.array(config["tcp_start"], dtype=float), 0.0, 0.0
    grips, objs, tracks = [], [], []
    key = task.motion_key()
    step = 0

    def advance(p: NDArray, y: float, g: float) -> None:
        nonlocal step
        if step % rec_every == 0:
            grips.append(g)
            objs.append(task.object_obs(d)[key])
            tracks.append(hand.tracks())
            monitor.update()
        hand.set_pose(p, y)
        target = (1.0 - g) * C.GRIPPER_STROKE / 2
        f = d.ctrl[:2]
        d.ctrl[:2] = f + np.clip(
            target - f, -C.GRIPPER_SPEED * hand.sim_dt, C.GRIPPER_SPEED * hand.sim_dt
        )
        mujoco.mj_step(m, d)
        step += 1

    for wp, dur in [*moves, (plan[-1], timing.final_hold)]:
        n = max(1, round(dur / hand.sim_dt))
        p0, y0 = pos.copy(), yaw
        if wp.kind == "grip":
            grip = wp.grip
        s = min_jerk(np.arange(1, n + 1) / n)
        target = np.array(wp.pos)
        for k in range(n):
            advance(p0 + s[k] * (target - p0), y0 + s[k] * (wp.yaw - y0), grip)
        pos, yaw = target, wp.yaw
    success, failure = monitor.outcome()
    obs = {"gripper_cmd": np.asarray(grips), key: np.asarray(objs), "tracks": np.asarray(tracks)}
    return Episode(obs, None, np.asarray(grips)[:, None], None, success, failure, config)
