"""Phase tables in CSV: the boundaries of each demonstration's phases.

Format (the file contract): header ``demo,phase,start,end`` (further columns allowed and
ignored), one row per demonstration and phase, frame indices, ``end`` exclusive.
``phase`` is an index ``0..P-1`` or a name; with names, the order of first appearance
defines the schema. Each demonstration's phases are contiguous (end of ``p`` = start of
``p+1``) and of positive length; the first need not start at 0.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from egospeedup.atomic import atomic_output
from egospeedup.errors import InputError

PHASE_COLUMNS: tuple[str, ...] = ("demo", "phase", "start", "end")
_INT = re.compile(r"^[+-]?\d+$")


def natural_key(name: str) -> tuple:
    """Sort key that orders ``demo_2`` before ``demo_10``."""
    return tuple(int(tok) if tok.isdigit() else tok for tok in re.split(r"(\d+)", name))


@dataclass(frozen=True)
class PhaseTable:
    """Phase boundaries of a set of demonstrations.

    Attributes:
        path: the CSV it came from.
        boundaries: demo name -> (P+1,) int64 boundaries ``[start_0, end_0, ..., end_{P-1}]``,
            in the order the demonstrations first appear in the file.
        phase_names: the schema's names when the file used names, else None.
        lines: demo name -> CSV line number of its first row (for messages).
    """

    path: Path
    boundaries: Mapping[str, NDArray[np.int64]]
    phase_names: tuple[str, ...] | None
    lines: Mapping[str, int]

    @property
    def demos(self) -> list[str]:
        return list(self.boundaries)

    @property
    def num_phases(self) -> int:
        return len(next(iter(self.boundaries.values()))) - 1

    def lengths(self, demos: Sequence[str] | None = None) -> NDArray[np.int64]:
        """(M, P) phase lengths of ``demos`` (default: all, in file order)."""
        names = self.demos if demos is None else demos
        return np.stack([np.diff(self.boundaries[d]) for d in names])


def _int_field(path: Path, line: int, column: str, text: str) -> int:
    text = text.strip()
    if not _INT.match(text):
        raise InputError(
            path, f"line {line}", f"{column} must be an integer frame index, got {text!r}"
        )
    return int(text)


def read_phase_table(path: str | Path) -> PhaseTable:
    """Read and validate a phase table.

    Raises:
        InputError: missing file or column, empty table, non-integer frame, a phase
            index out of range or repeated, a missing phase, a zero-length, overlapping
            or non-contiguous phase; each naming the file and the CSV line.
    """
    path = Path(path)
    if not path.is_file():
        what = "is a folder" if path.is_dir() else "no such file"
        raise InputError(path, "", f"{what}; expected a CSV phase table (demo,phase,start,end)")
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.DictReader(fh)
            header = [h.strip() for h in (reader.fieldnames or [])]
            missing = [c for c in PHASE_COLUMNS if c not in header]
            if missing:
                raise InputError(
                    path,
                    "line 1",
                    f"missing column(s) {', '.join(missing)}; expected header "
                    f"{','.join(PHASE_COLUMNS)}, got {','.join(header) or '(empty)'}",
                )
            reader.fieldnames = header
            rows = []
            for row in reader:
                line = reader.line_num
                if all((v or "").strip() == "" for v in row.values() if isinstance(v, str)):
                    continue
                demo = (row.get("demo") or "").strip()
                phase = (row.get("phase") or "").strip()
                if not demo or not phase:
                    raise InputError(path, f"line {line}", "empty demo or phase field")
                start = _int_field(path, line, "start", row.get("start") or "")
                end = _int_field(path, line, "end", row.get("end") or "")
                rows.append((line, demo, phase, start, end))
    except UnicodeDecodeError as exc:
        raise InputError(path, "", f"not a UTF-8 text CSV ({exc.reason})") from None
    except csv.Error as exc:
        raise InputError(path, "", f"malformed CSV: {exc}") from None
    if not rows:
        raise InputError(path, "", "empty table; expected one row per demonstration and phase")

    by_index = all(_INT.match(r[2]) for r in rows)
    if by_index:
        phase_ids = [int(r[2]) for r in rows]
        bad = next((r for r, p in zip(rows, phase_ids) if p < 0), None)
        if bad is not None:
            raise InputError(path, f"line {bad[0]}", f"phase index must be >= 0, got {bad[2]}")
        num_phases = max(phase_ids) + 1
        names: tuple[str, ...] | None = None
    else:
        order: dict[str, int] = {}
        for r in rows:
            order.setdefault(r[2], len(order))
        phase_ids = [order[r[2]] for r in rows]
        num_phases = len(order)
        names = tuple(order)

    grouped: dict[str, dict[int, tuple[int, int, int]]] = {}
    lines: dict[str, int] = {}
    for (line, demo, phase, start, end), p in zip(rows, phase_ids):
        phases = grouped.setdefault(demo, {})
        lines.setdefault(demo, line)
        if p in phases:
            raise InputError(
                path,
                f"line {line}",
                f"demo {demo!r} has phase {phase!r} twice (first on line {phases[p][0]})",
            )
        if start < 0:
            raise InputError(path, f"line {line}", f"start must be >= 0, got {start}")
        if end <= start:
            raise InputError(
                path,
                f"line {line}",
                f"demo {demo!r} phase {phase!r} has zero or negative length "
                f"(start {start}, end {end}); expected end > start",
            )
        phases[p] = (line, start, end)

    boundaries: dict[str, NDArray[np.int64]] = {}
    label = (lambda p: repr(names[p])) if names else str
    for demo, phases in grouped.items():
        absent = [label(p) for p in range(num_phases) if p not in phases]
        if absent:
            raise InputError(
                path,
                f"line {lines[demo]}",
                f"demo {demo!r} lacks phase(s) {', '.join(absent)}; every demonstration "
                f"needs all {num_phases} phases",
            )
        b = [phases[0][1]]
        for p in range(num_phases):
            line, start, end = phases[p]
            if start != b[-1]:
                kind = (
                    "overlaps the previous phase"
                    if start < b[-1]
                    else "leaves a gap after the previous phase"
                )
                raise InputError(
                    path,
                    f"line {line}",
                    f"demo {demo!r} phase {label(p)} starts at {start} and {kind}, "
                    f"which ends at {b[-1]}; expected start = {b[-1]}",
                )
            b.append(end)
        boundaries[demo] = np.asarray(b, dtype=np.int64)
    return PhaseTable(path=path, boundaries=boundaries, phase_names=names, lines=lines)


def write_phase_table(
    path: str | Path,
    boundaries: Mapping[str, Sequence[int] | NDArray[np.integer]],
    phase_names: Sequence[str] | None = None,
) -> Path:
    """Write a phase table atomically (``phase`` as names when given, else indices)."""
    path = Path(path)
    with atomic_output(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(PHASE_COLUMNS)
        for demo, b in boundaries.items():
            b = [int(x) for x in b]
            for p in range(len(b) - 1):
                w.writerow([demo, phase_names[p] if phase_names else p, b[p], b[p + 1]])
    return path


def recorded_fps(table: str | Path) -> tuple[float, Path] | None:
    """The frame rate ``segment-human --fps`` recorded beside a phase table (its
    ``<table>.json`` sidecar, ``config.fps``) and the sidecar's path; None where the table
    has no such sidecar (written by hand, or by another tool) or it records no rate."""
    import json

    side = Path(table).with_name(Path(table).name + ".json")
    try:
        rec = json.loads(side.read_text(encoding="utf-8"))
        fps = float(rec["config"]["fps"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return (fps, side) if np.isfinite(fps) and fps > 0 else None
