"""Benchmark: closed-loop evaluation at the cost of its physics (``eval --lockstep N``).

On one worker process: the open-loop replay of the bundled demonstrations (physics and
the servo, no network) in wall seconds per simulated second, then closed-loop trials of
a policy at lockstep 1, 8, 32 and 100 (one batched forward per round of plans) in wall
seconds per simulated second, their ratio to the open loop, trials per second, and how
many trials kept the outcome and the step count of lockstep 1.

    .venv/bin/python bench/bench_lockstep.py [RUN_DIR] [--task block] [--trials 50]

RUN_DIR: a run directory or a folder of them (default: the shipped Block Nominal, both
training seeds: 2 x TRIALS trials).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from egospeedup.eval.replay import replay_file
from egospeedup.eval.runner import EvalConfig, evaluate_runs

CTRL_DT = 0.1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, nargs="?", default=ROOT / "data/policies/paper/block/nominal")
    ap.add_argument("--task", default="block")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--sizes", default="1,8,32,100")
    ap.add_argument("--replay-episodes", type=int, default=40)
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        nominal = Path(tmp) / "nominal.h5"
        from egospeedup.retime import retime_file

        retime_file(ROOT / "data" / args.task / "robot.h5", nominal, factor=1.0)
        t = time.perf_counter()
        rep = replay_file(nominal, args.task, limit=args.replay_episodes)
        wall = time.perf_counter() - t
        sim = sum(e["steps"] for e in rep["trials"]) * CTRL_DT
    open_cost = wall / sim
    print(
        f"open-loop replay: {len(rep['trials'])} episodes, {sim:.0f} simulated s in "
        f"{wall:.1f} s: {open_cost:.4f} s per simulated s"
    )
    print()
    print(
        "lockstep  trials  simulated s  wall s  s per sim s  x open loop  trials/s  same outcome  same steps"
    )
    base = None
    for n in (int(x) for x in args.sizes.split(",")):
        cfg = EvalConfig(args.task, trials=args.trials, workers=1, lockstep=n)
        t = time.perf_counter()
        rec = evaluate_runs([args.run], cfg)
        wall = time.perf_counter() - t
        trials = rec["trials"]
        sim = sum(x["steps"] for x in trials) * CTRL_DT
        key = {(x["config"], x["member"], x["seed"]): x for x in trials}
        if base is None:
            base = key
        same_out = sum(base[k]["success"] == x["success"] for k, x in key.items())
        same_steps = sum(base[k]["steps"] == x["steps"] for k, x in key.items())
        print(f"{n:>8}  {len(trials):>6}  {sim:>11.0f}  {wall:>6.1f}  {wall / sim:>11.4f}  "
              f"{wall / sim / open_cost:>11.2f}  {len(trials) / wall:>8.2f}  "
              f"{same_out:>8}/{len(trials):<3}  {same_steps:>6}/{len(trials)}")  # fmt: skip


if __name__ == "__main__":
    main()
