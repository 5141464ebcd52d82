"""The ``egospeedup`` command line: one thin function per subcommand.

Each command parses its options, calls one library function, prints a short report and
exits. Library errors (:class:`egospeedup.errors.EgoSpeedupError`) and option errors
become one line on stderr and a non-zero exit code; nothing prints a traceback.
Heavy libraries are imported inside the commands that need them, so ``--help``,
``tempo`` and ``retime`` start fast and never import torch or mujoco.
"""

from __future__ import annotations

import inspect
import sys
from collections.abc import Callable, Sequence
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer
from typer.core import TyperCommand, TyperGroup

from egospeedup import __version__
from egospeedup import methods as _registry
from egospeedup.errors import EgoSpeedupError, UsageError
from egospeedup.policy.config import TrainConfig
from egospeedup.segment_human import HumanSegmentConfig

try:  # recent typer ships its own click
    from typer import TyperException as _OptionError
except ImportError:  # older typer runs on click
    from click import ClickException as _OptionError


class _Help:
    """What every command's help shares, through click's public command methods: the
    usage line names arguments as most command lines do (``DATA...``, ``[RUNS]...`` when
    optional), and ``--help`` shows no placeholder for a value it does not take."""

    def collect_usage_pieces(self, ctx) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for p in self.get_params(ctx):
            if p.param_type_name != "argument" or getattr(p, "hidden", False):
                continue
            name = (p.name or "").upper()
            name = name if p.required else f"[{name}]"
            pieces.append(name + ("..." if p.nargs != 1 else ""))
        return pieces

    def get_help_option(self, ctx):
        opt = super().get_help_option(ctx)
        if opt is not None:
            opt.metavar = ""
        return opt


class _Command(_Help, TyperCommand):
    pass


class _Group(_Help, TyperGroup):
    pass


app = typer.Typer(
    cls=_Group,
    name="egospeedup",
    help="Transfer the phase-wise tempo of human demonstrations to robot demonstrations "
    "(EgoSpeedUp), so that a behaviour-cloning policy learns to work faster.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"egospeedup {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_version,
            is_eager=True,
            help="Print the version and exit.",
            metavar="",
        ),
    ] = False,
) -> None:
    """Transfer human manipulation tempo to robot demonstrations (EgoSpeedUp).

    Data flow: robot.h5 + human.csv --tempo--> tempo.csv --retime--> retimed.h5.
    """


# Enums are defined in the library; imported here only for their (tiny) module.
from egospeedup.tempotable import Agg, Scope, TimeBase  # noqa: E402

RobotFile = Annotated[
    Path,
    typer.Argument(
        help="Robot episodes, HDF5 in the robomimic layout (/data/<demo>/actions).",
        show_default=False,
    ),
]
RobotPhases = Annotated[
    Path | None,
    typer.Option(
        "--robot-phases",
        help="Phase table CSV (demo,phase,start,end) with robot boundaries, for episodes "
        "without a phase_boundaries attribute (or to override it).",
        show_default=False,
    ),
]
Force = Annotated[
    bool,
    typer.Option("--force", help="Replace outputs that already exist.", metavar=""),
]


def _refuse_existing(force: bool, *paths: Path | None, inputs: Sequence[Path | None] = ()) -> None:
    """The output rule of every command, before any work: each of ``paths`` (None: not
    written) must not be an input or a folder, nor an existing file without --force
    (:func:`egospeedup.atomic.check_output_path`, the one place the rule lives)."""
    from egospeedup.atomic import check_output_path

    for p in paths:
        if p is not None:
            check_output_path(p, inputs, force=force)


def _config_options(cls: type) -> Callable[[Callable], Callable]:
    """Add one option per field of the dataclass ``cls`` that carries CLI metadata
    (:func:`egospeedup.policy.config.option`): its flag, help, group, bounds or choices,
    and the dataclass default. The command receives them as keyword arguments named as
    the fields. Done through the function's ``__signature__``, the standard way to state a
    callable's parameters, which typer reads like any signature."""
    import dataclasses
    import typing

    hints = typing.get_type_hints(cls)

    def deco(fn: Callable) -> Callable:
        sig = inspect.signature(fn, eval_str=True)
        params = [p for p in sig.parameters.values() if p.kind is not p.VAR_KEYWORD]
        for f in dataclasses.fields(cls):
            meta = f.metadata.get("cli")
            if meta is None:
                continue
            default = f.default_factory() if f.default is dataclasses.MISSING else f.default
            kind = hints[f.name]
            if meta["choices"]:
                kind = Enum(
                    "".join(w.title() for w in f.name.split("_")),
                    {(c if c.isidentifier() else f"v{c}"): c for c in meta["choices"]},
                    type=str,
                )
                default = kind(default)
            elif isinstance(default, list):
                kind, default = kind | None, None
            shown = default is not None
            opt = typer.Option(
                meta["flag"] or "--" + f.name.replace("_", "-"),
                help=meta["help"],
                min=meta["min"],
                max=meta["max"],
                metavar=meta["metavar"],
                rich_help_panel=meta["panel"],
                show_default=shown,
            )
            ann = Annotated[kind, opt]
            params.append(
                inspect.Parameter(
                    f.name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=ann
                )
            )
            fn.__annotations__[f.name] = ann
        fn.__annotations__.pop("config", None)
        fn.__signature__ = sig.replace(parameters=params)
        return fn

    return deco


