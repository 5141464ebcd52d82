"""Experiment: how Block policies grasp in closed loop (where picking failures come from).

Runs each method's policy on the task's held-out configurations exactly as ``eval`` does
(same configurations, sampling seeds, hysteresis, action steps, flow steps, time limit)
and records, at every control step, the executed gripper command, the measured finger
opening, the TCP height and the base block's position relative to the TCP. Per trial:

- ``close_h``: TCP height above the base block's centre (mm) at the first close command
  (the demonstrator closes at 5 mm);
- ``close_xy``: horizontal TCP-to-block distance (mm) at that moment;
- ``settle``: control steps from the first close command until the TCP has risen 10 mm
  above its lowest point since (the recorded demonstrations hold 13 steps, then lift);
- ``open@lift``: the finger opening (mm) when that rise is reached (40 mm: closed on the
  block; below: closed on nothing or on an edge);
- ``flips``: closed-to-open changes of the command before the trial ends.

Nothing here changes a trial: the observer only reads (``rollout(observer=...)``).

With ``--data RETIMED.h5 ...`` it measures the same in the training targets instead: for
every window that starts before (or at) the close command and whose chunk reaches both
the close and the lift (the start of the place phase), the number of chunk entries between
the two (Eq. 2's source steps t + (j+1) v - 1 at the window's tempo v), by the phase the
window starts in (the grasp phase begins at the close); the recorded hold is 13 steps.

    .venv/bin/python bench/grasp_trace.py RUN_DIR [RUN_DIR ...] [--trials 50] [--seed 0]
    .venv/bin/python bench/grasp_trace.py --data nominal.h5 egospeedup.h5
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from egospeedup.errors import EgoSpeedupError
from egospeedup.eval.rollout import TrialSpec, rollout
from egospeedup.eval.runner import (
    EvalConfig,
    _Worker,
    check_run_for_task,
    expand_method,
    plan_trials,
)
from egospeedup.retime import retime_indices
from egospeedup.sim import constants as C
from egospeedup.sim.tasks import eval_configs
from egospeedup.tempo import phase_of_step

RISE = 0.01
"""TCP rise (m) above its lowest point since the close command that counts as the lift."""


def trace_trial(policy, env, spec: TrialSpec) -> dict:
    """One trial as ``eval`` runs it, with the grasp measurements of the module docstring."""
    rows = []

    def observe(action, obs) -> None:
        rows.append(
            (
                float(action[C.GRIPPER_ACTION]),
                float(obs["gripper"][0]),
                float(obs["tcp_pos"][2]),
                *map(float, obs["block_rel"]),
            )
        )

    trial = rollout(policy, env, spec, observer=observe)
    a = np.asarray(rows)
    grip, opening, z, rel = a[:, 0], a[:, 1], a[:, 2], a[:, 3:6]
    closed = grip >= C.GRIPPER_CLOSED_THRESHOLD
    out = {
        "success": trial.success,
        "failure": trial.failure,
        "flips": int(np.sum(closed[:-1] & ~closed[1:])),
        "close_h": np.nan,
        "close_xy": np.nan,
        "settle": np.nan,
        "open_lift": np.nan,
    }
    if not closed.any():
        return out
    k = int(np.argmax(closed))
    out["close_h"] = -1e3 * rel[k, 2]
    out["close_xy"] = 1e3 * float(np.linalg.norm(rel[k, :2]))
    low = np.minimum.accumulate(z[k:])
    risen = np.nonzero(z[k:] > low + RISE)[0]
    if risen.size:
        out["settle"] = int(risen[0])
        out["open_lift"] = 1e3 * opening[k + risen[0]]
    return out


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
    ap.add_argument("runs", type=Path, nargs="*")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0, help="sampling seed (as eval --seeds)")
    ap.add_argument("--data", type=Path, nargs="+", help="retimed Block files instead of runs")
    args = ap.parse_args()
    if args.data:
        for path in args.data:
            if not path.is_file():
                ap.error(f"{path}: no such file; expected a retimed Block HDF5 file")
        print("close-to-lift gap in the training chunks (entries): median [p10, p90]; windows")
        for path in args.data:
            for phase, g in target_gaps(path).items():
                print(
                    f"{path.stem:<14} windows starting in {phase:<9} {_fmt(g.astype(float))}  {g.size:5d}"
                )
        return
    if not args.runs:
        ap.error("give run directories, or --data FILES")
    config = EvalConfig("block", trials=args.trials, seeds=(args.seed,))
    methods = [expand_method(r) for r in args.runs]
    worker = _Worker("block", [[str(x) for x in m.runs] for m in methods], config)
    first = worker.env.reset_to(eval_configs("block", 1)[0])
    dims = {k: int(np.asarray(v).size) for k, v in first.items()}
    for m in methods:
        for run in m.runs:
            check_run_for_task(run, "block", dims)  # a Rope policy: one clear line
    specs = plan_trials(methods, [m.label for m in methods], config, None)  # eval's trials
    cols = ("close_h", "close_xy", "settle", "open_lift")
    print(
        f"Block, {args.trials} held-out configurations x training seeds, sampling seed "
        f"{args.seed}; median [p10, p90] over the trials"
    )
    print(
        f"{'method':<14} {'succ.':>7}  {'close_h (mm)':>20}  {'close_xy (mm)':>20}  "
        f"{'settle (steps)':>20}  {'open@lift (mm)':>20}  {'flips':>5}"
    )
    for r, m in enumerate(methods):
        res = [
            trace_trial(worker.policies[r][s.member], worker.env, s) for s in specs if s.run == r
        ]
        for group, sel in (("", res), ("  picking", [x for x in res if x["failure"] == "picking"])):
            if not sel:
                continue
            vals = {c: np.array([x[c] for x in sel], dtype=float) for c in cols}
            succ = sum(x["success"] for x in sel)
            label = group or m.label
            print(
                f"{label:<14} {succ:>3}/{len(sel):<3}  "
                + "  ".join(f"{_fmt(vals[c]):>20}" for c in cols)
                + f"  {np.mean([x['flips'] for x in sel]):5.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
