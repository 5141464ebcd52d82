"""Robot episodes in HDF5: the file contract, reading and validation, writing.

Layout (robomimic's)::

    /data                       attrs: fps (robot rate in Hz; optional, but needed by
                                whatever compares time: tempo --time-base seconds,
                                export-lerobot), phase_names (optional)
    /data/<demo>                attrs: phase_boundaries (P+1,) int, 0 = b0 < ... < bP = T
    /data/<demo>/actions        (T, A) float
    /data/<demo>/obs/<key>      (T, ...) any number of observation datasets

Episodes are ordered naturally (``demo_2`` before ``demo_10``). Boundaries missing from
the file can come from a phase table (``--robot-phases``), which then must start each
episode at 0 and end it at T.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
from numpy.typing import NDArray

from egospeedup.errors import InputError
from egospeedup.phases import PhaseTable, natural_key

SIM_ENV_TYPE = "egospeedup-mujoco"
"""``env_args`` ``type`` of the files this tool's own simulation writes (its UR5e)."""
#: Datasets that ``retime`` adds to each episode.
RETIME_KEYS: tuple[str, ...] = ("action_chunks", "tempo", "chunk_pad")


@dataclass(frozen=True)
class EpisodeInfo:
    """One episode's shape and phases (actions are read on demand).

    Attributes:
        name: group name under ``/data``.
        length: T, the number of steps.
        action_dim: A.
        boundaries: (P+1,) int64 phase boundaries, or None when the file has none.
        boundaries_from: ``"file"``, the phase table's path, or ``""`` when absent.
    """

    name: str
    length: int
    action_dim: int
    boundaries: NDArray[np.int64] | None
    boundaries_from: str


def recorded_rate(path: Path, data: h5py.Group) -> float | None:
    """The robot rate ``/data`` records (attribute ``fps``, Hz), or None where it records
    none.

    Raises:
        InputError: an ``fps`` that is not a positive finite number.
    """
    if "fps" not in data.attrs:
        return None
    raw = data.attrs["fps"]
    try:
        fps = float(np.asarray(raw).reshape(()))
    except (TypeError, ValueError):
        fps = float("nan")
    if not np.isfinite(fps) or fps <= 0:
        raise InputError(
            path, "/data", f"attribute fps must be a positive number of Hz, got {raw!r}"
        )
    return fps


@dataclass(frozen=True)
class RobotIndex:
    """What a robot file holds, validated, without the bulk data."""

    path: Path
    episodes: tuple[EpisodeInfo, ...]
    fps: float | None
    """The ``/data`` attribute ``fps`` in Hz; None where the file records no rate (never
    guessed: what needs one asks for it)."""
    phase_names: tuple[str, ...] | None
    schema_source: Path | None = None
    """The file the phase names came from: the robot file's ``phase_names``, or (for a
    file without them) the ``--robot-phases`` table's header; None without names."""
    env_name: str | None = None
    """``/data`` ``env_args``' ``env_name`` (the task the episodes were recorded on), or
    None where the file does not say."""

    @property
    def names(self) -> list[str]:
        return [e.name for e in self.episodes]

    @property
    def num_phases(self) -> int | None:
        b = self.episodes[0].boundaries
        return None if b is None else len(b) - 1