def _field_value(value: object) -> object:
    """An option's value as the config field holds it (an Enum choice as its string)."""
    return value.value if isinstance(value, Enum) else value


class Window(str, Enum):
    """How a phase tempo becomes chunk indices (``retime --window``)."""

    start = "start"
    integrated = "integrated"


class Share(str, Enum):
    """Whose tempo a phase gets (``tempo --share``)."""

    episode = "episode"
    phase = "phase"


@app.command(cls=_Command)
def tempo(
    ctx: typer.Context,
    robot: RobotFile,
    human: Annotated[
        Path,
        typer.Argument(
            help="Human phase table, CSV with header demo,phase,start,end.", show_default=False
        ),
    ],
    output: Annotated[
        Path,
        typer.Option(
            "-o",
            "--output",
            help="Tempo table to write (CSV); its provenance goes to OUTPUT.json.",
            show_default=False,
        ),
    ],
    agg: Annotated[
        Agg, typer.Option(help="Aggregate of the pairwise ratios l_R/l_H over references (Eq. 6).")
    ] = Agg.mean,
    scope: Annotated[
        Scope,
        typer.Option(
            help="phase: one tempo per episode and phase; global: T_e / mean T_m for every phase (ablation)."
        ),
    ] = Scope.phase,
    refs: Annotated[
        int | None,
        typer.Option(
            min=1,
            help="Use M human references drawn at random with --seed.  \\[default: all]",
            show_default=False,
        ),
    ] = None,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the reference draw.")] = 0,
    share: Annotated[
        Share,
        typer.Option(
            help="episode: each episode its own tempo per phase (paper); phase: every episode "
            "the mean over episodes of that phase's tempo."
        ),
    ] = Share.episode,
    time_base: Annotated[
        TimeBase,
        typer.Option(
            help="steps: compare recorded steps (paper); seconds: scale ratios by human-fps / robot fps."
        ),
    ] = TimeBase.steps,
    human_fps: Annotated[
        float,
        typer.Option(
            help="Human recording rate in Hz, > 0 (for --time-base seconds).  \\[default: the "
            "rate segment-human recorded beside HUMAN (HUMAN.json), else 20]",
            show_default=False,
        ),
    ] = 20.0,
    robot_phases: RobotPhases = None,
    plot: Annotated[
        Path | None,
        typer.Option(
            help="Also draw the tempo profile of a few episodes (PNG).", show_default=False
        ),
    ] = None,
    plot_episodes: Annotated[
        int | None,
        typer.Option(
            min=1, help="Episodes in the --plot figure.  \\[default: 4]", show_default=False
        ),
    ] = None,
    force: Force = False,
) -> None:
    """Estimate phase-wise target tempo factors from human demonstrations.

    For robot episode e, phase p and human reference m: r = l_R(e,p) / l_H(m,p);
    tempo = max(1, mean over m of r) (Eqs. 4-6 of the paper). Writes one row per
    episode and phase and prints the tempo per phase over episodes.

    Example: egospeedup tempo data/example/robot.h5 data/example/human.csv -o tempo.csv
    """
    _refuse_existing(
        force,
        output,
        output.with_name(output.name + ".json"),
        plot,
        inputs=[robot, human, robot_phases],
    )
    from egospeedup.atomic import check_output_path
    from egospeedup.display import format_table
    from egospeedup.tempotable import (
        SUMMARY_HEADER,
        TempoConfig,
        estimate_tempo,
        summary_rows,
        write_tempo_table,
    )

    if plot_episodes is not None and plot is None:
        raise UsageError("--plot-episodes applies only with --plot")
    if time_base == TimeBase.steps and _given(ctx, "human_fps"):
        raise UsageError(
            "--human-fps applies only with --time-base seconds: the default compares recorded "
            "steps, whatever the rates; add --time-base seconds to compare wall-clock time"
        )
    inputs = [robot, human, robot_phases]
    check_output_path(output, inputs)
    check_output_path(output.with_name(output.name + ".json"), inputs)
    if plot is not None:
        from egospeedup.plots import figure_format

        figure_format(plot)
        check_output_path(plot, [*inputs, output])
    if time_base == TimeBase.seconds:
        from egospeedup.phases import recorded_fps

        rec = recorded_fps(human)
        if rec is not None and not _given(ctx, "human_fps"):
            human_fps = rec[0]
            typer.echo(f"human rate {human_fps:g} Hz, as segment-human recorded it in {rec[1]}")
        elif rec is not None and rec[0] != human_fps:
            typer.echo(
                f"warning: --human-fps {human_fps:g} overrides the {rec[0]:g} Hz that "
                f"segment-human recorded in {rec[1]}",
                err=True,
            )
        elif rec is None and not _given(ctx, "human_fps"):
            typer.echo(
                f"warning: assuming the human recording at {human_fps:g} Hz ({human} records no "
                "rate); pass --human-fps",
                err=True,
            )
    config = TempoConfig(
        agg.value, scope.value, refs, seed, time_base.value, human_fps, share=share.value
    )
    result = estimate_tempo(robot, human, config, robot_phases)
    write_tempo_table(output, result)
    title = (
        f"tempo over {len(result.episodes)} robot episodes, {len(result.refs)} human references "
        f"({config.scope}, {config.agg}, {config.time_base}"
        + (", shared by every episode)" if config.share == "phase" else ")")
    )
    typer.echo(format_table(SUMMARY_HEADER, summary_rows(result), title))
    typer.echo(f"wrote {output} (+ {output.name}.json)")
    if plot is not None:
        from egospeedup.plots import plot_tempo_profile

        plot_tempo_profile(plot, result, plot_episodes or 4)
        typer.echo(f"wrote {plot}")


