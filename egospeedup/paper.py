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
  (``--autospeed 0.8:2.2``) from the plain robot file; each (method, seed) policy is
  one ``train`` call, so a finished one is never retrained and an interrupted one
  resumes from its checkpoint;
- one evaluation per method (trials are reproducible per (configuration, seed), so the
  per-method evaluations pair exactly as one joint evaluation would), run as soon as
  all of the method's policies are trained, before any further training, so a sitting
  that stops early still ends with every result it could have;
- finally ``egospeedup report`` over both tasks into ``OUT/``: table1.md, table2.md,
  failures.png, tempo.png.

Only what an unfinished evaluation needs is run: once a method is evaluated, the steps
behind it (its policies, retimed file, tempo table) are skipped even where their outputs
are missing, so a folder holding only the finished ``eval.json`` files (tracked in git,
``OUT/<task>/eval/<method>/``) resumes by training what is not evaluated yet.
``--methods`` evaluates a subset, trained in the order given; ``TASK:METHOD`` names a
method on one task only (``--methods block:ego_median rope:speedaug``).

Steps run side by side up to ``--jobs`` CPU cores (a training takes one core, an
evaluation its workers); a step starts once what it reads is made and nothing running
writes it. Each step's output goes to ``OUT/logs/<step>.log``; the driver prints when
each starts and ends. SIGTERM or Ctrl-C stops the running steps, which save what they
have. One driver at a time per ``OUT`` (``OUT/.paper.pid``).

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

from egospeedup.policy.checkpoint import RATIO_TEMPO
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
METHODS = (*RETIMED, *TRAINED)
"""Every method of both tables (its label: its run and evaluation folders' name)."""
PROXY_HORIZON = 32
"""DemoSpeedup's proxy chunk: twice the final H = 16 (the original's 'geometric consistency')."""


@dataclass
class Step:
    """One command of the plan. ``outputs``: what it writes (a train step: its run folder);
    ``needs``: what it reads that another step makes. ``slots``: the CPU cores it keeps
    busy (an evaluation's ``--workers``, lowered to what is free when it starts)."""

    name: str
    argv: list[str]
    outputs: list[Path]
    done: bool = False
    ready: bool = True
    """False while the step's inputs are still to be made (an evaluation whose policies
    are not all trained, the report before every evaluation)."""
    needs: list[Path] = field(default_factory=list)
    slots: int = 1
    skip: str = ""
    """Why the step is not run although not done (e.g. every evaluation that reads what
    it makes is finished); empty for a step that is part of the work left."""

    @property
    def left(self) -> bool:
        """Part of the work still to do: neither done nor skipped."""
        return not self.done and not self.skip

    def overlaps(self, other: Step) -> bool:
        """Whether one of the two steps writes what the other reads or writes: they must
        not run at the same time (two readers of one file may)."""
        return any(
            _near(a, b) for a in self.outputs for b in [*other.outputs, *other.needs]
        ) or any(_near(a, b) for a in self.needs for b in other.outputs)

    def feeds(self, other: Step) -> bool:
        """Whether this step makes something ``other`` reads."""
        return any(_near(a, b) for a in self.outputs for b in other.needs)


def _near(a: Path, b: Path) -> bool:
    """One path is the other or lies inside it."""
    return a == b or a.is_relative_to(b) or b.is_relative_to(a)


