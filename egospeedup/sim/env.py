"""The UR5e environment: reset, step one 10 Hz control period, observe, save/restore state.

The servo (like the real arm's): each action gives 6 joint-position targets and a gripper
command. Within a control period the joint reference moves linearly from the previous
reference to the target at the physics rate, with its speed capped at the UR5e's limit
(pi rad/s; a target farther than the cap allows is reached in later periods). Position
and velocity actuators track the reference and its velocity; gravity is compensated
through the actuators, within the model's torque limits. The finger references move at
the Hand-E's maximum speed toward the commanded opening; grip force is limited.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from egospeedup.sim import constants as C
from egospeedup.sim.scene import build_model

STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


class UR5eEnv:
    """One task's simulation (``task``: ``"block"`` or ``"rope"``).

    Attributes:
        model, data: the MuJoCo model and data.
        sim_dt, ctrl_dt: physics step and control period (s), kept separate.
        n_substeps: physics steps per control period.
    """

    def __init__(self, task: str, ctrl_dt: float = C.CTRL_DT) -> None:
        from egospeedup.sim.tasks import make_task

        # each environment binds its own task instance (ids are per model)
        self.task = task = make_task(task)
        self.model = build_model(task.add_objects)
        self.data = mujoco.MjData(self.model)
        self.sim_dt = float(self.model.opt.timestep)
        self.ctrl_dt = float(ctrl_dt)
        self.n_substeps = round(self.ctrl_dt / self.sim_dt)
        m = self.model
        jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in C.ARM_JOINTS]
        fid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in C.FINGER_JOINTS]
        self.arm_qpos = np.array([m.jnt_qposadr[j] for j in jid])
        self.arm_dof = np.array([m.jnt_dofadr[j] for j in jid])
        self.finger_qpos = np.array([m.jnt_qposadr[j] for j in fid])
        self.tcp_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, C.TCP_SITE)
        self._ramp = (np.arange(1, self.n_substeps + 1) / self.n_substeps)[:, None]
        task.bind(m)

    # ----------------------------------------------------------------- state
    def reset(self, config: dict, arm_qpos: NDArray | None = None) -> dict[str, NDArray]:
        """Reset to a task configuration; the arm at ``arm_qpos`` (default: home), gripper open."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        q = np.asarray(C.HOME_QPOS if arm_qpos is None else arm_qpos, dtype=np.float64)
        d.qpos[self.arm_qpos] = q
        d.qpos[self.finger_qpos] = C.GRIPPER_STROKE / 2
        self.task.apply_config(m, d, config)
        d.ctrl[C.CTRL_ARM] = q
        d.ctrl[C.CTRL_ARM_VEL] = 0.0
        d.ctrl[C.CTRL_FINGERS] = C.GRIPPER_STROKE / 2
        mujoco.mj_forward(m, d)
        # let objects settle on the table with the arm holding still
        for _ in range(int(C.OBJECT_SETTLE_S / self.sim_dt)):
            mujoco.mj_step(m, d)
        d.time = 0.0
        return self.observe()

    def start_qpos(self, config: dict) -> NDArray[np.float64]:
        """The arm configuration that puts the TCP at ``config["tcp_start"]``, pointing down."""
        from egospeedup.sim.ik import TcpIK

        ik = TcpIK(self.model, self.arm_qpos, self.arm_dof, self.tcp_site)
        q, _ = ik.solve(np.array(config["tcp_start"]), 0.0, np.array(C.HOME_QPOS))
        return q

    def reset_to(self, config: dict) -> dict[str, NDArray]:
        """Reset to a task configuration with the arm at the configuration's start pose."""
        return self.reset(config, arm_qpos=self.start_qpos(config))

    def get_state(self) -> NDArray[np.float64]:
        """Flattened simulator state (mjSTATE_INTEGRATION: time, qpos, qvel, act, ctrl, mocap, ...)."""
        s = np.empty(mujoco.mj_stateSize(self.model, STATE_SPEC))
        mujoco.mj_getState(self.model, self.data, s, STATE_SPEC)
        return s

    def set_state(self, state: NDArray) -> dict[str, NDArray]:
        """Restore a state from :meth:`get_state` (the servo reference is ``ctrl``)."""
        state = np.asarray(state, dtype=np.float64)
        if state.shape != (mujoco.mj_stateSize(self.model, STATE_SPEC),):
            raise ValueError(
                f"state has shape {state.shape}; this model's state has "
                f"{mujoco.mj_stateSize(self.model, STATE_SPEC)} values"
            )
        mujoco.mj_setState(self.model, self.data, state, STATE_SPEC)
        mujoco.mj_forward(self.model, self.data)
        return self.observe()

    # ------------------------------------------------------------------ step
    def step(self, action: NDArray) -> dict[str, NDArray]:
        """Apply one action for one control period (``n_substeps`` physics steps)."""
        a = np.asarray(action, dtype=np.float64)
        m, d = self.model, self.data
        q0 = d.ctrl[C.CTRL_ARM].copy()
        delta = a[C.ARM_ACTION] - q0
        cap = C.JOINT_SPEED_LIMIT * self.ctrl_dt
        biggest = np.abs(delta).max()
        if biggest > cap:
            delta *= cap / biggest
        f0 = d.ctrl[C.CTRL_FINGERS].copy()
        grip = float(np.clip(a[C.GRIPPER_ACTION], 0.0, 1.0))
        f_target = (1.0 - grip) * C.GRIPPER_STROKE / 2
        fcap = C.GRIPPER_SPEED * self.ctrl_dt
        fdelta = np.clip(f_target - f0, -fcap, fcap)
        q_sched = q0 + self._ramp * delta
        f_sched = f0 + self._ramp * fdelta
        d.ctrl[C.CTRL_ARM_VEL] = delta / self.ctrl_dt
        ctrl = d.ctrl
        step = mujoco.mj_step
        for k in range(self.n_substeps):
            ctrl[C.CTRL_ARM] = q_sched[k]
            ctrl[C.CTRL_FINGERS] = f_sched[k]
            step(m, d)
        return self.observe()

    # --------------------------------------------------------------- observe
    def observe(self) -> dict[str, NDArray]:
        """Low-dimensional observations: joint positions, gripper opening (m), the TCP
        position (world frame, m), the object state, and the task's object positions
        relative to the TCP (as robomimic's ``robot0_eef_pos`` / ``gripper_to_cube_pos``)."""
        d = self.data
        tcp = d.site_xpos[self.tcp_site].copy()
        obs = {
            "joint_pos": d.qpos[self.arm_qpos].copy(),
            "gripper": np.array([d.qpos[self.finger_qpos].sum()]),
            "tcp_pos": tcp,
        }
        obs.update(self.task.object_obs(d))
        x_axis = d.site_xmat[self.tcp_site][[0, 3]]  # the TCP frame's x axis, world x and y
        obs.update(self.task.relative_obs(d, tcp, float(np.arctan2(x_axis[1], x_axis[0]))))
        return obs

    def arm_qpos_now(self) -> NDArray[np.float64]:
        return self.data.qpos[self.arm_qpos].copy()

    def has_nan(self) -> bool:
        d = self.data
        return bool(np.isnan(d.qpos).any() or np.isnan(d.qvel).any())
