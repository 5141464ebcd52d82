"""Training throughput: one policy against K policies trained together in one process.

Trains K members (seeds 0..K-1) of the bundled Block data for a few hundred steps with
``train_group`` and prints samples/s per member and in aggregate, against K = 1, at the
given batch sizes. Samples/s are measured by the training loop itself (data loading, hashing and plotting
excluded).

    .venv/bin/python bench/bench_train.py [--steps 200] [--batch 64 256] [--k 1 2 4 6] [--threads 2] [--backbone dit|mlp] [--precision fp32 bf16]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from egospeedup.policy.config import TrainConfig
from egospeedup.policy.train import MemberSpec, train_group


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data" / "block" / "robot.h5")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--batch", type=int, nargs="+", default=[64, 256])
    ap.add_argument("--k", type=int, nargs="+", default=[1, 2, 4, 6])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--consistency", type=float, default=None)
    ap.add_argument("--backbone", default="dit", choices=["dit", "mlp"])
    ap.add_argument("--precision", nargs="+", default=["fp32"], choices=["fp32", "bf16"])
    args = ap.parse_args()
    print(
        "| precision | batch | K | s/step | samples/s per member | aggregate samples/s | vs K=1 fp32 |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for batch in args.batch:
        base = None
        for precision in args.precision:
            for k in args.k:
                cfg = TrainConfig(
                    steps=args.steps,
                    batch_size=batch,
                    threads=args.threads,
                    device=args.device,
                    checkpoint_every=10**9,
                    log_every=args.steps,
                    backbone=args.backbone,
                    precision=precision,
                )
                if args.consistency is not None:
                    cfg = replace(cfg, consistency_fraction=args.consistency)
                with tempfile.TemporaryDirectory() as tmp:
                    specs = [
                        MemberSpec(args.data, Path(tmp) / f"seed{s}", replace(cfg, seed=s))
                        for s in range(k)
                    ]
                    train_group(specs, stop_after=20)  # warm-up (allocations, first steps)
                with tempfile.TemporaryDirectory() as tmp:
                    specs = [
                        MemberSpec(args.data, Path(tmp) / f"seed{s}", replace(cfg, seed=s))
                        for s in range(k)
                    ]
                    res = train_group(specs)
                    dt = batch / res[0].samples_per_s  # measured inside the training loop
                per = batch / dt
                base = base or per * k
                print(
                    f"| {precision} | {batch} | {k} | {dt * 1000:.1f} ms | {per:.0f} | {per * k:.0f} | "
                    f"{per * k / base:.2f}x |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