@dataclass
class Plan:
    steps: list[Step] = field(default_factory=list)

    def add(self, name: str, argv: list[str], outputs: list[Path], done: bool, **kw) -> None:
        self.steps.append(Step(name, argv, outputs, done, **kw))

    def evals(self) -> list[Step]:
        return [s for s in self.steps if s.argv[len(EXE) : len(EXE) + 1] == ["eval"]]

    def runnable(self, running: list[Step] = ()) -> list[Step]:
        """The steps that may start now, in the order to start them: left (not done, not
        skipped), inputs made, nothing in common with a ``running`` step. Evaluations
        whose policies are all trained come first, before any further training (so each
        sitting ends with every result it can have), then the plan's order."""
        ok = [
            s for s in self.steps if s.left and s.ready and not any(s.overlaps(r) for r in running)
        ]
        evals = [s for s in ok if s in self.evals()]
        return evals + [s for s in ok if s not in evals]

    def skip_unneeded(self, roots: list[Step], why: str) -> None:
        """Mark ``why`` on every step left that no root needs: the roots, and whatever a
        needed step that is not done reads, are needed (a finished evaluation needs
        nothing more, so the policies, retimed files and tables behind it are not made
        again when they are missing, e.g. on a fresh clone that holds only eval.json)."""
        needed, todo = {id(s) for s in roots}, [s for s in roots if not s.done]
        while todo:
            step = todo.pop()
            for s in self.steps:
                if id(s) not in needed and s.feeds(step):
                    needed.add(id(s))
                    if not s.done:
                        todo.append(s)
        for s in self.steps:
            if id(s) not in needed and s.left:
                s.skip = why

    def next_step(self) -> Step | None:
        """The step to run next when one runs at a time; None when nothing can run."""
        return (self.runnable() or [None])[0]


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
    """One ``train`` call per (method, seed) policy of ``files`` (method -> training file)
    not yet trained to ``budget``, writing ``pol/<method>/seed<k>/`` (``--seed-dirs``);
    an interrupted one resumes from its checkpoint. One policy per process: on a CPU a
    vmapped group of K members costs about K lone runs, so the driver gains nothing by
    grouping and, running the calls side by side, never leaves a core idle while one
    policy of a group finishes later than the others; a seed added later, or runs that
    stopped at different steps, resume on their own."""
    steps = []
    for m, f in files.items():
        for k in seeds:
            run = pol / m / f"seed{k}"
            got = _trained_steps(run)
            if got is not None and got >= budget:
                continue
            argv = [*EXE, "train", str(f), "-o", str(pol / m), "--steps", str(budget)]
            argv += ["--seed", str(k), "--seed-dirs", *opts]
            argv += [] if got is None else ["--resume"]
            name = f"{task}: train {m} (seed {k})"
            name += "" if got is None else f" (resumed from step {got})"
            steps.append(Step(name, argv, [run], ready=f.is_file(), needs=[f]))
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
    threads: int = 1,
    methods: list[str] | None = None,
) -> Plan:
    """Every step of the comparison, each marked done where its outputs are complete and
    ready where its inputs are; ``steps`` is the training budget per task, ``threads``
    the torch threads of each training process. ``methods``: evaluate only these (of
    :data:`METHODS`; default all), trained in that order, each on every task, or on one
    task as ``TASK:METHOD``; the report then covers them and every method already
    evaluated. A step that no evaluation left needs is skipped (``Step.skip``): once a
    method is evaluated its policies, retimed file and tempo table are not needed, so a
    folder that holds only finished ``eval.json`` files resumes without retraining."""

    plan = Plan()
    for task in tasks:
        asked = _asked(methods, task)
        order = [*asked, *(m for m in METHODS if m not in asked)]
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
        ok = got is not None and got >= budget
        plan.add(
            f"{task}: DemoSpeedup proxy (H={PROXY_HORIZON})",
            [*EXE, "train", str(robot), "-o", str(proxy), "--steps", str(budget)]
            + ["--horizon", str(PROXY_HORIZON), "--seed", "0", "--threads", str(threads)]
            + (["--resume"] if got is not None and not ok else []),
            [proxy],
            ok,
        )
        labels = d / "labels.csv"
        argv = [*EXE, "entropy", str(proxy), str(robot), "-o", str(labels), "--seed", "0"]
        plan.add(
            f"{task}: DemoSpeedup labels",
            [*argv, "--plot", str(d / "labels.png")],
            [labels],
            labels.is_file(),
            ready=ok,
            needs=[proxy],
        )
        for m, opts in RETIMED.items():
            f = d / f"{m}.h5"
            src = [d / o for o in opts if o.endswith(".csv")]
            opts = [str(d / o) if o.endswith(".csv") else o for o in opts]
            plan.add(
                f"{task}: retime {m}",
                [*EXE, "retime", str(robot), *opts, "-o", str(f)],
                [f],
                f.is_file(),
                ready=all(p.is_file() for p in src),
                needs=src,
            )
        pol = d / "policies"
        common = ["--threads", str(threads)]
        todo = []
        for m in order:
            f = robot if m in TRAINED else d / f"{m}.h5"
            todo += _train_steps(task, pol, {m: f}, budget, seeds, [*TRAINED.get(m, []), *common])
        plan.steps += todo
        if not todo:
            plan.add(f"{task}: train every method", [], [pol], True)
        for m in METHODS:
            e = d / "eval" / m
            trained = [_trained_steps(pol / m / f"seed{s}") for s in seeds]
            argv = [*EXE, "eval", str(pol / m), "--task", task, "--trials", str(trials)]
            done = _evaluated(e, m, trials * len(seeds))
            plan.add(
                f"{task}: eval {m}",
                [*argv, "--workers", str(workers), "-o", str(e)],
                [e],
                done,
                ready=all(got is not None and got >= budget for got in trained),
                needs=[pol / m],
                slots=workers,
                # a finished evaluation is done, not skipped, whatever --methods says
                skip="" if done or methods is None or m in asked else "not in --methods",
            )
    evals = [s for s in plan.evals() if not s.skip]  # asked, or finished (never skipped)
    eval_dirs = [s.outputs[0] for s in evals]
    plan.add(
        "report",
        [*EXE, "report", *map(str, eval_dirs), "-o", str(out), *_tempo_data(eval_dirs, seeds)],
        [out / "table1.md", out / "table2.md", out / "failures.png", out / "tempo.png"],
        False,
        ready=all(s.done for s in evals),
        needs=eval_dirs,
    )
    plan.skip_unneeded([plan.steps[-1]], "not needed by the evaluations left")
    return plan


