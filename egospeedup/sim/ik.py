"""Inverse kinematics of the tool centre point: damped least squares on the MuJoCo model.

Target: TCP position ``p`` (3,) and a tool pointing straight down with yaw ``psi`` about
the world z axis, i.e. ``R = Rz(psi) @ diag(1, -1, -1)`` for the TCP frame. Each
iteration solves ``dq = J^T (J J^T + lambda^2 I)^-1 e`` with ``e`` stacking the position
error and the orientation error (axis-angle of ``R_target R^T``).
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray


def down_rotation(yaw: float) -> NDArray[np.float64]:
    """(3, 3) TCP orientation pointing down (-z) with its x axis at ``yaw`` in the table plane."""
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return rz @ np.diag([1.0, -1.0, -1.0])


def _rot_error(r_target: NDArray, r: NDArray) -> NDArray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, (r_target @ r.T).ravel())
    v = np.empty(3)
    mujoco.mju_quat2Vel(v, q, 1.0)
    return v


class TcpIK:
    """IK solver bound to a model; uses its own MjData so the simulation is untouched."""

    def __init__(
        self, model: mujoco.MjModel, arm_qpos: NDArray, arm_dof: NDArray, site: int
    ) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.qadr, self.dadr, self.site = arm_qpos, arm_dof, site
        self.jac_p = np.zeros((3, model.nv))
        self.jac_r = np.zeros((3, model.nv))

    def fk(self, q: NDArray) -> tuple[NDArray, NDArray]:
        d = self.data
        d.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, d)
        return d.site_xpos[self.site].copy(), d.site_xmat[self.site].reshape(3, 3).copy()

    def solve(
        self,
        pos: NDArray,
        yaw: float,
        q_seed: NDArray,
        iters: int = 60,
        tol: float = 1e-4,
        damping: float = 0.03,
    ) -> tuple[NDArray[np.float64], float]:
        """Joint angles reaching (pos, yaw) from ``q_seed``; returns (q, final position error in m)."""
        m, d = self.model, self.data
        q = np.array(q_seed, dtype=np.float64)
        r_t = down_rotation(yaw)
        err_p = np.inf
        for _ in range(iters):
            p, r = self.fk(q)
            e = np.concatenate([pos - p, 0.5 * _rot_error(r_t, r)])
            err_p = float(np.linalg.norm(e[:3]))
            if err_p < tol and np.linalg.norm(e[3:]) < 10 * tol:
                break
            mujoco.mj_comPos(m, d)
            mujoco.mj_jacSite(m, d, self.jac_p, self.jac_r, self.site)
            J = np.vstack([self.jac_p[:, self.dadr], 0.5 * self.jac_r[:, self.dadr]])
            dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
            q += np.clip(dq, -0.3, 0.3)
        return q, err_p
