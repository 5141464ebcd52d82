"""`egospeedup tempo`: target tempo factors from files, and the tempo table CSV.

This module is the I/O around :mod:`egospeedup.tempo`: it reads the robot file and the
human phase table, validates them against each other, applies the paper's equations,
and writes/reads the tempo table.

Tempo table (the file contract): header starting ``demo,phase,tempo``, one row per robot
episode and phase, then ``phase_name,start,end,robot_len,human_len_mean,ratio,
ratio_min,ratio_max,n_refs``. ``ratio`` is the aggregated ratio before the clamp at 1.
Beside it, ``<table>.json`` records the configuration and the inputs.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict, dataclass, field
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from egospeedup import tempo as eq
from egospeedup.atomic import atomic_output
from egospeedup.errors import InputError, UsageError
from egospeedup.phases import read_phase_table
from egospeedup.provenance import file_record, run_record, sha256_arrays, to_json

if TYPE_CHECKING:
    from egospeedup.episodes import RobotIndex

TEMPO_COLUMNS: tuple[str, ...] = (
    "demo",
    "phase",
    "tempo",
    "phase_name",
    "start",
    "end",
    "robot_len",
    "human_len_mean",
    "ratio",
    "ratio_min",
    "ratio_max",
    "n_refs",
)


class Agg(str, Enum):
    """How the pairwise ratios over human references are aggregated (Eq. 6)."""

    mean = "mean"
    median = "median"


class Scope(str, Enum):
    """``phase``: one tempo per episode and phase (the paper); ``global``: one per episode."""

    phase = "phase"
    global_ = "global"


class TimeBase(str, Enum):
    """``steps``: ratios of recorded steps (the paper); ``seconds``: of wall-clock time."""

    steps = "steps"
    seconds = "seconds"


@dataclass(frozen=True)
class TempoConfig:
    """Options of the tempo estimate."""

    agg: str = "mean"
    """Aggregate of the pairwise ratios over references: mean (paper) or median."""
    scope: str = "phase"
    """phase (paper) or global (ablation: T_e / mean_m T_m, same tempo for every phase)."""
    refs: int | None = None
    """Number of human references drawn at random (with ``seed``); None uses all."""
    seed: int = 0
    """Seed of the reference draw."""
    time_base: str = "steps"
    """steps (paper) or seconds (ratios scaled by human_fps / robot_fps)."""
    human_fps: float | None = None
    """Human recording rate in Hz: needed with time_base=seconds (never guessed); in step
    mode only compared with the robot's, to warn when they differ."""
    robot_fps: float | None = None
    """Robot recording rate in Hz where the robot file records none (its ``/data``
    ``fps``); a rate the file records takes precedence only when this is None."""
    share: str = "episode"
    """episode (paper: each episode's own v̂) or phase (every episode the mean over
    episodes of v̂ per phase, :func:`egospeedup.tempo.shared_tempo`); the ratio columns
    stay per episode."""


@dataclass
class TempoResult:
    """Target tempo of every robot episode and phase, with what made it.

    Arrays are (E, P) unless stated; E robot episodes in natural order, P phases.
    """

    episodes: list[str]
    phase_names: tuple[str, ...] | None
    boundaries: list[NDArray[np.int64]]  # E arrays of (P+1,)
    robot_lengths: NDArray[np.int64]
    tempo: NDArray[np.float64]
    ratio: NDArray[np.float64]
    ratio_min: NDArray[np.float64]
    ratio_max: NDArray[np.float64]
    human_len_mean: NDArray[np.float64]  # (P,) over the references used
    refs: list[str]
    config: TempoConfig
    provenance: dict = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    """What the caller should hear (e.g. step mode over rates that differ)."""

    @property
    def num_phases(self) -> int:
        return self.tempo.shape[1]

    def phase_label(self, p: int) -> str:
        return self.phase_names[p] if self.phase_names else f"P{p}"


