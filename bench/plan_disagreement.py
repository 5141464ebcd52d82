"""The scale of ``--exec-tempo limit~D``: how much Nominal's consecutive plans disagree on
its own training demonstrations.

For each task, Nominal's shipped seed-0 policy is fed every bundled robot episode's
recorded observations; it plans every 8 steps (its re-plan interval at 1x) and each plan
is compared with the previous one over the steps both predict
(:func:`egospeedup.execution.plan_disagreement`, the largest joint difference, rad).
Prints the distribution (median, 90th and 99th percentile) per task; the 90th
percentile is the scale the registered ``exec_lim3u_interp`` uses (plans more unsure
than 90 % of those the policy makes on its own data lose most of their speed-up).

    python bench/plan_disagreement.py [--episodes 40]
"""

from __future__ import annotations

import argparse
import json

import h5py
import numpy as np

from egospeedup.execution import plan_disagreement
from egospeedup.policy.policy import Policy

PLAN = 8


def disagreements(task: str, episodes: int) -> np.ndarray:
    pol = Policy(f"data/policies/paper/{task}/nominal/seed0", seed=0)
    out = []
    with h5py.File(f"data/{task}/robot.h5", "r") as f:
        names = sorted(f["data"], key=lambda n: int(n.split("_")[-1]))[:episodes]
        for name in names:
            g = f["data"][name]["obs"]
            obs = [{k: g[k][t] for k in pol.obs_keys} for t in range(g[pol.obs_keys[0]].shape[0])]
            prev = None
            for t in range(0, len(obs), PLAN):
                hist = [obs[max(t - k, 0)] for k in range(pol.obs_steps - 1, -1, -1)]
                chunk = pol.predict(hist)
                if prev is not None:
                    out.append(plan_disagreement(prev, PLAN - 1, chunk, tuple(range(6))))
                prev = chunk
    return np.asarray(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=40)
    a = ap.parse_args()
    res = {}
    for task in ("block", "rope"):
        d = disagreements(task, a.episodes)
        q = {f"p{p}": round(float(np.percentile(d, p)), 4) for p in (50, 90, 99)}
        res[task] = {"plans": int(d.size), **q}
        print(
            f"{task}: {d.size} plan pairs, median {q['p50']:.4f} rad, p90 {q['p90']:.4f}, p99 {q['p99']:.4f}"
        )
    print(json.dumps(res))


if __name__ == "__main__":
    main()
