"""LeRobot datasets in and out: ``import-lerobot``, ``export-lerobot``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from egospeedup.cli.app import (
    Force,
    _Command,
    _refuse_existing,
    app,
)
from egospeedup.lerobot import export_lerobot, import_lerobot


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

    s = import_lerobot(dataset, output, images=images, progress=True)
    if s.skipped_cameras:
        typer.echo(
            f"skipped camera features {', '.join(s.skipped_cameras)} (pass --images to decode them)",
            err=True,
        )
    typer.echo(
        f"wrote {s.path}: {s.episodes} episodes, {s.frames} frames, obs {', '.join(s.obs_keys)}"
    )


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
    robot_type: Annotated[
        str | None,
        typer.Option(
            help="info.json robot_type (e.g. so100_follower).  \\[default: the one an "
            "imported file recorded; ur5e for this tool's simulation; else none]",
            show_default=False,
        ),
    ] = None,
    fps: Annotated[
        float | None,
        typer.Option(
            help="Recording rate in Hz for a file that records none (its /data fps).",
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

    def keys(text: str | None) -> tuple[str, ...]:
        return tuple(k.strip() for k in text.split(",") if k.strip()) if text else ()

    s = export_lerobot(
        retimed,
        output,
        task=task,
        state=keys(state),
        env_state=keys(env_state),
        robot_type=robot_type,
        fps=fps,
        progress=True,
    )
    typer.echo(
        f"wrote {s.path}: {s.episodes} episodes, {s.frames} frames (from {s.source_frames})"
        + (f", videos {', '.join(s.videos)}" if s.videos else "")
    )