@app.command(cls=_Command)
def retime(
    robot: RobotFile,
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Retimed HDF5 file to write.", show_default=False)
    ],
    tempo: Annotated[
        Path | None,
        typer.Option(
            "--tempo",
            help="Tempo table from `egospeedup tempo` (EgoSpeedUp, per phase).",
            show_default=False,
        ),
    ] = None,
    factor: Annotated[
        float | None,
        typer.Option(
            "--factor",
            min=1.0,
            help="One tempo F for every step (the Global Fx baseline).",
            show_default=False,
        ),
    ] = None,
    labels: Annotated[
        Path | None,
        typer.Option(
            "--labels",
            help="Precise/casual labels from `egospeedup entropy` (the DemoSpeedup baseline).",
            show_default=False,
        ),
    ] = None,
    horizon: Annotated[
        int, typer.Option("--horizon", "-H", min=1, help="Actions per chunk, H.")
    ] = 16,
    precise_factor: Annotated[
        int, typer.Option(min=1, help="DemoSpeedup's step through precise steps (--labels).")
    ] = 2,
    casual_factor: Annotated[
        int, typer.Option(min=1, help="DemoSpeedup's step through casual runs (--labels).")
    ] = 4,
    link: Annotated[
        bool,
        typer.Option(
            "--link",
            help="Write a small file whose observations are HDF5 external links to ROBOT "
            "(for large image datasets; ROBOT must stay where it is) instead of a copy.",
            metavar="",
        ),
    ] = False,
    window: Annotated[
        Window,
        typer.Option(
            help="With --tempo: start = the whole chunk at the tempo of its start step (Eq. 2 "
            "with Eq. 7, paper); integrated = each entry at the tempo of the step it falls in."
        ),
    ] = Window.start,
    ramp: Annotated[
        float,
        typer.Option(
            min=0.0,
            help="With --tempo: ramp the tempo linearly over W steps around each phase "
            "boundary instead of jumping (0: Eq. 7's jump, paper).",
        ),
    ] = 0.0,
    resample: Annotated[
        bool,
        typer.Option(
            "--resample",
            help="With --tempo or --factor: write an ordinary robomimic-layout file resampled "
            "at the tempo (actions, obs, next_obs, dones, rewards at s + v(s)) for one-step "
            "trainers, instead of adding action_chunks.",
            metavar="",
        ),
    ] = False,
    robot_phases: RobotPhases = None,
    force: Force = False,
) -> None:
    """Build retimed action chunks for behaviour cloning.

    For each episode and step t with tempo v (that of the phase containing t), chunk
    j = a(t + (j+1)v - 1) for j = 0..H-1, linearly interpolated and clamped to the last
    action (Eq. 2); with --labels, DemoSpeedup's walk over integer steps instead. Copies
    the input exactly and adds per episode action_chunks (T, H, A), tempo (T,) and
    chunk_pad (T, H).

    Example: egospeedup retime data/example/robot.h5 --tempo tempo.csv -o retimed.h5
    """
    _refuse_existing(force, output, inputs=[robot, tempo, labels, robot_phases])
    from egospeedup.retime import retime_file

    if resample:
        from egospeedup.resample import resample_file

        if labels is not None or link or window != Window.start or horizon != 16:
            raise UsageError(
                "--resample takes --tempo or --factor (and --ramp); --labels, --link, --window "
                "and --horizon shape action chunks, which a resampled file does not have"
            )
        r = resample_file(
            robot, output, tempo_path=tempo, factor=factor, robot_phases_path=robot_phases,
            ramp=ramp, progress=True,
        )  # fmt: skip
        typer.echo(
            f"wrote {output}: {r['episodes']} episodes resampled, {r['steps_in']} recorded steps "
            f"-> {r['instants']} (mean step {r['mean_step']:.2f})"
        )
        return
    if labels is None and (precise_factor != 2 or casual_factor != 4):
        raise UsageError("--precise-factor and --casual-factor apply only with --labels")
    s = retime_file(
        robot,
        output,
        tempo_path=tempo,
        factor=factor,
        labels_path=labels,
        horizon=horizon,
        robot_phases_path=robot_phases,
        precise_factor=precise_factor,
        casual_factor=casual_factor,
        link=link,
        window=window.value,
        ramp=ramp,
        progress=True,
    )
    typer.echo(
        f"wrote {s.path}: {s.episodes} episodes, {s.steps} steps, method {s.method}, "
        f"H={s.horizon}, mean tempo {s.mean_tempo:.2f}, "
        f"{100 * s.padded_fraction:.1f}% of chunk entries padded past the episode end"
    )
    if s.warning:
        typer.echo(s.warning, err=True)


