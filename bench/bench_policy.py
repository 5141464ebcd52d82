"""Benchmark: training throughput and `predict` latency of the flow-matching policy.

Prints training samples per second on the CPU (2 threads, batch 64, the default model)
on the bundled Block data, and the latency of ``Policy.predict`` at batch 1 on one CPU
core with 10, 2 and 1 flow steps. Targets: predict well under 10 ms (the control period
is 100 ms); a default training run within 10 minutes. Then one plan of a shipped policy
at batch 1 to 100 with the eager network and with its trace (what ``Policy`` samples
with: :class:`egospeedup.policy.network.TracedVelocity`, bit for bit the same chunks).

    .venv/bin/python bench/bench_policy.py [--steps 200]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from egospeedup.errors import EgoSpeedupError
from egospeedup.policy.config import TrainConfig
from egospeedup.policy.flow import sample
from egospeedup.policy.policy import Policy
from egospeedup.policy.train import train


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "block" / "robot.h5")
    ap.add_argument(
        "--shipped", type=Path, default=ROOT / "data/policies/paper/block/nominal/seed0"
    )
    args = ap.parse_args()
    try:
        shipped = Policy(args.shipped)  # before training: one line for a wrong folder
    except EgoSpeedupError as exc:
        ap.error(str(exc))
    with tempfile.TemporaryDirectory() as tmp:
        cfg = TrainConfig(
            steps=args.steps, checkpoint_every=args.steps, log_every=args.steps, warmup_steps=10
        )
        t = time.perf_counter()
        res = train(args.data, Path(tmp) / "run", cfg)
        wall = time.perf_counter() - t
        print(
            f"training: {res.samples_per_s:.0f} samples/s ({cfg.batch_size / res.samples_per_s * 1e3:.1f} ms/step, "
            f"{res.parameters:,} parameters, {torch.get_num_threads()} threads); {args.steps} steps took {wall:.1f} s "
            f"with loading; the default {TrainConfig().steps} steps would take about "
            f"{TrainConfig().steps * cfg.batch_size / res.samples_per_s / 60:.1f} min"
        )
        torch.set_num_threads(1)
        pol = Policy(Path(tmp) / "run")
        obs = np.zeros((pol.obs_steps, pol.meta.obs_dim), np.float32)
        for steps in (10, 2, 1):
            for _ in range(5):
                pol.predict(obs, flow_steps=steps)
            n = 200
            t = time.perf_counter()
            for _ in range(n):
                pol.predict(obs, flow_steps=steps)
            print(
                f"predict, batch 1, 1 thread, {steps:>2} flow steps: {(time.perf_counter() - t) / n * 1e3:.2f} ms"
            )
    print(f"\n{args.shipped}: one plan (10 flow steps), 1 thread, ms per plan")
    print("batch    eager  traced  traced / eager")
    for batch in (1, 8, 16, 50, 100):
        obs = torch.zeros((batch, shipped.obs_steps, shipped.meta.obs_dim))
        noise = torch.zeros((batch, shipped.horizon, shipped.action_dim))
        ms = [_per_plan(net, obs, noise, shipped) for net in (shipped.model, shipped.velocity)]
        print(f"{batch:>5}  {ms[0]:>7.2f}  {ms[1]:>6.2f}  {ms[1] / ms[0]:>14.2f}")


def _per_plan(net, obs, noise, policy: Policy, repeat: int = 5) -> float:
    """ms per plan of the sampler with ``net`` (the eager network or its trace): the best
    of ``repeat`` timings after two warm-up runs."""
    best = float("inf")
    with torch.inference_mode():
        for k in range(repeat + 2):
            t = time.perf_counter()
            sample(net, obs, policy.horizon, policy.action_dim, 10, noise=noise)
            if k >= 2:
                best = min(best, time.perf_counter() - t)
    return best / obs.shape[0] * 1e3


if __name__ == "__main__":
    main()