def estimate_tempo(
    robot_path: str | Path,
    human_path: str | Path,
    config: TempoConfig = TempoConfig(),
    robot_phases_path: str | Path | None = None,
) -> TempoResult:
    """Compute target tempo factors from a robot file and a human phase table.

    Raises:
        InputError: invalid files or a phase schema that differs between them.
        UsageError: more references requested than the human table holds.
    """
    for opt, rate in (("--human-fps", config.human_fps), ("--robot-fps", config.robot_fps)):
        if rate is not None and not (math.isfinite(rate) and rate > 0):
            raise UsageError(f"{opt} must be a positive number of Hz, got {rate}")
    if config.agg not in eq.AGGREGATES:
        raise UsageError(
            f"unknown aggregate {config.agg!r}; expected one of {', '.join(eq.AGGREGATES)}"
        )
    from egospeedup.episodes import check_schema, read_robot_index

    robot_phases = read_phase_table(robot_phases_path) if robot_phases_path else None
    index = read_robot_index(robot_path, robot_phases, require_boundaries=True)
    human = read_phase_table(human_path)
    check_schema(human, index)

    refs = human.demos
    if config.refs is not None:
        if config.refs > len(refs):
            raise UsageError(
                f"--refs {config.refs} but {human.path} has only {len(refs)} demonstrations"
            )
        rng = np.random.default_rng(config.seed)
        pick = np.sort(rng.choice(len(refs), size=config.refs, replace=False))
        refs = [refs[i] for i in pick]

    robot_fps, human_fps = _rates(config, index)
    warnings = []
    if config.time_base == TimeBase.seconds.value:
        scale = human_fps / robot_fps
    else:
        scale = 1.0
        if robot_fps is not None and human_fps is not None and robot_fps != human_fps:
            warnings.append(
                f"warning: the robot records at {robot_fps:g} Hz and the human at "
                f"{human_fps:g} Hz, but --time-base steps compares recorded steps; add "
                "--time-base seconds to compare wall-clock time"
            )
    bounds = [e.boundaries for e in index.episodes]
    lr = eq.phase_lengths(np.stack(bounds))  # (E, P)
    lh = human.lengths(refs)  # (M, P)
    ratios = eq.pairwise_ratios(lr, lh, scale)  # (E, M, P)
    if config.scope == Scope.phase.value:
        v, r_bar = eq.target_tempo(lr, lh, config.agg, scale)  # type: ignore[arg-type]
        rmin, rmax = ratios.min(axis=1), ratios.max(axis=1)
    elif config.scope == Scope.global_.value:
        tr, th = lr.sum(axis=1), lh.sum(axis=1)
        v1, r1 = eq.global_tempo(tr, th, scale)
        per_ref = scale * tr[:, None] / th[None, :]
        shape = lr.shape
        v = np.broadcast_to(v1[:, None], shape).copy()
        r_bar = np.broadcast_to(r1[:, None], shape).copy()
        rmin = np.broadcast_to(per_ref.min(axis=1)[:, None], shape).copy()
        rmax = np.broadcast_to(per_ref.max(axis=1)[:, None], shape).copy()
    else:
        raise UsageError(f"unknown scope {config.scope!r}; expected phase or global")
    if config.share == "phase":
        v = eq.shared_tempo(v)
    elif config.share != "episode":
        raise UsageError(f"unknown share {config.share!r}; expected one of {', '.join(eq.SHARES)}")

    provenance = run_record(
        "tempo",
        {
            **asdict(config),
            "robot_fps": robot_fps,
            "human_fps": human_fps,
            "time_scale": scale,
            "references": refs,
            "task": index.env_name,
        },
        {
            "robot": file_record(
                index.path,
                sha256_arrays((n, b) for n, b in zip(index.names, bounds)),
                "episode names and phase boundaries",
            ),
            "human": file_record(human.path),
            **({"robot_phases": file_record(robot_phases.path)} if robot_phases else {}),
        },
    )
    return TempoResult(
        episodes=index.names,
        phase_names=index.phase_names or human.phase_names,
        boundaries=bounds,
        robot_lengths=lr,
        tempo=v,
        ratio=r_bar,
        ratio_min=rmin,
        ratio_max=rmax,
        human_len_mean=lh.mean(axis=0),
        refs=refs,
        config=config,
        provenance=provenance,
        warnings=warnings,
    )