@app.command(cls=_Command)
def entropy(
    proxy: Annotated[
        Path,
        typer.Argument(
            help="Proxy run: Nominal trained with twice the final chunk (train --horizon 32).",
            show_default=False,
        ),
    ],
    robot: RobotFile,
    output: Annotated[
        Path,
        typer.Option("-o", "--output", help="Labels CSV to write.", show_default=False),
    ],
    samples: Annotated[
        int, typer.Option(min=1, help="Chunks sampled per step (original: 10).")
    ] = 10,
    seed: Annotated[int, typer.Option(min=0, help="Seed of the sampling noise.")] = 0,
    rule: Annotated[
        str,
        typer.Option(
            help="A cluster is precise if any member (the original code) or the mean of its "
            "z-scored entropy is below 0: any or mean."
        ),
    ] = "any",
    plot: Annotated[
        Path | None,
        typer.Option(
            help="Also draw the entropy and labels of a few episodes.", show_default=False
        ),
    ] = None,
    force: Force = False,
) -> None:
    """Label every step precise or casual from a proxy policy's action entropy (DemoSpeedup).

    Feeds each demonstration's recorded observations to the proxy, samples chunks at
    every step, pools the samples that cover each step, estimates their entropy with a
    Gaussian KDE and clusters (time, entropy) per episode with HDBSCAN. Writes
    demo,step,entropy,label for `retime --labels`.

    Example: egospeedup entropy runs/proxy data/block/robot.h5 -o labels.csv
    """
    _refuse_existing(force, output, plot, inputs=[robot])
    from egospeedup.demospeedup import entropy_file

    if plot is not None:
        from egospeedup.plots import figure_format

        figure_format(plot)
    s = entropy_file(
        proxy, robot, output, samples=samples, seed=seed, rule=rule, plot_path=plot, progress=True
    )
    typer.echo(
        f"wrote {s.path}: {s.episodes} episodes, {s.steps} steps, "
        f"{100 * s.precise_fraction:.0f}% precise" + (f"; figure {s.plot}" if s.plot else "")
    )


class TaskName(str, Enum):
    """The simulated tasks."""

    block = "block"
    rope = "rope"


class ExecHistory(str, Enum):
    """``eval --exec-history`` (:data:`egospeedup.exec_tempo.HISTORIES`)."""

    recorded = "recorded"
    interpolated = "interpolated"
    substep = "substep"


@app.command(cls=_Command)
def segment(
    robot: RobotFile,
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Phase table to write (CSV).", show_default=False)
    ],
    object_key: Annotated[
        str | None,
        typer.Option(
            help="Observation with the object state.  \\[default: the first obs/*_poses or obs/*_keypoints]",
            show_default=False,
        ),
    ] = None,
    threshold: Annotated[
        float, typer.Option(help="Gripper command above which the gripper counts as closed.")
    ] = 0.5,
    tolerance: Annotated[
        float, typer.Option(help="Object displacement (m) that marks the onset of manipulation.")
    ] = 0.01,
    gripper: Annotated[
        str | None,
        typer.Option(
            "--gripper",
            "--gripper-index",
            help="Gripper channel of the actions: an index or a recorded feature name such as "
            "gripper.pos.  \\[default: the last]",
            show_default=False,
        ),
    ] = None,
    onset: Annotated[
        str,
        typer.Option(
            help="Onset of manipulation from: object (motion of an object observation), "
            "gripper (the gripper state settling), motion (the arm state moving), or auto "
            "(the first the file has)."
        ),
    ] = "auto",
    phase_names: Annotated[
        str | None,
        typer.Option(
            help="The four phase names, comma-separated, for the table (the names the human "
            "table will use).  \\[default: the file's phase_names, else "
            "approach,grasp,manipulate,release]",
            show_default=False,
        ),
    ] = None,
    force: Force = False,
) -> None:
    """Segment robot episodes into four phases: approach, grasp, manipulation, release.

    Grasp and release start at the gripper close and open events of the actions (last
    dimension); manipulation starts at the onset of object motion in the observations.
    Writes the phase table CSV that `tempo --robot-phases` reads.

    Example: egospeedup segment data/block/robot.h5 -o phases.csv --phase-names approach,grasp,place,release
    """
    _refuse_existing(force, output, inputs=[robot])
    from egospeedup.segment import degenerate_phases, segment_to_csv

    b, used, names = segment_to_csv(
        robot,
        output,
        None if phase_names is None else tuple(phase_names.split(",")),
        object_key=object_key,
        threshold=threshold,
        tolerance=tolerance,
        gripper=gripper,
        onset=onset,
    )
    typer.echo(used)
    lengths = [list(map(int, (v[1:] - v[:-1]))) for v in b.values()]
    means = [sum(x[p] for x in lengths) / len(lengths) for p in range(len(names))]
    typer.echo(
        f"wrote {output}: {len(b)} episodes; mean phase lengths (steps) "
        + ", ".join(f"{n} {m:.1f}" for n, m in zip(names, means))
    )
    for line in degenerate_phases(b, list(names)):
        typer.echo(f"warning: {line}", err=True)


