"""Simulation and learning commands: ``collect``, ``train``, ``eval``.

Torch and MuJoCo are imported inside the commands, when they run.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from egospeedup.cli.app import (
    _STATE,
    ExecHistory,
    Force,
    TaskName,
    _Command,
    _config_options,
    _field_value,
    _given,
    _refuse_existing,
    app,
)
from egospeedup.errors import UsageError
from egospeedup.eval.replay import replay_file, replay_table
from egospeedup.eval.runner import EvalConfig, evaluate_runs
from egospeedup.policy.config import TrainConfig, parse_tempo_range
from egospeedup.sim.servo import DEFAULT_ACCEL_LIMIT, SPEED_TOLERANCE, TCP_STOP_SPEED, ArmLimits


@app.command(cls=_Command)
def collect(
    task: Annotated[TaskName, typer.Option(help="Which task to demonstrate.")],
    output: Annotated[
        Path,
        typer.Option(
            "-o", "--output", help="Folder for robot.h5 and human.csv.", show_default=False
        ),
    ],
    robot_demos: Annotated[
        int, typer.Option(min=1, max=10_000, help="Successful robot demonstrations to keep.")
    ] = 80,
    human_demos: Annotated[
        int, typer.Option(min=1, max=10_000, help="Successful human demonstrations to keep.")
    ] = 40,
    seed: Annotated[
        int, typer.Option(min=0, max=2**31 - 1, help="Seed of the demonstration configurations.")
    ] = 0,
    workers: Annotated[
        int,
        typer.Option(
            min=1, max=64, help="Processes recording in parallel (same files for any number)."
        ),
    ] = 1,
    overwrite: Annotated[
        bool,
        typer.Option(
            "--overwrite", help="Replace robot.h5 and human.csv already in OUTPUT.", metavar=""
        ),
    ] = False,
) -> None:
    """Record robot (teleoperation-like, 10 Hz) and human (20 Hz) demonstrations in the simulation.

    Writes OUTPUT/robot.h5 (robomimic layout, with phase_boundaries from `segment`, states
    for replay, train/valid masks) and OUTPUT/human.csv (human phase boundaries).

    Example: egospeedup collect --task block --robot-demos 80 --human-demos 40 --seed 0 -o data/block
    """
    from egospeedup.sim.collect import collect as run_collect

    s = run_collect(
        task.value,
        robot_demos,
        human_demos,
        seed,
        output,
        progress=True,
        workers=workers,
        overwrite=overwrite,
    )
    typer.echo(
        f"wrote {s.robot_path} ({s.robot_kept} robot demos, {s.robot_steps} steps; "
        f"{s.robot_kept}/{s.robot_attempts} attempts kept) and {s.human_path} "
        f"({s.human_kept}/{s.human_attempts} human attempts kept)"
    )


@app.command(cls=_Command)
@_config_options(TrainConfig)
def train(
    ctx: typer.Context,
    data: Annotated[
        list[Path],
        typer.Argument(
            help="Retimed files (action_chunks) or plain robot files (nominal chunks); several "
            "files with the same observation and action sizes train together in one process.",
            show_default=False,
        ),
    ],
    output: Annotated[
        Path,
        typer.Option(
            "-o",
            "--output",
            help="Run directory to write (with several seeds or files: the folder holding them).",
            show_default=False,
        ),
    ],
    seed: Annotated[
        list[int] | None,
        typer.Option(
            min=0,
            metavar="<int>",
            help="Seed of the split, initialisation, batches and noise; repeat it to train one "
            "policy per seed in one process (OUTPUT/seed<k>/).  \\[default: 0]",
            show_default=False,
        ),
    ] = None,
    speed_aug: Annotated[
        str | None,
        typer.Option(
            "--speed-aug",
            metavar="LO:HI",
            help="SpeedAug-prior: each sample's chunk at a tempo v ~ U[LO, HI] drawn per "
            "sample, no speed input (paper: 1:3; plain robot file).",
            show_default=False,
            rich_help_panel="Method",
        ),
    ] = None,
    autospeed: Annotated[
        str | None,
        typer.Option(
            "--autospeed",
            metavar="LO:HI",
            help="AutoSpeed: candidate tempos LO..HI (step 0.1, below 1 allowed), targets "
            "selected per sample in training (paper: 0.8:2.2; plain robot file; dit).",
            show_default=False,
            rich_help_panel="Method",
        ),
    ] = None,
    jobs: Annotated[
        int,
        typer.Option(
            min=1,
            help="Processes to split several policies over, side by side (each gets "
            "threads/jobs threads; on a small CPU two 1-thread processes outrun one).",
            rich_help_panel="Machine",
        ),
    ] = 1,
    resume: Annotated[
        bool,
        typer.Option(
            "--resume", help="Continue the run(s) in OUTPUT from their checkpoints.", metavar=""
        ),
    ] = False,
    seed_dirs: Annotated[
        bool,
        typer.Option(
            "--seed-dirs",
            help="Write each policy into seed<k>/ even for one seed, so that seeds trained "
            "later join the same method folder (eval pools them).",
            metavar="",
        ),
    ] = False,
    **config: object,
) -> None:
    """Train the flow-matching action-chunk policy (compact ManiFlow) on robot files.

    Inputs: the last 2 low-dimensional observation steps; output: a chunk of H actions.
    Writes config.json, checkpoint.pt (EMA weights, normaliser), train_log.csv and
    loss.png to each run directory. Several seeds (--seed 0 --seed 1) or files train
    together, each exactly as it would alone, into OUTPUT/seed<k>/ or OUTPUT/<file
    stem>/ (and seed<k>/ below it): in one process, or split over --jobs processes.
    Ctrl-C (or SIGTERM, e.g. `kill PID`) saves the checkpoints; --resume continues them.

    Example: egospeedup train retimed.h5 -o runs/egospeedup --seed 0 --seed 1
    """
    from egospeedup.policy.train import MemberSpec, train_jobs

    aug = parse_tempo_range(speed_aug, "--speed-aug") if speed_aug is not None else None
    auto = parse_tempo_range(autospeed, "--autospeed") if autospeed is not None else None
    if aug and auto:
        raise UsageError("--speed-aug and --autospeed are different methods; give one")

    given = frozenset(n for n in ctx.params if _given(ctx, n))
    seeds = list(dict.fromkeys(seed or [0]))
    stems = [d.stem for d in data]
    if len(set(stems)) < len(stems):
        raise UsageError("the data files must have distinct names (each gets OUTPUT/<name>/)")
    specs = []
    for d in data:
        base = output / d.stem if len(data) > 1 else output
        for s in seeds:
            run = base / f"seed{s}" if len(seeds) > 1 or seed_dirs else base
            kw = {k: _field_value(v) for k, v in config.items()}
            kw["obs_keys"] = list(kw["obs_keys"] or [])
            cfg = TrainConfig(**kw, seed=s, speed_aug=aug, autospeed=auto)
            specs.append(MemberSpec(d, run, cfg, explicit=given))
    results = train_jobs(specs, jobs, resume=resume, progress=True)
    if results[0].interrupted:
        _STATE["interrupt_reported"] = True
        typer.echo(
            f"interrupted at step {results[0].step}; checkpoints saved in {output} "
            "(continue with --resume)"
        )
        raise typer.Exit(130)
    for r in results:
        val = "-" if r.val_loss is None else f"{r.val_loss:.4f}"
        typer.echo(
            f"wrote {r.run_dir}: {r.step} steps, {r.parameters:,} parameters, loss "
            f"{r.final_loss:.4f}, validation loss {val}"
        )
    n_proc = min(jobs, len(results))
    typer.echo(
        f"{len(results)} polic{'y' if len(results) == 1 else 'ies'} in {n_proc} "
        f"process{'' if n_proc == 1 else 'es'}: "
        f"{sum(r.samples_per_s for r in results):.0f} samples/s in all"
    )


def _default_eval_dir(task: str) -> Path:
    """``out/eval/<task>-<date>-<time>/``: where ``eval`` writes without ``-o``."""

    return Path("out") / "eval" / f"{task}-{time.strftime('%Y%m%d-%H%M%S')}"


@app.command("eval", cls=_Command)
def eval_(
    runs: Annotated[
        list[Path] | None,
        typer.Argument(
            help="Methods: run directories from `egospeedup train`, or folders of them (training "
            "seeds, pooled as one method); the first is the reference (Nominal).",
            show_default=False,
        ),
    ] = None,
    task: Annotated[TaskName, typer.Option(help="The simulated task.")] = TaskName.block,
    trials: Annotated[
        int, typer.Option(min=1, help="Held-out evaluation configurations per seed.")
    ] = 20,
    first_config: Annotated[
        int,
        typer.Option(
            min=0,
            metavar="N",
            help="Start at configuration N (e.g. 50: a range the tracked evaluations do not "
            "use, for choosing a method's parameters).",
        ),
    ] = 0,
    seeds: Annotated[
        list[int] | None,
        typer.Option(
            "--seeds",
            metavar="<int>",
            help="Policy sampling seeds (repeat the option).  \\[default: 0]",
            show_default=False,
        ),
    ] = None,
    workers: Annotated[
        int, typer.Option(min=1, help="Parallel worker processes (results do not depend on it).")
    ] = 1,
    lockstep: Annotated[
        int,
        typer.Option(
            min=1,
            help="Run each worker's trials N at a time, side by side, every round of plans "
            "in one batched forward (1: one trial at a time; docs/evaluation.md).",
        ),
    ] = 1,
    action_steps: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Actions executed from each predicted chunk before re-planning; with "
            "--replay, replay the file's chunks K at a time as a policy would.  "
            "\\[default: 8; with --replay: step by step]",
            show_default=False,
        ),
    ] = None,
    flow_steps: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Euler steps of the sampler.  \\[default: the run's, 10]",
            show_default=False,
        ),
    ] = None,
    replay: Annotated[
        Path | None,
        typer.Option(
            help="Instead of policies: replay a retimed HDF5 open-loop (is a tempo executable?).",
            show_default=False,
        ),
    ] = None,
    episodes: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="With --replay: only the first N episodes.  \\[default: all]",
            show_default=False,
        ),
    ] = None,
    output: Annotated[
        Path | None,
        typer.Option(
            "-o",
            "--output",
            help="Report folder (eval.json, table.md, plots).  \\[default: out/eval/<task>-<date>-<time>/]",
            show_default=False,
        ),
    ] = None,
    video: Annotated[
        int,
        typer.Option(
            min=0,
            metavar="N",
            help="Render the first N trials of each run to REPORT_DIR/videos/*.mp4 from the "
            "workspace camera (offscreen; MUJOCO_GL=egl unless set).",
        ),
    ] = 0,
    gripper_hysteresis: Annotated[
        bool,
        typer.Option(
            "--gripper-hysteresis/--no-gripper-hysteresis",
            help="Decode the gripper command as open/closed with hysteresis (close above 0.6, "
            "open below 0.4), the same for every run.",
            metavar="",
        ),
    ] = True,
    allow_incomplete: Annotated[
        bool,
        typer.Option(
            "--allow-incomplete",
            help="Evaluate runs whose training stopped before its configured steps (warns).",
            metavar="",
        ),
    ] = False,
    exec_tempo: Annotated[
        list[str] | None,
        typer.Option(
            metavar="V|TEMPO.csv",
            help="Execute every policy faster, without training: each predicted chunk "
            "resampled by Eq. 2 at tempo V (a number >= 1), or per phase at the mean tempo "
            "of each phase of a tempo table from `egospeedup tempo` (the phase found online "
            "from the gripper command and object motion, as `segment` finds it). Repeat it "
            "to evaluate each tempo as its own row, paired trial for trial, the first the "
            "reference (e.g. --exec-tempo 1 --exec-tempo 2).",
            show_default=False,
            rich_help_panel="Execution tempo",
        ),
    ] = None,
    force_table: Annotated[
        bool,
        typer.Option(
            "--force-table",
            help="Use an --exec-tempo table whose provenance names another task.",
            metavar="",
            rich_help_panel="Execution tempo",
        ),
    ] = False,
    exec_history: Annotated[
        ExecHistory,
        typer.Option(
            help="The observation history at an execution tempo: recorded (the last "
            "observations, a control period apart), interpolated (back-interpolated to the "
            "spacing the policy was trained on) or substep (the simulation's state that "
            "much earlier).",
            rich_help_panel="Execution tempo",
        ),
    ] = ExecHistory.recorded,
    exec_entries: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Resampled entries executed per plan.  \\[default: round(K / V), so a plan "
            "covers --action-steps K of the policy's own steps]",
            show_default=False,
            rich_help_panel="Execution tempo",
        ),
    ] = None,
    label: Annotated[
        list[str] | None,
        typer.Option(
            metavar="NAME",
            help="The methods' names in the report, one per RUN_DIR in order "
            "(repeat).  \\[default: the run folders' names]",
            show_default=False,
        ),
    ] = None,
    accel_limit: Annotated[
        float,
        typer.Option(
            metavar="RAD/S2",
            help="Joint acceleration limit of the trajectory generator (> 0; the largest "
            "URScript accepts; Universal Robots' MoveIt configuration uses 5).",
            rich_help_panel="The arm",
        ),
    ] = DEFAULT_ACCEL_LIMIT,
    jerk_limit: Annotated[
        float | None,
        typer.Option(
            metavar="RAD/S3",
            help="Joint jerk limit of the generator (> 0).  \\[default: none]",
            show_default=False,
            rich_help_panel="The arm",
        ),
    ] = None,
    speed_tolerance: Annotated[
        float,
        typer.Option(
            metavar="RAD/S",
            help="How far a joint may pass its rated 3.14 rad/s before the arm "
            "protective-stops (>= 0; Universal Robots' 1.15 deg/s).",
            rich_help_panel="The arm",
        ),
    ] = SPEED_TOLERANCE,
    tcp_stop: Annotated[
        float,
        typer.Option(
            metavar="M/S",
            help="TCP speed past which the arm protective-stops (> 0; 50 mm/s tolerance "
            "on top; PolyScope's least restrictive preset; its default preset: 1.5).",
            rich_help_panel="The arm",
        ),
    ] = TCP_STOP_SPEED,
    force: Force = False,
) -> None:
    """Evaluate in the MuJoCo UR5e simulation: success rate, execution time, speedup.

    Policies run closed-loop at 10 Hz on the task's held-out configurations (the same for
    every run, so trials pair up): predict a chunk from the last 2 observations, execute
    its first --action-steps actions, re-plan, until success or the time limit. With
    --exec-tempo the same policies run faster (docs/execution.md). With
    --replay, a retimed file is replayed open-loop instead: the arm is sent
    a(s + v(s) - 1) each control step. Every trial records its peak joint and TCP speed.

    Example: egospeedup eval runs/nominal runs/egospeedup --task block --trials 20 -o report

    Example: egospeedup eval runs/nominal --exec-tempo 2 --exec-history interpolated --label exec_2x

    Example: egospeedup eval runs/nominal --exec-tempo 1 --exec-tempo 2 --exec-tempo tempo.csv
    """
    _refuse_existing(force, output / "eval.json" if output is not None else None)
    if replay is not None:
        if runs:
            raise UsageError("give either RUN_DIRs or --replay, not both")
        if video:
            raise UsageError("--video renders policy trials; it does not apply to --replay")
        if exec_tempo or label or force_table:
            raise UsageError(
                "--exec-tempo and --label apply to policies; --replay replays a file "
                "(its speed: retime --factor)"
            )

        if output is None:
            output = _default_eval_dir(task.value)
        limits = ArmLimits.with_accel(
            accel_limit, jerk_limit, speed_tolerance=speed_tolerance, tcp_stop=tcp_stop
        )
        report = replay_file(
            replay,
            task.value,
            output,
            limit=episodes,
            action_steps=action_steps,
            progress=True,
            limits=limits,
        )
        typer.echo(replay_table(report, replay.name))
        typer.echo(f"wrote {output}/ (eval.json)")
        return
    if episodes is not None:
        raise UsageError("--episodes applies only with --replay (policies run --trials)")
    if not runs:
        raise UsageError("give one or more RUN_DIRs (or --replay RETIMED.h5)")

    config = EvalConfig(
        task.value,
        trials=trials,
        first_config=first_config,
        seeds=tuple(seeds or ()),
        workers=workers,
        lockstep=lockstep,
        action_steps=8 if action_steps is None else action_steps,
        flow_steps=flow_steps,
        video=video,
        gripper_hysteresis=gripper_hysteresis,
        allow_incomplete=allow_incomplete,
        exec_tempo=tuple(exec_tempo or ()),
        exec_history=exec_history.value,
        exec_entries=exec_entries,
        force_table=force_table,
        labels=tuple(label or ()),
        accel_limit=accel_limit,
        jerk_limit=jerk_limit,
        speed_tolerance=speed_tolerance,
        tcp_stop=tcp_stop,
    )
    if output is None:
        output = _default_eval_dir(task.value)
    report = evaluate_runs(runs, config, output, progress=True)
    typer.echo(report["table"])
    n_videos = sum(1 for t in report["trials"] if t["video"])
    typer.echo(
        f"wrote {output}/ (eval.json, table.md, "
        + ("grasp.md, " if (output / "grasp.md").is_file() else "")
        + "success_time.png, failures.png"
        + (f", videos/ with {n_videos} MP4 files" if video else "")
        + ")"
    )
