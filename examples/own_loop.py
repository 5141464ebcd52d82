"""A chunk policy of one's own, executed faster in one's own 10 Hz control loop.

The robot is a stand-in (a 9-axis arm whose first three axes move the gripper in x, y, z,
plus the gripper: 10 action components) with a box to carry to a goal; the policy is any
callable from an observation history to a chunk, here a slow scripted one standing in for
a trained policy. `egospeedup.execution.Executor` runs it at 1x, at 2x and at a tempo per
phase over a three-phase schema (reach, carry, release), and the loop reports the time
each took and the fastest axis speed it commanded.

Run: python examples/own_loop.py
"""

from __future__ import annotations

import numpy as np

from egospeedup.execution import ExecTempo, Executor, GripperDecoder, PhaseSchema

CTRL_DT = 0.1  # s, the control period
RATED_SPEED = 1.0  # per axis, units/s: what the arm may do (check yours: it stops past it)
HORIZON, OBS_STEPS = 16, 2  # the policy's chunk and the observations it conditions on
GOAL = np.array([0.6, -0.3, 0.1])


class Robot:
    """The stand-in robot: each period it moves every axis toward the command, at most
    RATED_SPEED; the box follows the closed gripper once it is within 2 cm of it."""

    def __init__(self, seed: int) -> None:
        rng = np.random.default_rng(seed)
        self.q = np.zeros(9)
        self.q[:3] = [0.0, 0.0, 0.3]
        self.grip = 0.0
        self.box = np.array([rng.uniform(0.2, 0.4), rng.uniform(0.1, 0.3), 0.0])
        self.held = False

    def observe(self) -> dict[str, np.ndarray]:
        return {
            "joints": self.q.copy(),
            "gripper": np.array([self.grip]),
            "box_pos": self.box.copy(),
        }

    def send(self, action: np.ndarray) -> float:
        step = np.clip(action[:9] - self.q, -RATED_SPEED * CTRL_DT, RATED_SPEED * CTRL_DT)
        self.q += step
        self.grip = float(action[9])
        near = np.linalg.norm(self.q[:3] - self.box) < 0.02
        self.held = self.grip > 0.5 and (self.held or near)
        if self.held:
            self.box = self.q[:3].copy()
        return float(np.abs(action[:9] - (self.q - step)).max() / CTRL_DT)

    def done(self) -> bool:
        return not self.held and np.linalg.norm(self.box - GOAL) < 0.02


def slow_policy(history: np.ndarray) -> np.ndarray:
    """(S, 13) history (joints, gripper, box) -> (16, 10) chunk: the gripper 0.02 per step
    toward the box, closes once there, carries it to the goal, opens once there; the pace
    of a cautious teleoperator."""
    q, grip, box = history[-1, :9], history[-1, 9], history[-1, 10:13]
    holding = grip > 0.5 and np.linalg.norm(q[:3] - box) < 0.02
    target = GOAL if holding else box
    chunk = np.empty((HORIZON, 10))
    chunk[:, 3:9] = q[3:9]
    if np.linalg.norm(target - q[:3]) < 1e-3:  # there: close on the box, or let it go
        chunk[:, :3], chunk[:, 9] = q[:3], 0.0 if holding else 1.0
        return chunk
    pos = q[:3].copy()
    for j in range(HORIZON):
        d = target - pos
        pos = pos + d * min(1.0, 0.02 / max(np.linalg.norm(d), 1e-9))
        chunk[j, :3], chunk[j, 9] = pos, grip
    return chunk


def run(tempo, seed: int) -> tuple[float | None, float]:
    """One trial: (seconds to deliver the box or None, fastest axis command in units/s)."""
    robot = Robot(seed)
    executor = Executor(
        slow_policy,
        horizon=HORIZON,
        obs_steps=OBS_STEPS,
        plan_steps=8,
        tempo=tempo,
        history="interpolated",  # the history at the spacing the policy knows
        schema=PhaseSchema.parse("reach,carry:close,release:open"),
        object_key="box_pos",
        gripper=GripperDecoder(index=9),
        obs_keys=["joints", "gripper", "box_pos"],
        ctrl_dt=CTRL_DT,
    )
    executor.reset()
    fastest = 0.0
    for k in range(600):
        action = executor.step(robot.observe())  # once per control period
        fastest = max(fastest, robot.send(action))
        if robot.done():
            return (k + 1) * CTRL_DT, fastest
    return None, fastest


def main() -> None:
    per_phase = ExecTempo((3.0, 2.0, 1.5), ("reach", "carry", "release"), source="per phase")
    print(f"{'tempo':<12}{'delivered':>10}{'mean time (s)':>15}{'fastest axis':>14}")
    for name, tempo in (("1x", None), ("2x", 2.0), ("per phase", per_phase)):
        results = [run(tempo, seed) for seed in range(10)]
        times = [t for t, _ in results if t is not None]
        fastest = max(f for _, f in results)
        mean = f"{np.mean(times):.1f}" if times else "-"
        print(f"{name:<12}{len(times):>7}/10{mean:>15}{fastest:>11.2f}/s")


if __name__ == "__main__":
    main()
