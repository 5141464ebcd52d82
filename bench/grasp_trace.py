"""Experiment: how Block policies grasp in closed loop (where picking failures come from).

Runs each method's policy on the task's held-out configurations exactly as ``eval`` does
(same configurations, sampling seeds, hysteresis, action steps, flow steps, time limit)
and records, at every control step, the executed gripper command, the measured finger
opening, the TCP height and the base block's position relative to the TCP. Per trial:

- ``close_h``: TCP height above the base block's centre (mm) at the first close command
  (the demonstrator closes at 5 mm);
- ``close_xy``: horizontal TCP-to-block distance (mm) at that moment;
- ``settle``: control steps from the first close command until the TCP has risen 10 mm
  above its lowest point since (the demonstrator holds 5 steps, then lifts);
- ``open@lift``: the finger opening (mm) when that rise is reached (40 mm: closed on the
  block; below: closed on nothing or on an edge);
- ``flips``: closed-to-open changes of the command before the trial ends.

Nothing here changes a trial: the observer only reads (``rollout(observer=...)``).

    .venv/bin/python bench/grasp_trace.py RUN_DIR [RUN_DIR ...] [--trials 50] [--seed 0]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from egospeedup.eval.rollout import TrialSpec, rollout
from egospeedup.eval.runner import EvalConfig, _Worker, expand_method
from egospeedup.sim import constants as C
from egospeedup.sim.tasks import eval_configs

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


def _fmt(x: np.ndarray) -> str:
    x = x[~np.isnan(x)]
    if x.size == 0:
        return "-"
    return f"{np.median(x):6.1f} [{np.percentile(x, 10):5.1f}, {np.percentile(x, 90):5.1f}]"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0, help="sampling seed (as eval --seeds)")
    args = ap.parse_args()
    config = EvalConfig("block", trials=args.trials, seeds=(args.seed,))
    methods = [expand_method(r) for r in args.runs]
    worker = _Worker("block", [[str(x) for x in m.runs] for m in methods], config)
    configs = eval_configs("block", args.trials)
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
        res = []
        for j in range(len(m.runs)):
            for ci in range(args.trials):
                spec = TrialSpec(r, j, ci, configs[ci], args.seed)
                res.append(trace_trial(worker.policies[r][j], worker.env, spec))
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
