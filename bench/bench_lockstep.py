"""Benchmark: closed-loop evaluation at the cost of its physics (``eval --lockstep N``).

For each lockstep size N, the trials of a policy run closed loop on W worker processes
(as ``eval --workers W --lockstep N`` deals them: batches of N, in turn), each process
recording the actions its trials sent; then the same W processes' worth of open-loop
replay: those actions sent again into the same simulation without the policy (the
physics, the servo and the arm's watch alone, on exactly the simulated seconds of the
closed loop just measured). Both are timed inside their processes, after the start-up
(imports, model compilation, loading the policies), which is printed beside them; the
ratio is of the summed process seconds of each, so it is the cost on W cores whatever
the share of the work each process drew. A shared (virtual) CPU's speed can drift by
more than the ratio's margin from one minute to the next, so each is measured
``--repeat`` times, closed and open in turn, and the least of each kept. The closed
loop's time is split into the physics its trials stepped (``env.step``), the forwards
(one per round of plans) and the rest (the policy's execution, the phase tracker, the
grasp timer, the success monitor, the turns between trials, and this bench's recording
of the actions, about a microsecond per step). Each trial is compared with lockstep 1's
(outcome, steps).

    .venv/bin/python bench/bench_lockstep.py [RUN_DIR] [--task block] [--trials 50]
        [--workers 2] [--sizes 1,8,16,32,50] [--repeat 2]

RUN_DIR: a run directory or a folder of them (default: the shipped Block Nominal, both
training seeds: 2 x TRIALS trials).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CTRL_DT = 0.1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, nargs="?", default=ROOT / "data/policies/paper/block/nominal")
    ap.add_argument("--task", default="block")
    ap.add_argument(
        "--trials", type=_positive, default=50, help="configurations (x training seeds)"
    )
    ap.add_argument("--workers", type=_positive, default=2)
    ap.add_argument("--sizes", type=_sizes, default="1,8,16,32,50", help="lockstep sizes, N,N,...")
    ap.add_argument(
        "--repeat", type=_positive, default=2, help="measurements of each, the least kept"
    )
    args = ap.parse_args()
    from egospeedup.errors import EgoSpeedupError
    from egospeedup.eval.runner import expand_method

    try:
        expand_method(args.run)  # one line for a wrong folder, before any process starts
    except EgoSpeedupError as exc:
        ap.error(str(exc))
    ctx = mp.get_context("spawn")
    print(
        f"{args.run} on {args.task}, {args.workers} worker process(es); seconds are summed "
        "over the processes (cost on that many cores), start-up excluded and shown apart"
    )
    print()
    head = (
        "lockstep  trials  simulated s  start-up s  closed s  = physics + forward + rest  "
        "open s  x open loop  trials/s  same outcome  same steps"
    )
    print(head)
    base = None
    for n in args.sizes:
        jobs = [
            (str(args.run), args.task, args.trials, n, w, args.workers) for w in range(args.workers)
        ]
        runs = []
        for _ in range(args.repeat):  # closed, open, closed, open, ...: the least of each
            with ctx.Pool(args.workers) as pool:
                closed = pool.map(_closed_share, jobs)
            with ctx.Pool(args.workers) as pool:
                opened = pool.map(_open_share, [(args.task, c["sent"]) for c in closed])
            runs.append((closed, sum(opened)))
        closed = min((c for c, _ in runs), key=lambda c: sum(x["wall"] for x in c))
        open_s = min(o for _, o in runs)
        trials = [t for c in closed for t in c["trials"]]
        sim = sum(t["steps"] for t in trials) * CTRL_DT
        parts = Counter()
        for c in closed:
            parts.update(c["parts"])
        wall = sum(c["wall"] for c in closed)
        rest = wall - parts["physics"] - parts["forward"]
        key = {(t["run"], t["config"], t["member"], t["seed"]): t for t in trials}
        if base is None:
            base = key
        same_out = sum(base[k]["success"] == t["success"] for k, t in key.items())
        same_steps = sum(base[k]["steps"] == t["steps"] for k, t in key.items())
        start = max(c["startup"] for c in closed)
        print(f"{n:>8}  {len(trials):>6}  {sim:>11.0f}  {start:>10.1f}  {wall:>8.1f}  "
              f"= {parts['physics']:>7.1f} + {parts['forward']:>7.1f} + {rest:>4.1f}  "
              f"{open_s:>6.1f}  {wall / open_s:>11.3f}  "
              f"{len(trials) / max(c['wall'] for c in closed):>8.2f}  "
              f"{same_out:>8}/{len(trials):<3}  {same_steps:>6}/{len(trials)}")  # fmt: skip


def _positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return int(text)


def _sizes(text: str) -> list[int]:
    try:
        return [_positive(x.strip()) for x in text.split(",")]
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc} in {text!r}; expected e.g. 1,8,16") from None


def _closed_share(job) -> dict:
    """One worker process's share of the closed loop: ``eval``'s worker, timed after its
    start-up, with every trial's sent actions and the time in physics and forwards."""
    t_start = time.perf_counter()
    run, task, trials, lockstep, w, workers = job
    import numpy as np

    from egospeedup.eval import lockstep as ls
    from egospeedup.eval.runner import (
        EvalConfig,
        PolicyRow,
        ToolPolicy,
        _Worker,
        expand_method,
        plan_trials,
    )
    from egospeedup.policy.policy import Policy
    from egospeedup.sim.env import UR5eEnv

    cfg = EvalConfig(task, trials=trials, workers=workers, lockstep=lockstep)
    method = expand_method(Path(run))
    rows = [PolicyRow(method.label, tuple(ToolPolicy(str(r), cfg) for r in method.runs), {})]
    specs = plan_trials(rows, cfg, None)
    batches = [specs[i : i + lockstep] for i in range(0, len(specs), lockstep)][w::workers]
    worker = _Worker(task, [row.members for row in rows], cfg)
    while len(worker.envs) < lockstep:
        worker.envs.append(worker.env.twin())  # built before the clock, as eval reuses them
    startup = time.perf_counter() - t_start

    parts = Counter()
    sent: dict[int, tuple[dict, list]] = {}
    order: list[tuple[dict, list]] = []
    step, reset_to = UR5eEnv.step, UR5eEnv.reset_to

    def rec_reset(self, config):
        sent[id(self)] = (config, [])
        order.append(sent[id(self)])
        return reset_to(self, config)

    def rec_step(self, action, *a, **k):
        sent[id(self)][1].append(np.array(action, dtype=np.float64))
        t = time.perf_counter()
        try:
            return step(self, action, *a, **k)
        finally:
            parts["physics"] += time.perf_counter() - t

    def timed(name, f):
        def g(*a, **k):
            t = time.perf_counter()
            try:
                return f(*a, **k)
            finally:
                parts[name] += time.perf_counter() - t

        return g

    UR5eEnv.reset_to, UR5eEnv.step = timed("physics", rec_reset), rec_step
    if lockstep > 1:  # one call per round of plans
        ls.BatchSampler._run = timed("forward", ls.BatchSampler._run)
    else:
        Policy.sample_chunks = timed("forward", Policy.sample_chunks)
    t = time.perf_counter()
    out = []
    for batch in batches:
        out += worker.run_batch(batch) if lockstep > 1 else [worker.run(s) for s in batch]
    wall = time.perf_counter() - t
    trials = [{"run": x.run, "config": x.config, "member": x.member, "seed": x.seed,
               "success": x.success, "steps": x.steps} for x in out]  # fmt: skip
    return {"wall": wall, "startup": startup, "parts": dict(parts), "trials": trials,
            "sent": [(c, a) for c, a in order if a]}  # fmt: skip


def _open_share(job) -> float:
    """Replay one process's sent actions open loop (a reset, then each action, until the
    arm stops as it did); the wall seconds, after building the simulation."""
    task, sent = job
    from egospeedup.sim.env import UR5eEnv

    env = UR5eEnv(task)
    t = time.perf_counter()
    for config, actions in sent:
        env.reset_to(config)
        for a in actions:
            env.step(a)
            if env.stop is not None:
                break
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