@app.command("segment-human", cls=_Command)
@_config_options(HumanSegmentConfig)
def segment_human(
    keypoints: Annotated[
        Path,
        typer.Argument(
            help="Hand tracks: demo,frame,thumb_x,thumb_y[,thumb_z],index_x,index_y[,index_z] "
            "[,obj_*][,wrist_*,mcp_*]; one row per frame, empty cells where a track is lost.",
            show_default=False,
        ),
    ],
    output: Annotated[
        Path,
        typer.Option("-o", "--output", help="Phase table to write (CSV).", show_default=False),
    ],
    fps: Annotated[
        float, typer.Option(help="Frame rate of the tracks (Hz), for the lengths in seconds.")
    ] = 20.0,
    phase_names: Annotated[
        str,
        typer.Option(
            help="The four phase names, comma-separated, as the robot file's schema names them."
        ),
    ] = "approach,grasp,manipulate,release",
    skip_failed: Annotated[
        bool,
        typer.Option(
            "--skip-failed",
            help="Leave out demos that cannot be segmented (listed) instead of stopping.",
            metavar="",
        ),
    ] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Replace an existing output.", metavar="")
    ] = False,
    **config: object,
) -> None:
    """Human phase boundaries from hand (and object) tracks, for `tempo`.

    Grasp starts where the pinch (thumb-index distance) starts closing, manipulation where
    the object starts moving (without object columns: the hand), release where the pinch
    starts opening; dropouts are interpolated, glitches removed by a running median.
    Writes the phase table and OUTPUT.json (config, inputs, per-demo notes).
    See docs/human-tracks.md for the mapping from MediaPipe, WiLoR and HaMeR outputs.

    Example: egospeedup segment-human data/rope/human_keypoints.csv -o human.csv --phase-names approach,grasp,straighten,release
    """
    from egospeedup.segment import degenerate_phases
    from egospeedup.segment_human import phase_summary, segment_human_to_csv

    names = tuple(n.strip() for n in phase_names.split(","))
    cfg = HumanSegmentConfig(**{k: _field_value(v) for k, v in config.items()})
    seg = segment_human_to_csv(
        keypoints, output, cfg, names=names, fps=fps, skip_failed=skip_failed, force=force
    )
    n = len(seg.boundaries)
    by_hand = sum(src == "hand" for src in seg.sources.values())
    summary = phase_summary(seg.boundaries, fps)
    typer.echo(
        f"wrote {output} (+ {output.name}.json): {n} demos; phase lengths (s, mean ± sd) "
        + ", ".join(f"{nm} {m:.2f} ± {sd:.2f}" for nm, (m, sd) in zip(names, summary))
    )
    if by_hand:
        typer.echo(
            f"manipulation onset from the hand's motion in {by_hand} of {n} demos "
            "(no object columns)"
        )
    for demo, why in seg.failed.items():
        typer.echo(f"warning: demo {demo!r} left out: {why}", err=True)
    for line in seg.warnings:
        typer.echo(f"warning: {line}", err=True)
    for line in degenerate_phases(seg.boundaries, list(names)):
        typer.echo(f"warning: {line}", err=True)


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
    from egospeedup.policy.config import parse_tempo_range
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
    import time

    return Path("out") / "eval" / f"{task}-{time.strftime('%Y%m%d-%H%M%S')}"


