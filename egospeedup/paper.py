"""`make paper`: every method of the paper's Table I and II on both tasks, resumably.

The comparison is a list of steps, each an ordinary ``egospeedup`` command with the
files it writes. A step whose outputs are complete is skipped, so running the driver
again after an interruption (or over several sittings) redoes nothing that finished and
prints what is left. Per task, under ``OUT/<task>/``:

- tempo tables: the default (phase-wise, mean, all references) and the three ablations
  (``--scope global``, ``--refs 5``, ``--refs 10``, ``--agg median``);
- retimed files: nominal (1x), Global 2x and 4x, EgoSpeedUp and its ablations, and
  DemoSpeedup (labels from a Nominal proxy with twice the chunk, ``train --horizon 32``,
  then ``entropy`` and ``retime --labels``);
- policies: every method with the same budget and training seeds, in
  ``policies/<method>/seed<k>/``; SpeedAug-prior (``--speed-aug 1:3``) and AutoSpeed
  (``--autospeed 0.8:2.2``) from the plain robot file; each (method, seed) is planned on
  its own, so a finished one is never retrained and interrupted ones resume by step;
- one evaluation per method (trials are reproducible per (configuration, seed), so the
  per-method evaluations pair exactly as one joint evaluation would), run as soon as
  all of the method's policies are trained, before any further training, so a sitting
  that stops early still ends with every result it could have;
- finally ``egospeedup report`` over both tasks into ``OUT/``: table1.md, table2.md,
  failures.png, tempo.png.

Run: ``python -m egospeedup.paper --out runs/paper`` (``make paper``).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from egospeedup.policy.config import TASK_STEPS
from egospeedup.sim.constants import TASK_NAMES

TEMPOS = {  # tempo table -> extra options of `egospeedup tempo`
    "tempo": [],
    "tempo_global": ["--scope", "global"],
    "tempo_m5": ["--refs", "5"],
    "tempo_m10": ["--refs", "10"],
    "tempo_median": ["--agg", "median"],
}
RETIMED = {  # method -> retime options (a method's label is its run folder's name)
    "nominal": ["--factor", "1"],
    "global2x": ["--factor", "2"],
    "global4x": ["--factor", "4"],
    "egospeedup": ["--tempo", "tempo.csv"],
    "ego_global": ["--tempo", "tempo_global.csv"],
    "ego_m5": ["--tempo", "tempo_m5.csv"],
    "ego_m10": ["--tempo", "tempo_m10.csv"],
    "ego_median": ["--tempo", "tempo_median.csv"],
    "demospeedup": ["--labels", "labels.csv"],
}
TABLE1 = ("nominal", "global2x", "global4x", "demospeedup", "speedaug", "autospeed", "egospeedup")
"""Table I's methods in the paper's order."""
EXE = [sys.executable, "-m", "egospeedup"]
"""How every step runs: the ``egospeedup`` CLI of this interpreter."""
TRAINED = {"speedaug": ["--speed-aug", "1:3"], "autospeed": ["--autospeed", "0.8:2.2"]}
"""Methods that change the training, not the data: trained from the plain robot file."""
PROXY_HORIZON = 32
"""DemoSpeedup's proxy chunk: twice the final H = 16 (the original's 'geometric consistency')."""


@dataclass
class Step:
    name: str
    argv: list[str]
    outputs: list[Path]
    done: bool = False
    ready: bool = True
    """False while the step's inputs are still to be made (an evaluation whose policies
    are not all trained, the report before every evaluation)."""


@dataclass
class Plan:
    steps: list[Step] = field(default_factory=list)

    def add(
        self, name: str, argv: list[str], outputs: list[Path], done: bool, ready: bool = True
    ) -> None:
        self.steps.append(Step(name, argv, outputs, done, ready))

    def evals(self) -> list[Step]:
        return [s for s in self.steps if s.argv[len(EXE) : len(EXE) + 1] == ["eval"]]

    def next_step(self) -> Step | None:
        """The step to run next: an evaluation whose policies are all trained comes
        before any further training (so each sitting ends with every result it can
        have), otherwise the first step not done whose inputs exist; None when
        everything is done."""
        evals = [s for s in self.evals() if not s.done and s.ready]
        left = [s for s in self.steps if not s.done and s.ready]
        return (evals or left or [None])[0]


def _trained_steps(run: Path) -> int | None:
    """Steps in the checkpoint of run directory ``run``; None when it has none, -1 when
    it cannot be read (``train --resume`` then says why)."""
    from egospeedup.policy.checkpoint import CHECKPOINT, checkpoint_step

    ck = run / CHECKPOINT
    if not ck.is_file():
        return None
    try:
        return checkpoint_step(ck)
    except Exception:
        return -1


def _train_steps(
    task: str, pol: Path, files: dict[str, Path], budget: int, seeds: list[int], opts: list[str]
) -> list[Step]:
    """The ``train`` calls that finish every (method, seed) policy of ``files`` (method ->
    training file) under ``pol/<method>/seed<k>/``, skipping the finished ones.

    One call trains several policies only when it can take them all as one group: fresh
    policies of the same seeds together, and interrupted ones by the step their
    checkpoints reached (policies resumed together must have stopped at the same step).
    So a seed added later, or runs that stopped at different steps, resume correctly.
    """
    groups: dict[tuple[int | None, tuple[int, ...]], list[str]] = {}
    for m in files:
        by_step: dict[int | None, list[int]] = {}
        for s in seeds:
            got = _trained_steps(pol / m / f"seed{s}")
            if got is None or got < budget:
                by_step.setdefault(got, []).append(s)
        for got, ss in by_step.items():
            groups.setdefault((got, tuple(ss)), []).append(m)
    steps = []
    for (got, ss), ms in groups.items():
        out = pol if len(ms) > 1 else pol / ms[0]
        argv = [*EXE, "train", *[str(files[m]) for m in ms], "-o", str(out)]
        argv += ["--steps", str(budget), *[x for s in ss for x in ("--seed", str(s))]]
        argv += ["--seed-dirs", *opts] + ([] if got is None else ["--resume"])
        name = f"{task}: train {', '.join(ms)}"
        if list(ss) != list(seeds):
            name += f" (seed {', '.join(map(str, ss))})"
        if got is not None:
            name += f" (resumed from step {got})"
        steps.append(Step(name, argv, [pol / m for m in ms]))
    return steps


def _evaluated(path: Path, label: str, trials: int) -> bool:
    try:
        d = json.loads((path / "eval.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return False
    return any(r["label"] == label and r["trials"] >= trials for r in d.get("runs", []))


def build_plan(
    out: Path,
    tasks: list[str],
    *,
    data: Path,
    steps: dict[str, int],
    seeds: list[int],
    trials: int,
    workers: int,
    jobs: int,
) -> Plan:
    """Every step of the comparison, each marked done where its outputs are complete;
    ``steps`` is the training budget per task."""

    plan = Plan()
    for task in tasks:
        d, budget = out / task, steps[task]
        robot, human = data / task / "robot.h5", data / task / "human.csv"
        for name, opts in TEMPOS.items():
            p = d / f"{name}.csv"
            plan.add(
                f"{task}: {name}",
                [*EXE, "tempo", str(robot), str(human), "-o", str(p), *opts],
                [p],
                p.is_file(),
            )
        proxy = d / "proxy"
        got = _trained_steps(proxy)
        ok, started = got is not None and got >= budget, got is not None
        plan.add(
            f"{task}: DemoSpeedup proxy (H={PROXY_HORIZON})",
            [
                *EXE,
                "train",
                str(robot),
                "-o",
                str(proxy),
                "--steps",
                str(budget),
                "--horizon",
                str(PROXY_HORIZON),
                "--seed",
                "0",
            ]
            + (["--resume"] if started and not ok else []),
            [proxy / "checkpoint.pt"],
            ok,
        )
        labels = d / "labels.csv"
        plan.add(
            f"{task}: DemoSpeedup labels",
            [
                *EXE,
                "entropy",
                str(proxy),
                str(robot),
                "-o",
                str(labels),
                "--seed",
                "0",
                "--plot",
                str(d / "labels.png"),
            ],
            [labels],
            labels.is_file(),
        )
        for m, opts in RETIMED.items():
            f = d / f"{m}.h5"
            opts = [str(d / o) if o.endswith(".csv") else o for o in opts]
            plan.add(
                f"{task}: retime {m}",
                [*EXE, "retime", str(robot), *opts, "-o", str(f)],
                [f],
                f.is_file(),
            )
        pol = d / "policies"
        common = ["--jobs", str(jobs), "--threads", str(jobs)]
        todo = _train_steps(task, pol, {m: d / f"{m}.h5" for m in RETIMED}, budget, seeds, common)
        for m, opts in TRAINED.items():
            todo += _train_steps(task, pol, {m: robot}, budget, seeds, [*opts, *common])
        plan.steps += todo
        if not todo:
            plan.add(f"{task}: train every method", [], [pol], True)
        for m in [*RETIMED, *TRAINED]:
            e = d / "eval" / m
            trained = [_trained_steps(pol / m / f"seed{s}") for s in seeds]
            plan.add(
                f"{task}: eval {m}",
                [
                    *EXE,
                    "eval",
                    str(pol / m),
                    "--task",
                    task,
                    "--trials",
                    str(trials),
                    "--workers",
                    str(workers),
                    "-o",
                    str(e),
                ],
                [e / "eval.json"],
                _evaluated(e, m, trials * len(seeds)),
                ready=all(got is not None and got >= budget for got in trained),
            )
    evals = [str(out / t / "eval" / m) for t in tasks for m in [*RETIMED, *TRAINED]]
    plan.add(
        "report",
        [*EXE, "report", *evals, "-o", str(out)],
        [out / "table1.md"],
        False,
        ready=all(s.done for s in plan.evals()),
    )
    return plan


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m egospeedup.paper", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--out", type=Path, default=Path("runs/paper"))
    ap.add_argument("--data", type=Path, default=Path("data"))
    ap.add_argument("--task", action="append", choices=TASK_NAMES, help="default: every task")
    ap.add_argument(
        "--steps",
        type=int,
        default=None,
        help="training steps for every task (default: the per-task budget, "
        + ", ".join(f"{t} {n}" for t, n in TASK_STEPS.items())
        + ")",
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--dry-run", action="store_true", help="print the plan and stop")
    a = ap.parse_args(argv)
    tasks = a.task or list(TASK_NAMES)
    t0 = time.time()
    while True:
        plan = build_plan(
            a.out,
            tasks,
            data=a.data,
            steps={t: TASK_STEPS[t] if a.steps is None else a.steps for t in tasks},
            seeds=a.seeds,
            trials=a.trials,
            workers=a.workers,
            jobs=a.jobs,
        )
        left = [s for s in plan.steps if not s.done]
        done = len(plan.steps) - len(left)
        print(f"paper: {done}/{len(plan.steps)} steps done, {len(left)} left", flush=True)
        if a.dry_run:
            for s in plan.steps:
                wait = "" if s.done or s.ready else "  (waits for its inputs)"
                print(f"  [{'x' if s.done else ' '}] {s.name}{wait}")
            return 0
        step = plan.next_step()
        if step is None:
            if left:  # cannot happen with the plan's order; say so rather than loop
                print(f"paper: nothing can run; waiting: {left[0].name}", file=sys.stderr)
                return 1
            break
        print(f"paper: {step.name}\n  $ {shlex.join(step.argv)}", flush=True)
        rc = subprocess.call(step.argv)
        if rc != 0:
            print(
                f"paper: step failed (exit {rc}): {step.name}; fix it and run again",
                file=sys.stderr,
            )
            return rc
        if step.name == "report":
            break
    print(f"paper: finished in {time.time() - t0:.0f} s; tables in {a.out}", flush=True)
    return 0


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except BrokenPipeError:  # `--dry-run | head`: the reader has what it wanted
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(0) from None