def _tempo_data(evals: list[Path], seeds: list[int]) -> list[str]:
    """``report --tempo-data`` for the evaluations ``evals`` (``OUT/TASK/eval/METHOD``):
    the layout's retimed file of each retimed method where it is on this machine,
    SpeedAug-prior's range and AutoSpeed's ratio-head tempo (its first seed's run) where
    trained, so the tempo figure draws every method whose data is here even when its
    policies were trained (and its runs' config.json left) on another machine. Nominal
    is left out (tempo 1: the figure's dashed line)."""
    out = []
    for e in evals:
        d, m = e.parent.parent, e.name
        if m == "speedaug":
            src = TRAINED[m][1]
        else:
            f = (
                d / "policies" / m / f"seed{seeds[0]}" / RATIO_TEMPO
                if m == "autospeed"
                else d / f"{m}.h5"
            )
            src = str(f) if m != "nominal" and f.is_file() else None
        if src is not None:
            out += ["--tempo-data", f"{d.name}:{m}={src}"]
    return out


def _slug(name: str) -> str:
    """A step's log file name: ``block: train nominal (seed 1)`` -> ``block_train_nominal_seed1``
    (the resume suffix dropped, so a resumed step appends to the same log)."""
    name = name.split(" (resumed")[0]
    return "_".join("".join(c if c.isalnum() else " " for c in name).split()).replace(
        "seed_", "seed"
    )


def _with_workers(argv: list[str], n: int) -> list[str]:
    i = argv.index("--workers")
    return [*argv[: i + 1], str(n), *argv[i + 2 :]]


class _Stop(Exception):
    """SIGTERM to the driver: stop the running steps (they save) and leave."""


