"""Does ``torch.compile`` pay for training the policy network on this machine?

Times one training step (forward, plain MSE, backward, fused AdamW) of the default
DiT (``TrainConfig``'s sizes) at the given batch, eager against ``torch.compile`` (the
inductor backend, which needs a C++ compiler on the CPU). Each variant warms up first
(compilation is reported separately) and the eager one runs again at the end, so load
from other work on the machine shows as a difference between the two eager figures.
Shapes default to Block's (observation 40, action 7, chunk 16, 2 observation steps).

    .venv/bin/python bench/bench_compile.py [--batch 256] [--steps 30] [--threads 1] [--horizon 16]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import torch

from egospeedup.policy.config import TrainConfig
from egospeedup.policy.network import ChunkDiT


def measure(compiled: bool, args: argparse.Namespace, cfg: TrainConfig) -> tuple[float, float]:
    """(warm-up seconds, seconds per step) of one variant."""
    torch.manual_seed(0)
    net = ChunkDiT(
        args.action_dim,
        args.obs_dim,
        args.horizon,
        cfg.obs_steps,
        cfg.d_model,
        cfg.n_layers,
        cfg.n_heads,
        cfg.dropout,
    )
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, fused=True)
    f = torch.compile(net) if compiled else net
    B, H = args.batch, args.horizon
    x, y = torch.randn(B, H, args.action_dim), torch.randn(B, H, args.action_dim)
    t, o = torch.rand(B), torch.randn(B, cfg.obs_steps, args.obs_dim)

    def step() -> None:
        loss = ((f(x, t, o) - y) ** 2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    t0 = time.perf_counter()
    for _ in range(3):
        step()
    warm = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(args.steps):
        step()
    return warm, (time.perf_counter() - t0) / args.steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--obs-dim", type=int, default=40)
    ap.add_argument("--action-dim", type=int, default=7)
    ap.add_argument("--horizon", type=int, default=16)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    cfg = TrainConfig()
    print(
        f"torch {torch.__version__}, DiT d_model {cfg.d_model}, {cfg.n_layers} layers, "
        f"batch {args.batch}, chunk {args.horizon}, {args.threads} thread(s)"
    )
    print("| variant | warm-up (s) | ms/step | samples/s |")
    print("| --- | --- | --- | --- |")
    for name, compiled in (("eager", False), ("torch.compile", True), ("eager again", False)):
        warm, dt = measure(compiled, args, cfg)
        print(f"| {name} | {warm:.1f} | {dt * 1000:.1f} | {args.batch / dt:.0f} |", flush=True)


if __name__ == "__main__":
    main()
