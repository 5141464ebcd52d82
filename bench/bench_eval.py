"""Benchmark: closed-loop evaluation throughput.

Trials per minute with 1 and 2 worker processes, the fraction of trial time spent in
policy inference versus physics, and the cost of a trial against its simulated length.
Targets: a 20-second trial costs well under 20 s on one core; 2 workers give close to 2x.

    .venv/bin/python bench/bench_eval.py RUN_DIR [--task block] [--trials 8] [--video]

With ``--video``, also the cost of ``eval --video``: one worker renders and encodes every
trial, and the extra wall time is divided by the frames written.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from egospeedup.eval.runner import EvalConfig, evaluate_runs
from egospeedup.eval.video import ensure_offscreen_gl


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--task", default="block")
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--video", action="store_true", help="also time eval --video")
    args = ap.parse_args()
    if args.video:
        ensure_offscreen_gl()  # before the first evaluation imports MuJoCo
    walls = {}
    for workers in (1, 2):
        t = time.perf_counter()
        rep = evaluate_runs([args.run], EvalConfig(args.task, trials=args.trials, workers=workers))
        walls[workers] = time.perf_counter() - t
        trials = rep["trials"]
        sim_s = sum(tr["steps"] for tr in trials) * 0.1
        inf = sum(tr["inference_s"] for tr in trials)
        phys = sum(tr["physics_s"] for tr in trials)
        print(
            f"{workers} worker(s): {len(trials)} trials in {walls[workers]:.1f} s wall = "
            f"{60 * len(trials) / walls[workers]:.1f} trials/min; simulated {sim_s:.0f} s; "
            f"per trial {(inf + phys) / len(trials):.2f} s compute for {sim_s / len(trials):.1f} s simulated "
            f"({sim_s / (inf + phys):.1f}x real time); inference {100 * inf / (inf + phys):.0f} %, physics "
            f"{100 * phys / (inf + phys):.0f} %"
        )
    print(f"parallel speedup with 2 workers: {walls[1] / walls[2]:.2f}x (includes worker start-up)")
    if args.video:
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            cfg = EvalConfig(args.task, trials=args.trials, workers=1, video=args.trials)
            rep = evaluate_runs([args.run], cfg, tmp)
            wall = time.perf_counter() - t
            frames = sum(tr["steps"] + 1 + 10 for tr in rep["trials"])
            size = sum(f.stat().st_size for f in (Path(tmp) / "videos").iterdir())
        print(
            f"--video: {wall:.1f} s wall for {args.trials} trials on 1 worker (+{wall - walls[1]:.1f} s); "
            f"{1000 * (wall - walls[1]) / frames:.0f} ms per 640x480 frame rendered and encoded; "
            f"{size / frames / 1e3:.1f} kB per frame"
        )


if __name__ == "__main__":
    main()
