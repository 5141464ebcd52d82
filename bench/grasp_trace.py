"""Experiment: the close-to-lift hold in the training targets of retimed Block files.

For every window that starts before (or at) the close command and whose chunk reaches both
the close and the lift (the start of the place phase), the number of chunk entries between
the two (Eq. 2's source steps t + (j+1) v - 1 at the window's tempo v), by the phase the
window starts in (the grasp phase begins at the close); the recorded hold is 13 steps.

The closed-loop side (how a policy closed and lifted in each trial) is in every trial
record of `egospeedup eval` (``grasp``, :mod:`egospeedup.eval.grasp`) and in the
``grasp.md`` that ``eval`` and ``report`` write.

    .venv/bin/python bench/grasp_trace.py nominal.h5 egospeedup.h5
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from egospeedup.errors import EgoSpeedupError
from egospeedup.retime import retime_indices
from egospeedup.sim import constants as C
from egospeedup.tempo import phase_of_step


def target_gaps(path: Path) -> dict[str, np.ndarray]:
    """Close-to-lift gaps (chunk entries) of the windows of a retimed Block file, by the
    phase their start lies in (see the module docstring)."""
    import h5py

    gaps: dict[str, list[int]] = {}
    with h5py.File(path, "r") as f:
        names = [str(n) for n in f["data"].attrs["phase_names"]]
        for demo in f["data"].values():
            b = demo.attrs["phase_boundaries"]
            close = int(
                np.argmax(demo["actions"][:, C.GRIPPER_ACTION] >= C.GRIPPER_CLOSED_THRESHOLD)
            )
            lift = int(b[2])
            src = retime_indices(demo["tempo"][:], demo["action_chunks"].shape[1])
            phase = phase_of_step(b)
            for t in range(close + 1):  # the windows before the close, and the one at it
                if src[t, -1] >= lift:
                    gaps.setdefault(names[phase[t]], []).append(
                        int(np.argmax(src[t] >= lift)) - int(np.argmax(src[t] >= close))
                    )
    return {k: np.asarray(x) for k, x in gaps.items()}


def _fmt(x: np.ndarray) -> str:
    x = x[~np.isnan(x)]
    if x.size == 0:
        return "-"
    return f"{np.median(x):6.1f} [{np.percentile(x, 10):5.1f}, {np.percentile(x, 90):5.1f}]"


def main() -> None:
    try:
        _main()
    except EgoSpeedupError as exc:
        sys.exit(f"grasp_trace: {exc}")


def _main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path, nargs="+", help="retimed Block files")
    args = ap.parse_args()
    for path in args.data:
        if not path.is_file():
            ap.error(f"{path}: no such file; expected a retimed Block HDF5 file")
    print("close-to-lift gap in the training chunks (entries): median [p10, p90]; windows")
    for path in args.data:
        for phase, g in target_gaps(path).items():
            print(
                f"{path.stem:<14} windows starting in {phase:<9} {_fmt(g.astype(float))}  {g.size:5d}"
            )


if __name__ == "__main__":
    main()
