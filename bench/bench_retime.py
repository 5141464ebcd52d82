"""Benchmark: `egospeedup retime` on a generated image dataset against `cp` of the file.

Writes a robomimic-layout file with a uint8 camera stream (default ~400 MB), then times
`cp` and `egospeedup retime --factor 2` on it (best of --repeat runs, warm page cache)
and reports the peak resident memory of each process. Target: retime within 1.5x of cp,
peak memory a few hundred MB at most, whatever the dataset size.

    .venv/bin/python bench/bench_retime.py [--episodes 60] [--image 128] [--compression gzip]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from egospeedup.synthetic import make_robot_file


def timed(cmd: list[str], durable: bool = False) -> tuple[float, float]:
    """Run ``cmd``; return (wall seconds, peak RSS in MB) of that process alone.

    With ``durable`` the time includes a ``sync`` after the command, i.e. the cost of
    getting the written bytes to disk rather than into the page cache.
    """
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    if durable:
        subprocess.run(["sync"], check=False)
    dt = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"failed: {' '.join(cmd)}")
    return dt, usage.ru_maxrss / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument("--image", type=int, default=128, help="square image side in pixels")
    ap.add_argument("--compression", choices=["none", "gzip", "lzf"], default="none")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--durable", action="store_true", help="include a sync in each timing")
    ap.add_argument("--workdir", type=Path, default=ROOT / "bench" / "_work")
    args = ap.parse_args()

    work = args.workdir
    work.mkdir(parents=True, exist_ok=True)
    src = work / f"images_{args.episodes}_{args.image}_{args.compression}.h5"
    if not src.exists():
        print(f"generating {src.name} ...", flush=True)
        make_robot_file(
            src,
            episodes=args.episodes,
            seed=0,
            image_shape=(args.image, args.image, 3),
            compression=None if args.compression == "none" else args.compression,
        )
    size_mb = src.stat().st_size / 1e6
    exe = shutil.which("egospeedup", path=str(ROOT / ".venv" / "bin")) or "egospeedup"
    cp_dst, rt_dst, ln_dst = work / "copy.h5", work / "retimed.h5", work / "linked.h5"
    cmds = {
        "cp": ["cp", str(src), str(cp_dst)],
        "retime": [exe, "retime", str(src), "--factor", "2", "-o", str(rt_dst)],
        "retime --link": [exe, "retime", str(src), "--factor", "2", "--link", "-o", str(ln_dst)],
        "startup": [exe, "--version"],
    }
    timed(cmds["cp"])  # warm the page cache
    runs: dict[str, list[tuple[float, float]]] = {k: [] for k in cmds}
    for _ in range(args.repeat):  # alternate, each into a fresh destination
        for key, cmd in cmds.items():
            for p in (cp_dst, rt_dst, ln_dst):
                p.unlink(missing_ok=True)
            subprocess.run(["sync"], check=False)
            runs[key].append(timed(cmd, args.durable))
    cp, rt, ln, start = (
        sorted(runs[k])[len(runs[k]) // 2] for k in ("cp", "retime", "retime --link", "startup")
    )
    print(
        f"dataset: {src.name}, {size_mb:.0f} MB, {args.episodes} episodes, compression {args.compression}"
    )
    print(f"{'command':<22}{'seconds':>9}{'MB/s':>9}{'peak RSS MB':>13}")
    print(f"{'cp':<22}{cp[0]:>9.3f}{size_mb / cp[0]:>9.0f}{cp[1]:>13.0f}")
    print(f"{'egospeedup retime':<22}{rt[0]:>9.3f}{size_mb / rt[0]:>9.0f}{rt[1]:>13.0f}")
    print(f"{'retime --link':<22}{ln[0]:>9.3f}{size_mb / ln[0]:>9.0f}{ln[1]:>13.0f}")
    print(f"{'(startup: --version)':<22}{start[0]:>9.3f}{'':>9}{start[1]:>13.0f}")
    print(
        f"retime / cp = {rt[0] / cp[0]:.2f}x; without the fixed start-up cost "
        f"{(rt[0] - start[0]) / cp[0]:.2f}x (target <= 1.5x); median of {args.repeat}"
        + (", sync included" if args.durable else ", page cache")
    )
    for p in (cp_dst, rt_dst, ln_dst):
        p.unlink(missing_ok=True)


if __name__ == "__main__":
    main()
