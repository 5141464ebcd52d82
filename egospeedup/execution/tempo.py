"""The execution tempo: one number for a whole trial, one per phase, or a callable.

A per-phase tempo comes from a tempo table as ``egospeedup tempo`` writes it: each phase
gets the mean of its rows' tempi over the table's episodes. Its phases are matched to the
schema by name, and a table whose provenance names another task is refused (a table of
Rope's phases is not Block's tempo, even where the names agree).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from egospeedup.errors import InputError, UsageError
from egospeedup.execution.chunk import check_tempo
from egospeedup.execution.history import HISTORIES
from egospeedup.execution.limits import JointLimits
from egospeedup.tempotable import load_sidecar, tempo_rows

DEFAULT_LIMIT_CAP = 6.0
"""The largest tempo a limit-aware tempo plans at without a cap of its own: the fastest
uniform tempo the execution table measures."""

TempoFn = Callable[[int | None], float]
"""A tempo computed by the caller: called at every re-plan with the current phase's index
(None where no phase is known), returns v >= 1."""


@dataclass(frozen=True)
class ExecTempo:
    """The execution tempo of a trial: one ``v`` for all, one per phase, or a callable.

    Attributes:
        tempi: (v,) for a global tempo, or (v_0, ..., v_{P-1}) per phase (empty with
            ``fn``).
        phase_names: the phases' names (per-phase tempo, or a callable that reads the
            phase).
        source: what it came from (a number, the tempo table's path), for records.
        history: one of :data:`egospeedup.execution.history.HISTORIES`.
        entries: executed entries per plan (None: :func:`~egospeedup.execution.chunk.entries_per_plan`).
        fn: the tempo as a callable of the phase (:data:`TempoFn`), instead of ``tempi``.
        limits: plan each chunk as fast as these joint limits allow
            (:func:`egospeedup.execution.limits.limit_walk`); ``tempi`` are then the caps
            (one, or one per phase), and the tempo varies along the chunk.
        unsure: with ``limits``, lower the cap where consecutive plans disagree: the
            cap ``c`` becomes ``1 + (c - 1) exp(-d / unsure)``, ``d`` the largest joint
            difference (rad) between the new chunk and the previous one over the steps
            both predict (:func:`egospeedup.execution.limits.plan_disagreement`).
    """

    tempi: tuple[float, ...] = ()
    phase_names: tuple[str, ...] | None = None
    source: str = ""
    history: str = "recorded"
    entries: int | None = None
    fn: TempoFn | None = None
    limits: JointLimits | None = None
    unsure: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "tempi", tuple(float(v) for v in self.tempi))
        if self.fn is None and not self.tempi:
            raise UsageError("an execution tempo needs at least one value (or a callable)")
        if self.fn is not None and self.tempi:
            raise UsageError("an execution tempo is either values or a callable, not both")
        if self.fn is not None and not callable(self.fn):
            raise UsageError(f"the execution tempo {self.fn!r} is not callable")
        for v in self.tempi:
            check_tempo(v)
        if self.history not in HISTORIES:
            raise UsageError(
                f"--exec-history {self.history!r}; expected one of {', '.join(HISTORIES)}"
            )
        if self.entries is not None and self.entries < 1:
            raise UsageError(f"--exec-entries must be >= 1, got {self.entries}")
        if (
            self.fn is None
            and self.phase_names is not None
            and len(self.phase_names) != len(self.tempi)
        ):
            raise UsageError(
                f"{len(self.tempi)} phase tempi for {len(self.phase_names)} phase names"
            )
        if self.limits is not None and self.fn is not None:
            raise UsageError("a limit-aware tempo takes its caps as numbers, not a callable")
        if self.unsure is not None and (
            self.limits is None or not (math.isfinite(self.unsure) and self.unsure > 0)
        ):
            raise UsageError(
                f"the disagreement scale {self.unsure!r} needs a limit-aware tempo and a "
                "finite number > 0 (rad)"
            )
        if self.limits is not None and self.history == "substep":
            raise UsageError(
                "the substep history needs the tempi before the trial; a limit-aware tempo "
                "varies along the chunk (use the interpolated history)"
            )
        if self.limits is not None and self.entries is not None:
            raise UsageError("a limit-aware tempo chooses its entries; drop --exec-entries")
        if self.fn is not None and self.history == "substep":
            raise UsageError(
                "the substep history needs the tempi before the trial; a callable tempo "
                "takes the interpolated or recorded history"
            )
        if self.phase_names is not None:
            object.__setattr__(self, "phase_names", tuple(str(n) for n in self.phase_names))

    @property
    def per_phase(self) -> bool:
        """Whether the tempo depends on the phase (so a phase must be known)."""
        return self.phase_names is not None

    @property
    def is_identity(self) -> bool:
        """Tempo 1 everywhere and the default entries: the plain execution, bit for bit."""
        return self.fn is None and all(v == 1.0 for v in self.tempi) and self.entries is None

    def tempo(self, phase: int | None) -> float:
        """The tempo of phase ``phase`` (a global tempo ignores it).

        Raises:
            UsageError: a callable that returns something other than a finite number >= 1.
        """
        if self.fn is not None:
            return check_tempo(self.fn(phase), f"the tempo callable returned (phase {phase})")
        if not self.per_phase:
            return self.tempi[0]
        return self.tempi[min(phase or 0, len(self.tempi) - 1)]

    def observe_back(self, ctrl_dt: float) -> tuple[float, ...]:
        """Seconds before an observation at which ``substep`` wants the state: ``ctrl_dt /
        v`` for each tempo it may plan at (empty for the other histories)."""
        if self.history != "substep":
            return ()
        if self.limits is not None:
            raise UsageError(
                "the substep history needs the tempi before the trial; a limit-aware tempo "
                "varies along the chunk (use the interpolated history)"
            )
        return tuple(dict.fromkeys(ctrl_dt / v for v in self.tempi))

    def label(self) -> str:
        """A short name: ``2x``, ``tempo.csv`` (a table's file name), ``callable``,
        ``limit@6``."""
        if self.limits is not None:
            return self.source or "limit"
        if self.fn is not None:
            return getattr(self.fn, "__name__", "callable")
        if not self.per_phase:
            return f"{self.tempi[0]:g}x"
        return Path(self.source).name if self.source else "phase tempo"

    def record(self) -> dict:
        """What decides it (for eval.json)."""
        return {
            "tempo": list(self.tempi) if self.fn is None else None,
            "phase_names": list(self.phase_names) if self.phase_names else None,
            "source": self.source
            or (f"callable {getattr(self.fn, '__qualname__', repr(self.fn))}" if self.fn else ""),
            "history": self.history,
            "entries": self.entries,
            **({"limits": self.limits.record()} if self.limits is not None else {}),
            **({"unsure": self.unsure} if self.unsure is not None else {}),
        }


def parse_exec_tempo(
    spec: str,
    phase_names: Sequence[str],
    history: str = "recorded",
    entries: int | None = None,
    task: str | None = None,
    force_table: bool = False,
    limits: JointLimits | None = None,
    phase_starts: Sequence[str] | None = None,
) -> ExecTempo:
    """``--exec-tempo``: a number >= 1, a tempo table CSV of the schema's phases, or a
    limit-aware tempo.

    ``limit`` plans every chunk as fast as ``limits`` allow, up to
    :data:`DEFAULT_LIMIT_CAP`; ``limit@4`` caps it at 4; ``limit@TEMPO.csv`` caps each
    phase at the table's tempo; ``limit@TEMPO.csv:grasp,release`` caps only the named
    phases at the table's tempo and the others at :data:`DEFAULT_LIMIT_CAP` (``:gripper``:
    the phases whose start event, ``phase_starts``, is a gripper close or open); a suffix
    ``~D`` (``limit~0.05``) lowers the cap where consecutive plans disagree, with scale
    ``D`` rad (:attr:`ExecTempo.unsure`).

    A table (``demo,phase,tempo,...`` as ``egospeedup tempo`` writes it) gives each phase
    the mean of its rows' tempi over the table's episodes (:func:`read_phase_tempi`); its
    phases must be ``phase_names``, by index or by name. Where ``task`` is given and the
    table's provenance names another task (:func:`table_task`), it is refused unless
    ``force_table``.

    Raises:
        UsageError: a number below 1 or not finite, or neither a number nor a file.
        InputError: a table that is malformed, does not cover the phases, or was made for
            another task.
    """
    text = str(spec).strip()
    if text.startswith("limit"):
        return _parse_limit(text, phase_names, history, task, force_table, limits, phase_starts)
    v = _number(text)
    if v is not None:
        if not (math.isfinite(v) and v >= 1.0):
            raise UsageError(
                f"--exec-tempo {text}: expected a finite number >= 1 or a tempo table CSV"
            )
        return ExecTempo((v,), None, text, history, entries)
    path = Path(text)
    if not path.is_file():
        raise UsageError(
            f"--exec-tempo {text!r} is neither a number >= 1 nor a file; expected a number "
            "or a tempo table CSV from `egospeedup tempo`"
        )
    if task is not None and not force_table:
        made_for = table_task(path)
        if made_for is not None and made_for != task:
            raise InputError(
                path,
                "",
                f"is the tempo of task {made_for!r} (its provenance says so), not of "
                f"{task!r}; make the table from {task}'s demonstrations, or pass "
                "--force-table to use it anyway",
            )
    return ExecTempo(
        read_phase_tempi(path, phase_names), tuple(phase_names), str(path), history, entries
    )


def _number(text: str) -> float | None:
    """``text`` as a float, or None where it is not a number (a path, say)."""
    try:
        return float(text)
    except ValueError:
        return None


def _parse_limit(text, phase_names, history, task, force_table, limits, starts) -> ExecTempo:
    if limits is None:
        raise UsageError(f"--exec-tempo {text}: a limit-aware tempo needs the arm's joint limits")
    body, _, unsure_text = text.partition("~")
    unsure = None
    if unsure_text:
        try:
            unsure = float(unsure_text)
        except ValueError:
            unsure = float("nan")
        if not (math.isfinite(unsure) and unsure > 0):
            raise UsageError(
                f"--exec-tempo {text}: the disagreement scale after ~ must be a number > 0 (rad)"
            )
    et = _parse_limit_caps(body, text, phase_names, history, task, force_table, limits, starts)
    return ExecTempo(et.tempi, et.phase_names, text, history, None, None, limits, unsure)


def _parse_limit_caps(
    body, text, phase_names, history, task, force_table, limits, starts
) -> ExecTempo:
    cap_spec = body.partition("@")[2]
    if body not in ("limit",) and not body.startswith("limit@"):
        raise UsageError(f"--exec-tempo {text}: expected limit[@N|@TEMPO.csv[:phases]][~D]")
    if not cap_spec:
        return ExecTempo((DEFAULT_LIMIT_CAP,), None, text, history, None, None, limits)
    cap = _number(cap_spec)
    if cap is not None:
        if not (math.isfinite(cap) and cap >= 1.0):
            raise UsageError(f"--exec-tempo {text}: the cap must be a finite number >= 1")
        return ExecTempo((cap,), None, text, history, None, None, limits)
    table, _, only = cap_spec.partition(":")
    table_tempo = parse_exec_tempo(table, phase_names, history, None, task, force_table)
    if table_tempo.phase_names is None:
        raise UsageError(f"--exec-tempo {text}: expected limit@N or limit@TEMPO.csv[:phases]")
    names = tuple(phase_names)
    if only == "gripper":
        if starts is None or len(starts) != len(names):
            raise UsageError(f"--exec-tempo {text}: :gripper needs the phases' start events")
        only = ",".join(n for n, e in zip(names, starts) if e in ("close", "open"))
    capped = tuple(p.strip() for p in only.split(",") if p.strip()) if only else names
    unknown = [p for p in capped if p not in names]
    if unknown:
        raise UsageError(
            f"--exec-tempo {text}: phase(s) {', '.join(unknown)} are not the task's; "
            f"expected some of {', '.join(names)}"
        )
    caps = tuple(v if n in capped else DEFAULT_LIMIT_CAP for n, v in zip(names, table_tempo.tempi))
    return ExecTempo(caps, names, text, history, None, None, limits)


def table_task(path: str | Path) -> str | None:
    """The task a tempo table was made for: its sidecar's ``config.task``, else the
    ``env_name`` of the robot file its sidecar names (where that file is here); None
    where neither says."""
    side = load_sidecar(path) or {}
    task = (side.get("config") or {}).get("task")
    if task:
        return str(task)
    robot = ((side.get("inputs") or {}).get("robot") or {}).get("path")
    if not robot:
        return None
    robot = Path(robot)
    if not robot.is_absolute():
        for base in (Path.cwd(), Path(path).resolve().parent):
            if (base / robot).is_file():
                robot = base / robot
                break
    if not robot.is_file():
        return None
    try:
        import h5py

        from egospeedup.episodes import env_name_of

        with h5py.File(robot, "r") as f:
            return env_name_of(f["data"].attrs) if "data" in f else None
    except (OSError, KeyError):
        return None


def read_phase_tempi(path: str | Path, phase_names: Sequence[str]) -> tuple[float, ...]:
    """The mean tempo of each phase of a tempo table (``demo,phase,tempo,...``).

    Returns:
        (P,) the mean over the table's rows of each phase, P = ``len(phase_names)``.

    Raises:
        InputError: no such columns, a tempo not a finite number >= 1, a phase that is
            neither an index nor one of ``phase_names``, a row whose ``phase_name`` is not
            the schema's name of its phase, or a phase with no row.
    """
    path = Path(path)
    P = len(phase_names)
    by_name = {n: i for i, n in enumerate(phase_names)}
    sums, counts = [0.0] * P, [0] * P
    for line, row in tempo_rows(path):
        ptxt, ttxt = row["phase"], row["tempo"]
        if ptxt.lstrip("+-").isdigit() and 0 <= int(ptxt) < P:
            p = int(ptxt)
        elif ptxt in by_name:
            p = by_name[ptxt]
        else:
            raise InputError(
                path,
                line,
                f"phase {ptxt!r} is not one of the schema's phases; expected 0..{P - 1} "
                f"or one of {', '.join(phase_names)}",
            )
        name = (row.get("phase_name") or "").strip()
        if name and name != phase_names[p]:
            raise InputError(
                path,
                line,
                f"phase {p} is named {name!r}; the schema's phase {p} is "
                f"{phase_names[p]!r} (phases: {', '.join(phase_names)})",
            )
        try:
            v = float(ttxt)
        except ValueError:
            v = float("nan")
        if not (math.isfinite(v) and v >= 1.0):
            raise InputError(
                path, line, f"tempo {ttxt!r} is invalid; expected a finite number >= 1"
            )
        sums[p] += v
        counts[p] += 1
    absent = [phase_names[p] for p in range(P) if counts[p] == 0]
    if absent:
        raise InputError(path, "", f"has no tempo for phase(s) {', '.join(absent)}")
    return tuple(s / c for s, c in zip(sums, counts))