def _rates(config: TempoConfig, index: RobotIndex) -> tuple[float | None, float | None]:
    """(robot, human) rates in Hz: the robot's from ``config.robot_fps``, else the file's
    ``/data`` ``fps``; the human's from ``config.human_fps``.

    Raises:
        UsageError: time_base=seconds and a rate is unknown (naming the option that
            supplies it), or ``robot_fps`` given against a file that records another.
    """
    robot = config.robot_fps if config.robot_fps is not None else index.fps
    if config.robot_fps is not None and index.fps is not None and index.fps != config.robot_fps:
        raise UsageError(
            f"--robot-fps {config.robot_fps:g} but {index.path} records fps {index.fps:g} "
            "(/data attribute); leave --robot-fps out"
        )
    if config.time_base == TimeBase.seconds.value:
        if robot is None:
            raise UsageError(
                f"--time-base seconds needs the robot rate: {index.path} records no fps "
                "(/data attribute); pass --robot-fps"
            )
        if config.human_fps is None:
            raise UsageError(
                "--time-base seconds needs the human rate: the phase table records none "
                "(no segment-human sidecar); pass --human-fps"
            )
    return robot, config.human_fps


def write_tempo_table(path: str | Path, result: TempoResult) -> Path:
    """Write the tempo table CSV and its ``.json`` provenance sidecar, atomically."""
    path = Path(path)
    sidecar = path.with_name(path.name + ".json")
    with atomic_output(path) as tmp, atomic_output(sidecar) as tmp_meta:
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh, lineterminator="\n")
            w.writerow(TEMPO_COLUMNS)
            for e, name in enumerate(result.episodes):
                b = result.boundaries[e]
                for p in range(result.num_phases):
                    w.writerow(
                        [
                            name,
                            p,
                            f"{result.tempo[e, p]:.6f}",
                            result.phase_label(p),
                            int(b[p]),
                            int(b[p + 1]),
                            int(result.robot_lengths[e, p]),
                            f"{result.human_len_mean[p]:.3f}",
                            f"{result.ratio[e, p]:.6f}",
                            f"{result.ratio_min[e, p]:.6f}",
                            f"{result.ratio_max[e, p]:.6f}",
                            len(result.refs),
                        ]
                    )
        tmp_meta.write_text(to_json(result.provenance) + "\n", encoding="utf-8")
    return path


def tempo_header(path: Path, fieldnames) -> list[str]:
    """A tempo table's header, stripped; it must have ``demo``, ``phase`` and ``tempo``.

    Raises:
        InputError: a missing column, naming a phase table (``start``/``end``, no
            ``tempo``) as such and the command that makes a tempo table from it.
    """
    header = [h.strip() for h in (fieldnames or [])]
    missing = [c for c in ("demo", "phase", "tempo") if c not in header]
    if missing:
        hint = (
            "; this is a phase table (demo,phase,start,end): make a tempo table "
            "from it with `egospeedup tempo ROBOT.h5 HUMAN.csv -o TEMPO.csv`"
            if {"start", "end"} <= set(header) and "tempo" not in header
            else ""
        )
        raise InputError(
            path,
            "line 1",
            f"missing column(s) {', '.join(missing)}; expected a header starting "
            f"demo,phase,tempo, got {','.join(header) or '(empty)'}{hint}",
        )
    return header


def tempo_rows(path: Path):
    """The rows of a tempo table CSV: ``("line N", {column: stripped text})`` for every
    row that is not blank in ``demo``, ``phase`` and ``tempo`` (header checked by
    :func:`tempo_header`).

    Raises:
        InputError: not UTF-8 text, a malformed CSV, or a missing column.
    """
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            reader.fieldnames = tempo_header(path, reader.fieldnames)
            for row in reader:
                cells = {k: (v or "").strip() for k, v in row.items() if isinstance(k, str)}
                for c in ("demo", "phase", "tempo"):
                    cells.setdefault(c, "")
                if cells["demo"] or cells["phase"] or cells["tempo"]:
                    yield f"line {reader.line_num}", cells
    except UnicodeDecodeError as exc:
        raise InputError(path, "", f"not a UTF-8 text CSV ({exc.reason})") from None
    except csv.Error as exc:
        raise InputError(path, "", f"malformed CSV: {exc}") from None


