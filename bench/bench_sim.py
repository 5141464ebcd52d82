"""Benchmark: simulation speed of each task against a bare mj_step loop on the same model.

Prints physics steps per second of (a) ``mujoco.mj_step(m, d, nstep=N)`` (the C loop),
(b) a bare Python loop of ``mujoco.mj_step(m, d)``, and (c) ``UR5eEnv.step`` (the servo
wrapper: reference interpolation at the physics rate), and the wrapper's overhead over
(b). Target: overhead under 20 %. Also times one robot and one human demonstration.

    .venv/bin/python bench/bench_sim.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from egospeedup.sim.demos import HandEnv, run_human_demo, run_robot_demo
from egospeedup.sim.env import UR5eEnv
from egospeedup.sim.tasks import eval_configs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per measurement")
    args = ap.parse_args()
    print(
        f"{'task':<6}{'C loop':>12}{'bare loop':>12}{'UR5eEnv':>12}{'overhead':>10}{'realtime x':>12}"
    )
    for task in ("block", "rope"):
        env = UR5eEnv(task)
        env.reset(eval_configs(task, 1)[0])
        s0 = env.get_state()
        m, d = env.model, env.data
        n_ctrl = int(args.seconds / env.ctrl_dt)
        n = n_ctrl * env.n_substeps
        q = env.arm_qpos_now()
        actions = [
            np.concatenate([q + 0.1 * np.sin(0.05 * k), [float(k % 40 > 20)]])
            for k in range(n_ctrl)
        ]

        def c_loop() -> float:
            env.set_state(s0)
            t = time.perf_counter()
            mujoco.mj_step(m, d, nstep=n)
            return time.perf_counter() - t

        def bare() -> float:
            env.set_state(s0)
            step = mujoco.mj_step
            t = time.perf_counter()
            for _ in range(n):
                step(m, d)
            return time.perf_counter() - t

        def wrapped() -> float:
            env.set_state(s0)
            t = time.perf_counter()
            for a in actions:
                env.step(a)
            return time.perf_counter() - t

        tc = min(c_loop() for _ in range(3))
        tb = min(bare() for _ in range(3))
        tw = min(wrapped() for _ in range(3))
        print(
            f"{task:<6}{n / tc:>12,.0f}{n / tb:>12,.0f}{n / tw:>12,.0f}{100 * (tw - tb) / tb:>9.1f}%"
            f"{args.seconds / tw:>12.1f}"
        )
    print(
        "(physics steps per second; overhead of UR5eEnv.step over the bare loop; realtime x = simulated / wall seconds)"
    )
    for task in ("block", "rope"):
        env, hand = UR5eEnv(task), HandEnv(task)
        rng = np.random.default_rng(0)
        t = time.perf_counter()
        ep = run_robot_demo(env, env.task.sample_config(rng), rng)
        tr = time.perf_counter() - t
        t = time.perf_counter()
        eh = run_human_demo(hand, hand.task.sample_config(rng))
        th = time.perf_counter() - t
        print(
            f"{task}: one robot demo {tr:.2f} s wall for {len(ep.actions) * env.ctrl_dt:.1f} s simulated; "
            f"one human demo {th:.2f} s wall for {len(eh.actions) * 0.05:.1f} s simulated"
        )


if __name__ == "__main__":
    main()