def run_plan(build, jobs: int, logs: Path, t0: float) -> int:
    """Run the plan's steps, up to ``jobs`` CPU cores' worth at a time, until none is left.

    ``build()`` re-reads the plan from disk after every step that ends, so what a finished
    step made (a trained policy, a table) makes the next steps ready. Each step's output
    goes to ``logs/<step>.log``; the driver prints when each starts and ends. A failed
    step stops new starts; the running ones finish. SIGTERM or Ctrl-C stops the running
    steps, which save what they have (training saves its checkpoints), so a later run
    continues from there. Returns the exit status."""
    import os
    import signal

    logs.mkdir(parents=True, exist_ok=True)
    running: dict[subprocess.Popen, tuple[Step, float]] = {}
    failed: list[str] = []

    def on_term(signum: int, frame: object) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        raise _Stop

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        while True:
            plan = build()
            busy = [s for s, _ in running.values()]
            free = jobs - sum(s.slots for s in busy)
            if not failed:
                for step in plan.runnable(busy):
                    want = min(step.slots, jobs)
                    if step in plan.evals() and free >= 1:
                        want = min(want, free)  # an evaluation takes the cores that are free
                    if want > free:
                        continue
                    argv = _with_workers(step.argv, want) if "--workers" in step.argv else step.argv
                    step.slots = want
                    log = logs / f"{_slug(step.name)}.log"
                    with log.open("a", encoding="utf-8") as fh:
                        fh.write(f"$ {shlex.join(argv)}\n")
                        fh.flush()
                        env = {**os.environ, "OMP_NUM_THREADS": str(want)}
                        proc = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, env=env)
                    running[proc] = (step, time.time())
                    busy.append(step)
                    free -= want
                    print(f"paper: started  {step.name}  (log: {log})", flush=True)
            if not running:  # nothing started, nothing left running
                if failed:
                    print(f"paper: stopped after a failure: {'; '.join(failed)}", file=sys.stderr)
                    return 1
                waiting = [x.name for x in plan.steps if x.left]
                if not waiting:
                    return 0
                print(f"paper: nothing can run; waiting: {waiting[0]}", file=sys.stderr)
                return 1
            while not any(p.poll() is not None for p in running):
                time.sleep(1.0)
            for proc in [p for p in running if p.returncode is not None]:
                step, since = running.pop(proc)
                took = _took(time.time() - since)
                if proc.returncode == 0:
                    print(f"paper: finished {step.name} in {took}", flush=True)
                    if step.name == "report":
                        print(f"paper: done in {_took(time.time() - t0)}", flush=True)
                        return 0
                else:
                    log = logs / f"{_slug(step.name)}.log"
                    tail = log.read_text(encoding="utf-8", errors="replace").splitlines()[-3:]
                    failed.append(f"{step.name} (exit {proc.returncode}, log: {log})")
                    print(
                        f"paper: step failed (exit {proc.returncode}): {step.name}; its log "
                        f"{log} ends:\n"
                        + "\n".join(f"  {line}" for line in tail)
                        + (
                            f"\npaper: waiting for the {len(running)} running step(s) to end"
                            if running
                            else ""
                        ),
                        file=sys.stderr,
                        flush=True,
                    )
    except (KeyboardInterrupt, _Stop) as e:
        # Ctrl-C reaches the whole foreground group: the steps stop by themselves (a
        # second signal could cut a training's save short), so they get a grace period
        # first; SIGTERM to the driver is passed on at once (training saves on SIGTERM
        # and ignores a second one, as when the whole group was signalled).
        grace = 0.0 if isinstance(e, _Stop) else 30.0
        until = time.time() + grace
        while time.time() < until and any(p.poll() is None for p in running):
            time.sleep(0.2)
        for proc in running:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc, (step, _) in running.items():
            proc.wait()
            print(f"paper: stopped  {step.name} (exit {proc.returncode})", file=sys.stderr)
        print("paper: interrupted; run it again to continue", file=sys.stderr)
        return 143 if isinstance(e, _Stop) else 130
    finally:
        signal.signal(signal.SIGTERM, previous)


def _split(text: str) -> tuple[str, str]:
    """``TASK:METHOD`` as ``(TASK, METHOD)``; a bare ``METHOD`` as ``("", METHOD)``."""
    task, _, method = text.rpartition(":")
    return task, method