def read_tempo_table(path: str | Path, index: RobotIndex) -> dict[str, NDArray[np.float64]]:
    """Read a tempo table and check it covers every episode and phase of ``index``.

    ``phase`` may be an index or, where the robot file has ``phase_names``, a name; a
    ``phase_name`` column, where the file has names, must name the same phase.

    Returns:
        episode name -> (P,) float64 tempo.

    Raises:
        InputError: missing file or column, a tempo below 1 or not a number, an unknown or
            repeated (demo, phase), or an episode or phase with no tempo.
    """
    path = Path(path)
    if not path.is_file():
        what = "is a folder" if path.is_dir() else "no such file"
        raise InputError(path, "", f"{what}; expected a tempo table CSV (demo,phase,tempo,...)")
    num_phases = index.num_phases
    if num_phases is None:
        raise InputError(index.path, "", "episodes have no phase boundaries; needed with --tempo")
    names = set(index.names)
    name_to_p = {n: i for i, n in enumerate(index.phase_names or ())}
    table: dict[str, dict[int, float]] = {}
    for line, row in tempo_rows(path):
        demo, ptxt, ttxt = row["demo"], row["phase"], row["tempo"]
        if demo not in names:
            raise InputError(
                path,
                line,
                f"demo {demo!r} is not an episode of {index.path}",
            )
        if ptxt.lstrip("+-").isdigit():
            p = int(ptxt)
        elif ptxt in name_to_p:
            p = name_to_p[ptxt]
        else:
            valid = f"0..{num_phases - 1}" + (f" or one of {list(name_to_p)}" if name_to_p else "")
            raise InputError(path, line, f"phase {ptxt!r} is not valid; expected {valid}")
        if not 0 <= p < num_phases:
            raise InputError(path, line, f"phase {p} out of range; expected 0..{num_phases - 1}")
        named = (row.get("phase_name") or "").strip()
        if named and index.phase_names and named != index.phase_names[p]:
            raise InputError(
                path,
                line,
                f"phase {p} is named {named!r}; phase {p} of {index.path} is "
                f"{index.phase_names[p]!r} (its phases: {', '.join(index.phase_names)})",
            )
        try:
            v = float(ttxt)
        except ValueError:
            raise InputError(
                path, line, f"tempo {ttxt!r} is not a number; expected a number >= 1"
            ) from None
        if not math.isfinite(v) or v < 1.0:
            raise InputError(path, line, f"tempo {ttxt} is invalid; expected a finite number >= 1")
        phases = table.setdefault(demo, {})
        if p in phases:
            raise InputError(path, line, f"demo {demo!r} phase {p} appears twice")
        phases[p] = v
    if not table:
        raise InputError(path, "", "empty table; expected one row per robot episode and phase")
    out: dict[str, NDArray[np.float64]] = {}
    for name in index.names:
        phases = table.get(name)
        if phases is None:
            raise InputError(path, "", f"has no tempo for episode {name!r} of {index.path}")
        absent = [p for p in range(num_phases) if p not in phases]
        if absent:
            raise InputError(path, "", f"has no tempo for episode {name!r} phase(s) {absent}")
        out[name] = np.array([phases[p] for p in range(num_phases)], dtype=np.float64)
    return out


def summary_rows(result: TempoResult) -> list[list[str]]:
    """Per phase: mean, min and max tempo over episodes, mean lengths (for printing)."""
    rows = []
    for p in range(result.num_phases):
        col = result.tempo[:, p]
        rows.append(
            [
                f"{p}",
                result.phase_label(p),
                f"{col.mean():.2f}",
                f"{col.min():.2f}",
                f"{col.max():.2f}",
                f"{result.robot_lengths[:, p].mean():.1f}",
                f"{result.human_len_mean[p]:.1f}",
            ]
        )
    return rows


SUMMARY_HEADER = ["phase", "name", "tempo mean", "min", "max", "robot len", "human len"]


def load_sidecar(path: str | Path) -> dict | None:
    """The provenance sidecar of a tempo table, if present."""
    side = Path(str(path) + ".json")
    if side.is_file():
        try:
            return json.loads(side.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None
    return None