def _given(ctx: typer.Context, name: str) -> bool:
    """Whether option ``name`` was given on the command line (not left at its default)."""
    return getattr(ctx.get_parameter_source(name), "name", "") == "COMMANDLINE"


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
        str | None,
        typer.Option(
            metavar="V|TEMPO.csv",
            help="Execute every policy faster, without training: each predicted chunk "
            "resampled by Eq. 2 at tempo V (a number >= 1), or per phase at the mean tempo "
            "of each phase of a tempo table from `egospeedup tempo` (the phase found online "
            "from the gripper command and object motion, as `segment` finds it).",
            show_default=False,
            rich_help_panel="Execution tempo",
        ),
    ] = None,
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
    """
    _refuse_existing(force, output / "eval.json" if output is not None else None)
    if replay is not None:
        if runs:
            raise UsageError("give either RUN_DIRs or --replay, not both")
        if video:
            raise UsageError("--video renders policy trials; it does not apply to --replay")
        if exec_tempo is not None or label:
            raise UsageError(
                "--exec-tempo and --label apply to policies; --replay replays a file "
                "(its speed: retime --factor)"
            )
        from egospeedup.eval.replay import replay_file, replay_table

        if output is None:
            output = _default_eval_dir(task.value)
        report = replay_file(
            replay, task.value, output, limit=episodes, action_steps=action_steps, progress=True
        )
        typer.echo(replay_table(report, replay.name))
        typer.echo(f"wrote {output}/ (eval.json)")
        return
    if episodes is not None:
        raise UsageError("--episodes applies only with --replay (policies run --trials)")
    if not runs:
        raise UsageError("give one or more RUN_DIRs (or --replay RETIMED.h5)")
    from egospeedup.eval.runner import EvalConfig, evaluate_runs

    config = EvalConfig(
        task.value,
        trials=trials,
        seeds=tuple(seeds or ()),
        workers=workers,
        action_steps=8 if action_steps is None else action_steps,
        flow_steps=flow_steps,
        video=video,
        gripper_hysteresis=gripper_hysteresis,
        allow_incomplete=allow_incomplete,
        exec_tempo=exec_tempo,
        exec_history=exec_history.value,
        exec_entries=exec_entries,
        labels=tuple(label or ()),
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


_STATE = {"interrupt_reported": False}
"""Set by a command that reports its own Ctrl-C (train: what it saved)."""


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default ``sys.argv[1:]``) and return the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    sub = next((a for a in args if not a.startswith("-")), "")
    prog = f"egospeedup {sub}".strip() if sub in _command_names() else "egospeedup"
    _STATE["interrupt_reported"] = False
    try:
        rv = app(args=args, prog_name="egospeedup", standalone_mode=False)
        if rv == 130 and not _STATE["interrupt_reported"]:  # typer turns Ctrl-C into Exit(130)
            _fail(prog, "interrupted; no output was written")
        return rv if isinstance(rv, int) else 0
    except EgoSpeedupError as exc:
        _fail(prog, str(exc))
        return exc.exit_code
    except _OptionError as exc:  # option parsing (click's ClickException)
        if type(exc).__name__ == "NoArgsIsHelpError":
            typer.echo(exc.format_message())
            return 0
        ctx = getattr(exc, "ctx", None)
        path = ctx.command_path if ctx is not None else prog
        _fail(path, f"{_plain(exc.format_message())} (see '{path} --help')")
        return getattr(exc, "exit_code", 2)
    except (KeyboardInterrupt, typer.Abort):
        _fail(prog, "interrupted; no output was written")
        return 130
    except OSError as exc:  # e.g. an unwritable output folder
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        _fail(prog, f"{where}{exc.strerror or exc}")
        return 1


@app.command("import-lerobot", cls=_Command)
def import_lerobot_(
    dataset: Annotated[
        Path,
        typer.Argument(help="A local LeRobot dataset folder (v3.0 or v2.1).", show_default=False),
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Robot HDF5 file to write.", show_default=False)
    ],
    images: Annotated[
        bool,
        typer.Option(
            "--images", help="Also decode the camera features into uint8 obs/<camera>.", metavar=""
        ),
    ] = False,
    force: Force = False,
) -> None:
    """Convert a LeRobot dataset into a robot file (one /data/demo_<episode_index> each).

    actions from action; obs/<name> from each numeric observation.<name>; fps, feature
    names and tasks kept as /data attributes. Cameras are decoded only with --images.

    Example: egospeedup import-lerobot ~/so101_pick -o robot.h5
    """
    _refuse_existing(force, output)
    from egospeedup.lerobot import import_lerobot

    s = import_lerobot(dataset, output, images=images, progress=True)
    if s.skipped_cameras:
        typer.echo(
            f"skipped camera features {', '.join(s.skipped_cameras)} (pass --images to decode them)",
            err=True,
        )
    typer.echo(
        f"wrote {s.path}: {s.episodes} episodes, {s.frames} frames, obs {', '.join(s.obs_keys)}"
    )


@app.command("compare", cls=_Command)
def compare_(
    evaluation: Annotated[
        Path,
        typer.Argument(
            help="An eval.json (or its folder): the trials to check.", show_default=False
        ),
    ],
    references: Annotated[
        list[Path],
        typer.Argument(
            help="The eval.json files (or folders of them, searched for eval.json) to check "
            "against: tracked trials of the same methods and task.",
            show_default=False,
        ),
    ],
) -> None:
    """Check trial for trial whether an evaluation reproduced a tracked one.

    Per method (by label, or the one method of each file), the trials paired by
    (configuration, training seed, sampling seed): how many are identical (success, time,
    control steps) and how many end the same way. Another CPU model than the one that
    recorded the reference moves some trials by float32 rounding. Exits 1 when some
    paired trial ends differently.

    Example: egospeedup compare runs/paper/block/eval/exec_1x_rec runs/paper/block/eval/nominal
    """
    from egospeedup.display import format_table
    from egospeedup.eval.results import compare_trials, load_evaluation

    a = load_evaluation(evaluation)
    found: list[Path] = []
    for r in references:
        found += (
            sorted(r.rglob("eval.json")) if r.is_dir() and not (r / "eval.json").is_file() else [r]
        )
    refs = [load_evaluation(r) for r in found]
    rows, differ = [], 0
    for ref in refs:
        if ref.task != a.task or not (set(a.labels) & set(ref.labels) or len(refs) == 1):
            continue
        for c in compare_trials(a, ref):
            rows.append(
                [
                    c["label"],
                    str(c["paired"]),
                    str(c["identical"]),
                    str(c["same_outcome"]),
                    str(ref.path),
                ]
            )
            differ += c["paired"] - c["same_outcome"]
    if not rows:
        raise UsageError(
            f"no reference among {', '.join(map(str, found)) or 'the paths given'} evaluates "
            f"a method of {evaluation} ({', '.join(a.labels)}) on {a.task}"
        )
    n = sum(int(r[1]) for r in rows)
    same = sum(int(r[2]) for r in rows)
    outcome = sum(int(r[3]) for r in rows)
    typer.echo(
        format_table(
            ["method", "paired", "identical", "same outcome", "reference"],
            rows,
            f"{same} of {n} paired trials identical, {outcome} of {n} with the same outcome",
        )
    )
    if differ:
        raise typer.Exit(1)


@app.command("merge-evals", cls=_Command)
def merge_evals_(
    evaluations: Annotated[
        list[Path],
        typer.Argument(
            help="eval.json files (or their folders) of the same methods and settings, each "
            "on other training seeds; their seeds are pooled in this order.",
            show_default=False,
        ),
    ],
    output: Annotated[
        Path,
        typer.Option(
            "-o", "--output", help="Folder to write the pooled evaluation to.", show_default=False
        ),
    ],
    force: Force = False,
) -> None:
    """Pool evaluations of the same methods on different training seeds into one.

    A trial depends only on the policy, the configuration and the sampling seed, so a
    training seed trained and evaluated later (e.g. a third) pools with the evaluation of
    the first ones into the record one `eval` of all of them writes: the same trials, the
    summaries and paired tests computed again. Writes eval.json (its provenance lists the
    pooled files), table.md, grasp.md and the figures. Refuses files that differ in a
    setting that changes a trial, in their methods, or that hold one policy twice.

    Example: egospeedup merge-evals runs/diag/block/eval/nominal runs/diag/block/eval_seed2/nominal -o out/nominal_seeds012
    """
    from egospeedup.eval.merge import merge_evaluations, write_merged
    from egospeedup.eval.results import eval_json_path

    _refuse_existing(force, output / "eval.json", inputs=[eval_json_path(p) for p in evaluations])
    record, aggs = merge_evaluations(list(evaluations))
    write_merged(record, aggs, output)
    typer.echo(record["table"])
    typer.echo(f"wrote {output}/ (eval.json, table.md, grasp.md, success_time.png, failures.png)")


@app.command("export-lerobot", cls=_Command)
def export_lerobot_(
    retimed: Annotated[
        Path, typer.Argument(help="A retimed file from `egospeedup retime`.", show_default=False)
    ],
    output: Annotated[
        Path,
        typer.Option(
            "-o", "--output", help="LeRobot v3.0 dataset folder to create.", show_default=False
        ),
    ],
    task: Annotated[
        str | None,
        typer.Option(
            help="Task string.  \\[default: the imported one, else 'egospeedup']",
            show_default=False,
        ),
    ] = None,
    state: Annotated[
        str | None,
        typer.Option(
            help="Observations to concatenate, in order, into observation.state (the robot's "
            "state a stock LeRobot policy reads), e.g. joint_pos,gripper.",
            show_default=False,
        ),
    ] = None,
    env_state: Annotated[
        str | None,
        typer.Option(
            help="Observations to concatenate into observation.environment_state (object "
            "state; ACT and Diffusion Policy need it or images), e.g. block_poses.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Write a LeRobot v3.0 dataset resampled in time by the file's retimed tempo.

    Frame k sits at source position s_k (s_0 = 0, s_k+1 = s_k + v(s_k)): observations
    interpolated there, the action a(s_k + v(s_k) - 1). A stock LeRobot policy trained
    on it at the original fps executes the retimed tempo.

    Example: egospeedup export-lerobot retimed.h5 -o ~/block_fast --state joint_pos,gripper --env-state block_poses
    """
    from egospeedup.lerobot import export_lerobot

    def keys(text: str | None) -> tuple[str, ...]:
        return tuple(k.strip() for k in text.split(",") if k.strip()) if text else ()

    s = export_lerobot(
        retimed, output, task=task, state=keys(state), env_state=keys(env_state), progress=True
    )
    typer.echo(
        f"wrote {s.path}: {s.episodes} episodes, {s.frames} frames (from {s.source_frames})"
        + (f", videos {', '.join(s.videos)}" if s.videos else "")
    )