def open_robot_file(path: str | Path) -> h5py.File:
    """Open a robot HDF5 file read-only, checking that it is HDF5 and has ``/data``.

    Raises:
        InputError: missing file, not HDF5, or no ``/data`` group.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(path, "", "is a folder; expected a robot HDF5 file with a /data group")
    if not path.is_file():
        raise InputError(path, "", "no such file; expected a robot HDF5 file with a /data group")
    if not h5py.is_hdf5(path):
        raise InputError(
            path, "", "not an HDF5 file; expected a robot HDF5 file with a /data group"
        )
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise InputError(path, "", f"cannot open as HDF5 ({exc})") from None
    if not isinstance(f.get("data", getlink=False), h5py.Group):
        f.close()
        raise InputError(path, "", "no /data group; expected /data/<demo>/actions per episode")
    try:
        check_links(f, path)
    except InputError:
        f.close()
        raise
    return f


LINKED_GROUPS = ("obs", "next_obs")
"""Groups of an episode whose datasets ``retime --link`` stores as external links."""


def check_links(f: h5py.File, path: Path) -> None:
    """Fail clearly when a file from ``retime --link`` points at a source that has moved.

    Checks the external links of the first episode (``retime --link`` links every
    episode to the same source file).

    Raises:
        InputError: naming the linked source that is missing.
    """
    data = f["data"]
    first = next(iter(episode_names(data)), None)
    if first is None:
        return
    for gname in LINKED_GROUPS:
        grp = data[first].get(gname)
        if not isinstance(grp, h5py.Group):
            continue
        for key in grp:
            link = grp.get(key, getlink=True)
            if isinstance(link, h5py.ExternalLink):
                src = Path(link.filename)
                if not src.is_absolute():
                    src = path.parent / src
                if not src.is_file():
                    raise InputError(
                        path,
                        f"episode {first!r} {gname}/{key}",
                        f"is a link (retime --link) to {link.filename}, which is missing; move "
                        "the source back or retime again",
                    )
                return


def episode_names(data: h5py.Group) -> list[str]:
    """Names of the episode groups under ``/data`` in natural order."""
    return sorted((k for k, v in data.items() if isinstance(v, h5py.Group)), key=natural_key)


def decode_names(raw: object) -> tuple[str, ...]:
    arr = np.atleast_1d(np.asarray(raw))
    return tuple(x.decode() if isinstance(x, bytes) else str(x) for x in arr.tolist())


def validate_boundaries(
    path: Path, where: str, b: NDArray[np.int64], length: int, num_phases: int | None
) -> None:
    """Check ``0 = b0 < b1 < ... < bP = T`` (and P where it is known).

    Raises:
        InputError: naming the file and episode, with the boundaries found.
    """
    shown = np.array2string(b, separator=", ", threshold=12)
    if b.ndim != 1 or b.size < 2:
        raise InputError(
            path, where, f"phase_boundaries must be a 1-D list of P+1 >= 2 indices, got {shown}"
        )
    if b[0] != 0:
        raise InputError(path, where, f"phase_boundaries must start at 0, got {shown}")
    if np.any(np.diff(b) <= 0):
        raise InputError(path, where, f"phase_boundaries must be strictly increasing, got {shown}")
    if b[-1] != length:
        raise InputError(
            path,
            where,
            f"phase_boundaries must end at T = {length} (the number of actions), got {shown}",
        )
    if num_phases is not None and b.size - 1 != num_phases:
        raise InputError(
            path,
            where,
            f"has {b.size - 1} phases but the schema has {num_phases}; expected {num_phases + 1} boundaries",
        )


def env_name_of(attrs) -> str | None:
    """The ``env_name`` of a ``/data`` group's ``env_args`` (robomimic's JSON), or None."""
    import json

    raw = attrs.get("env_args")
    if raw is None:
        return None
    try:
        name = json.loads(raw.decode() if isinstance(raw, bytes) else str(raw)).get("env_name")
    except (ValueError, AttributeError):
        return None
    return str(name) if name else None


def read_robot_index(
    path: str | Path,
    robot_phases: PhaseTable | None = None,
    require_boundaries: bool = True,
) -> RobotIndex:
    """Read and validate a robot file's episodes (shapes and phase boundaries).

    Args:
        path: the robot HDF5 file.
        robot_phases: a phase table supplying boundaries; where given it takes precedence
            over the file's ``phase_boundaries`` for the episodes it names.
        require_boundaries: fail when an episode has no boundaries from either source.

    Raises:
        InputError: any violation of the file contract.
    """
    path = Path(path)
    with open_robot_file(path) as f:
        data = f["data"]
        fps = recorded_rate(path, data)
        phase_names = (
            decode_names(data.attrs["phase_names"]) if "phase_names" in data.attrs else None
        )
        schema_source = path if phase_names is not None else None
        env_name = env_name_of(data.attrs)
        names = episode_names(data)
        if not names:
            raise InputError(
                path, "/data", "holds no episodes; expected groups /data/<demo> with actions"
            )
        if robot_phases is not None:
            unknown = [d for d in robot_phases.demos if d not in data]
            if unknown:
                raise InputError(
                    robot_phases.path,
                    f"line {robot_phases.lines[unknown[0]]}",
                    f"demo {unknown[0]!r} is not an episode of {path} (episodes: {_few(names)})",
                )
            _check_phase_names(robot_phases, phase_names, path)
            if phase_names is None and robot_phases.phase_names is not None:
                schema_source = robot_phases.path
            phase_names = phase_names or robot_phases.phase_names
        num_phases = len(phase_names) if phase_names else None
        episodes = []
        for name in names:
            grp = data[name]
            where = f"episode {name!r}"
            act = grp.get("actions")
            if not isinstance(act, h5py.Dataset):
                raise InputError(path, where, "has no 'actions' dataset; expected actions (T, A)")
            if act.ndim != 2 or act.shape[0] < 1 or act.shape[1] < 1:
                raise InputError(
                    path, where, f"actions must have shape (T, A) with T, A >= 1, got {act.shape}"
                )
            if not (np.issubdtype(act.dtype, np.floating) or np.issubdtype(act.dtype, np.integer)):
                raise InputError(path, where, f"actions must be numeric, got dtype {act.dtype}")
            length = int(act.shape[0])
            for group in ("obs", "next_obs"):  # one observation per action, as train needs
                obs = grp.get(group)
                if not isinstance(obs, h5py.Group):
                    continue
                for k, ds in obs.items():
                    if isinstance(ds, h5py.Dataset) and ds.ndim >= 1 and ds.shape[0] != length:
                        raise InputError(
                            path,
                            where,
                            f"{group}/{k} has {ds.shape[0]} steps but actions have {length}; "
                            "expected one observation per action",
                        )
            source, b = "", None
            if robot_phases is not None and name in robot_phases.boundaries:
                b, source = robot_phases.boundaries[name], str(robot_phases.path)
                where_b = f"line {robot_phases.lines[name]} (episode {name!r})"
                bpath = robot_phases.path
            elif "phase_boundaries" in grp.attrs:
                raw = np.asarray(grp.attrs["phase_boundaries"])
                if not np.issubdtype(raw.dtype, np.integer):
                    raise InputError(
                        path, where, f"phase_boundaries must be integers, got dtype {raw.dtype}"
                    )
                b, source, where_b, bpath = raw.astype(np.int64), "file", where, path
            if b is not None:
                validate_boundaries(bpath, where_b, b, length, num_phases)
                num_phases = len(b) - 1
            elif require_boundaries:
                raise InputError(
                    path,
                    where,
                    "has no phase_boundaries attribute; add it or pass --robot-phases PHASES.csv "
                    "(e.g. from `egospeedup segment`)",
                )
            episodes.append(EpisodeInfo(name, length, int(act.shape[1]), b, source))
        dims = {e.action_dim for e in episodes}
        if len(dims) > 1:
            odd = next(e for e in episodes if e.action_dim != episodes[0].action_dim)
            raise InputError(
                path,
                f"episode {odd.name!r}",
                f"has action size {odd.action_dim} but episode {episodes[0].name!r} has "
                f"{episodes[0].action_dim}; all episodes must share A",
            )
    return RobotIndex(
        env_name=env_name,
        path=path,
        episodes=tuple(episodes),
        fps=fps,
        phase_names=phase_names,
        schema_source=schema_source,
    )


def _check_phase_names(
    table: PhaseTable,
    robot_names: tuple[str, ...] | None,
    robot_path: Path,
    source: Path | None = None,
) -> None:
    """``table``'s phase names must be the robot schema's; ``source``: the file the
    schema's names came from (the robot file, or the robot phase table that named them
    for a robot file without ``phase_names``)."""
    if table.phase_names is None or robot_names is None:
        return
    if table.phase_names != robot_names:
        where = (
            f"in {robot_path}"
            if source is None or Path(source) == Path(robot_path)
            else f"named by {source} ({robot_path} has no phase_names)"
        )
        raise InputError(
            table.path,
            "",
            f"phase names {list(table.phase_names)} differ from the robot schema "
            f"{list(robot_names)} {where}; give both tables the same names in the same "
            "order (segment --phase-names, segment-human --phase-names)",
        )


def check_schema(table: PhaseTable, index: RobotIndex) -> None:
    """Check that a (human) phase table follows the robot file's phase schema.

    Raises:
        InputError: a different phase count, or names that differ from ``phase_names``.
    """
    p = index.num_phases
    if p is not None and table.num_phases != p:
        first = table.demos[0]
        raise InputError(
            table.path,
            f"line {table.lines[first]}",
            f"demo {first!r} has {table.num_phases} phases but the robot schema of "
            f"{index.path} has {p}"
            + (f" ({', '.join(index.phase_names)})" if index.phase_names else ""),
        )
    _check_phase_names(table, index.phase_names, index.path, index.schema_source)


def read_actions(f: h5py.File, path: Path, name: str) -> NDArray[np.floating]:
    """Read one episode's actions and check they are finite.

    Raises:
        InputError: NaN or infinite values, naming the episode and the first bad step.
    """
    a = f["data"][name]["actions"][()]
    if np.issubdtype(a.dtype, np.floating):
        bad = ~np.isfinite(a)
        if bad.any():
            t, k = np.argwhere(bad)[0]
            raise InputError(
                path,
                f"episode {name!r}",
                f"actions contain NaN or infinite values (first at step {t}, dim {k}: {a[t, k]}); expected finite numbers",
            )
    return a


def _few(names: Sequence[str], n: int = 5) -> str:
    shown = ", ".join(names[:n])
    return shown + (f", ... ({len(names)} in all)" if len(names) > n else "")
