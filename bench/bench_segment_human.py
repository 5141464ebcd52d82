"""Benchmark: `segment-human` on generated hand tracks (read, segment, write).

Writes a keypoint CSV of --demos demonstrations of --frames frames each (two noisy
fingertips and an object, 5 % lost frames, a few glitches; tests/test_segment_human.py's
generator) and times `segment_keypoints` + the phase table, best of --repeat runs. A
30 fps recording of 40 demos of 20 s each is 24 000 rows.

    .venv/bin/python bench/bench_segment_human.py [--demos 40] [--frames 600]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from egospeedup.segment_human import segment_human_to_csv, write_keypoints
from tests.test_segment_human import hand_track


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demos", type=int, default=40)
    ap.add_argument("--frames", type=int, default=600)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    T = args.frames
    tracks = {}
    for i in range(args.demos):
        g = int(T * 0.2) + int(rng.integers(0, 10))
        tracks[f"h{i}"] = hand_track(rng, g, g + T // 10, int(T * 0.7), T)
    with tempfile.TemporaryDirectory() as d:
        kp = write_keypoints(Path(d) / "kp.csv", tracks)
        best = float("inf")
        for r in range(args.repeat):
            t0 = time.perf_counter()
            segment_human_to_csv(kp, Path(d) / f"h{r}.csv")
            best = min(best, time.perf_counter() - t0)
        size = kp.stat().st_size / 1e6
    rows = args.demos * T
    print(
        f"segment-human: {args.demos} demos x {T} frames ({rows} rows, {size:.1f} MB): "
        f"{best:.2f} s best of {args.repeat} ({rows / best / 1e3:.0f} k rows/s)"
    )


if __name__ == "__main__":
    main()