@app.command("methods", cls=_Command)
def methods_(
    label: Annotated[
        str | None,
        typer.Argument(help="One method's label: print its entry in full.", show_default=False),
    ] = None,
    table: Annotated[
        str | None,
        typer.Option(
            help="Only the methods of one table: I, II or beyond.  \\[default: all]",
            show_default=False,
        ),
    ] = None,
) -> None:
    """List the registered methods: label, table, name and how its policy is made.

    The label is the method's folder under OUT/<task>/policies/ and OUT/<task>/eval/ in
    the paper workflow and its row in the tables; the recipe is the `retime` options
    that make its training file and the `train` options it adds.

    Example: egospeedup methods --table II
    """
    from egospeedup.display import format_table
    from egospeedup.methods import REGISTRY, TABLES, get

    if table is not None and table not in TABLES:
        raise UsageError(f"--table {table!r}: expected one of {', '.join(TABLES)}")
    if label is not None:
        m = get(label)
        for key, value in (
            ("label", m.label),
            ("name", m.name),
            ("table", m.table),
            ("what it does", m.summary),
            ("recipe", _recipe(m)),
            ("changes" if m.trains else "executes", m.base or "-"),
        ):
            typer.echo(f"{key:<13} {value}")
        return
    rows = [
        [m.label, m.table, m.name, _recipe(m)]
        for m in REGISTRY.values()
        if table is None or m.table == table
    ]
    typer.echo(format_table(["label", "table", "name", "recipe"], rows, f"{len(rows)} methods"))