def _asked(methods: list[str] | None, task: str) -> list[str]:
    """The methods of ``methods`` (``METHOD`` or ``TASK:METHOD``) that apply to ``task``,
    in order, each once."""
    out = [m for t, m in map(_split, methods or []) if t in ("", task)]
    return list(dict.fromkeys(out))  # a name given twice trains once


def _method_arg(text: str) -> str:
    """argparse type of ``--methods``: ``METHOD`` or ``TASK:METHOD``."""
    task, m = _split(text)
    if m not in METHODS or (task and task not in TASK_NAMES):
        raise argparse.ArgumentTypeError(
            f"invalid choice: {text!r} (choose METHOD or TASK:METHOD; tasks: "
            f"{', '.join(TASK_NAMES)}; methods: {', '.join(METHODS)})"
        )
    return text


def _took(seconds: float) -> str:
    m, s = divmod(int(seconds), 60)
    h, m = divmod(m, 60)
    return f"{h} h {m:02d} min" if h else f"{m} min {s:02d} s"


def main(argv: list[str] | None = None) -> int:
    import os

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
    ap.add_argument("--workers", type=int, default=2, help="processes per evaluation")
    ap.add_argument(
        "--jobs",
        type=int,
        default=2,
        help="CPU cores to keep busy: steps run side by side up to this many "
        "(a training takes one, an evaluation its workers)",
    )
    ap.add_argument(
        "--methods",
        nargs="+",
        type=_method_arg,
        metavar="[TASK:]METHOD",
        help="evaluate only these methods, trained in this order (default: all; one of: "
        + ", ".join(METHODS)
        + "; TASK:METHOD for one task only, e.g. rope:speedaug); the report covers them "
        "and every method already evaluated",
    )
    ap.add_argument("--dry-run", action="store_true", help="print the plan and stop")
    a = ap.parse_args(argv)
    for opt in ("steps", "trials", "workers", "jobs"):
        v = getattr(a, opt)
        if v is not None and v < 1:
            ap.error(f"--{opt} must be at least 1, got {v}")
    tasks = a.task or list(TASK_NAMES)
    for m in a.methods or []:
        t = _split(m)[0]
        if t and t not in tasks:
            ap.error(f"--methods {m} names task {t}, which --task leaves out ({', '.join(tasks)})")
    threads = max(1, (os.cpu_count() or 1) // a.jobs)

    def build() -> Plan:
        return build_plan(
            a.out,
            tasks,
            data=a.data,
            steps={t: TASK_STEPS[t] if a.steps is None else a.steps for t in tasks},
            seeds=a.seeds,
            trials=a.trials,
            workers=a.workers,
            threads=threads,
            methods=a.methods,
        )

    plan = build()
    done = sum(s.done for s in plan.steps)
    left = sum(s.left for s in plan.steps)
    skipped = len(plan.steps) - done - left
    print(
        f"paper: {done}/{len(plan.steps)} steps done, "
        + (f"{skipped} not needed, " if skipped else "")
        + f"{left} left",
        flush=True,
    )
    if a.dry_run:
        for s in plan.steps:
            mark = "x" if s.done else "-" if s.skip else " "
            why = (
                f"  ({s.skip})"
                if s.skip
                else ""
                if s.done or s.ready
                else "  (waits for its inputs)"
            )
            print(f"  [{mark}] {s.name}{why}")
        return 0
    lock = a.out / ".paper.pid"
    try:
        other = int(lock.read_text())
        os.kill(other, 0)
    except (OSError, ValueError):
        pass
    else:
        if other != os.getpid():
            print(
                f"paper: another driver (pid {other}) is running on {a.out}; "
                f"stop it first, or delete {lock} if it is stale",
                file=sys.stderr,
            )
            return 1
    a.out.mkdir(parents=True, exist_ok=True)
    lock.write_text(str(os.getpid()))
    try:
        rc = run_plan(build, a.jobs, a.out / "logs", time.time())
    finally:
        lock.unlink(missing_ok=True)
    if rc == 0:
        print(f"paper: tables in {a.out}", flush=True)
    return rc


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except BrokenPipeError:  # `--dry-run | head`: the reader has what it wanted
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        raise SystemExit(0) from None