def _recipe(m) -> str:
    """How a registered method's policy is made, in the commands' words."""
    if m.execute:
        opts = " ".join(m.execute).replace("{tempo}", f"{m.tempo_table}.csv")
        return f"{m.base}'s policies; eval {opts} (no training)"
    if m.data == "retimed":
        made = " ".join(m.retime).replace("{tempo}", f"{m.tempo_table}.csv")
        data = "retime " + made.replace("{labels}", "labels.csv")
    else:
        data = "robot.h5" if m.data == "robot" else f"{m.data}.h5"
    return data + (f"; train {' '.join(m.train)}" if m.train else "")


@app.command(cls=_Command)
def report(
    evals: Annotated[
        list[Path],
        typer.Argument(
            help="Evaluation folders (or eval.json files) from `egospeedup eval`, one per task.",
            show_default=False,
        ),
    ],
    output: Annotated[
        Path,
        typer.Option(
            "-o", "--output", help="Folder to write the tables and figures to.", show_default=False
        ),
    ],
    nominal: Annotated[
        str, typer.Option(help="Label of the reference method (speedup 1).")
    ] = _registry.REFERENCE,
    ours: Annotated[
        str, typer.Option(help="Label of the method the significance marks test.")
    ] = _registry.OURS,
    tempo_data: Annotated[
        list[str] | None,
        typer.Option(
            "--tempo-data",
            metavar="<spec>",
            help="[TASK:]LABEL=FILE.h5 (a retimed file or an AutoSpeed ratio_tempo.h5) or "
            "[TASK:]LABEL=LO:HI (a SpeedAug range): the tempo figure's source for that method, "
            "in place of the one its runs' config.json names. Repeatable.",
            show_default=False,
        ),
    ] = None,
    against: Annotated[
        str | None,
        typer.Option(
            help="Also write against_LABEL.md: every method against this one over their "
            "paired trials (success difference and p, time, failures, grasp timing).",
            show_default=False,
        ),
    ] = None,
    force: Force = False,
) -> None:
    """Build the paper's tables and figures from finished evaluations, re-running nothing.

    Writes table1.md (Table I: success, mean/median successful time and speedup per task,
    pooled Total), table2.md (Table II: the EgoSpeedUp ablations as differences),
    failures.png (failures by phase per method) and tempo.png (each method's tempo over
    normalised demonstration progress, from the data its runs were trained on, found
    through each run's config.json; --tempo-data names it for runs that are not at hand,
    e.g. trained on another machine).

    Example: egospeedup report runs/paper/*/eval/* -o out/report
    """
    _refuse_existing(force, output / "table1.md")
    from egospeedup.eval.report import write_report

    written = write_report(
        evals,
        output,
        nominal=nominal,
        ours=ours,
        tempo_data=tempo_data or [],
        against=against,
        warn=lambda line: typer.echo(f"warning: {line}", err=True),
    )
    for p in written:
        typer.echo(f"wrote {p}")
    table = (output / "table1.md").read_text(encoding="utf-8")
    typer.echo(table)


def _fail(prog: str, message: str) -> None:
    print(f"{prog}: error: {' '.join(message.split())}", file=sys.stderr)


_VALIDATOR_WORDING = (
    ("Value error, ", ""),
    ("Input should be greater than or equal to ", "expected a number >= "),
    ("Input should be less than or equal to ", "expected a number <= "),
    (
        "Input should be a valid integer, unable to parse string as an integer",
        "expected an integer",
    ),
    ("Input should be a valid number, unable to parse string as a number", "expected a number"),
)
"""typer 0.29 validates options with pydantic and passes its wording through."""


def _plain(message: str) -> str:
    """An option error in the tool's words rather than the validator library's."""
    for theirs, ours in _VALIDATOR_WORDING:
        message = message.replace(theirs, ours)
    return message


def _command_names() -> set[str]:
    return {c.name or c.callback.__name__ for c in app.registered_commands}


def run() -> None:
    """Console-script entry point."""
    raise SystemExit(main())


def _reflow(doc: str) -> str:
    """A docstring as help text: the line breaks inside a paragraph become spaces (rich
    keeps them, so sentences broke mid-line), paragraphs stay apart."""
    return "\n\n".join(" ".join(p.split()) for p in inspect.cleandoc(doc).split("\n\n"))


for _cmd in app.registered_commands:
    if _cmd.help is None and _cmd.callback is not None and _cmd.callback.__doc__:
        _cmd.help = _reflow(_cmd.callback.__doc__)
