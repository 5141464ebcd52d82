"""Open-loop replay of a retimed dataset: is a tempo executable at all?

``replay_file`` is the open-loop check of a retimed dataset (``egospeedup eval --replay``):
each episode restarts from its recorded initial simulator state; demonstration time ``s``
advances by the tempo ``v(s)`` at each 10 Hz control step and the arm is sent the
interpolated action ``a(s + v(s) - 1)``, which is what a perfect policy trained on the
retimed chunks would execute. Success and failure come from the task's physics checks.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import h5py
import numpy as np

from egospeedup.atomic import atomic_output
from egospeedup.episodes import open_robot_file, read_actions, read_robot_index
from egospeedup.errors import InputError, UsageError
from egospeedup.eval.report import render
from egospeedup.eval.stats import summarize
from egospeedup.provenance import file_record, run_record, to_json
from egospeedup.retime import interpolate_actions
from egospeedup.sim import constants as C

SETTLE_S = 2.0
"""Seconds simulated after the last action, holding it, before the outcome is read."""


@dataclass
class TrialRecord:
    """One trial's result: ``time`` is simulated seconds to success (None if it failed)."""

    episode: str
    success: bool
    time: float | None
    failure: str | None
    mean_tempo: float
    steps: int


def _check_replay_file(path: Path, task: str) -> list[str]:
    C.check_task(task)
    index = read_robot_index(path, require_boundaries=False)
    if index.episodes[0].action_dim != C.ACTION_DIM:
        raise InputError(
            path,
            f"episode {index.names[0]!r}",
            f"actions have size {index.episodes[0].action_dim}; the UR5e takes {C.ACTION_DIM} "
            "(6 joint targets and a gripper command)",
        )
    with h5py.File(path, "r") as f:
        for name in index.names:
            g = f["data"][name]
            for key in ("action_chunks", "tempo"):
                if key not in g:
                    raise InputError(
                        path,
                        f"episode {name!r}",
                        f"has no {key!r}; --replay needs a retimed file (run `egospeedup retime` first)",
                    )
            if "states" not in g:
                raise InputError(
                    path,
                    f"episode {name!r}",
                    "has no 'states' (T, D) to restart the simulation from",
                )
    return index.names


def replay_episode(
    env, actions: np.ndarray, tempo: np.ndarray, state0: np.ndarray, name: str
) -> TrialRecord:
    """Replay one retimed episode open-loop; see the module docstring."""
    env.set_state(state0)
    monitor = env.task.monitor(env.data)
    T = len(actions)
    s, k, t_success = 0.0, 0, None
    settle_steps = round(SETTLE_S / env.ctrl_dt)
    limit = round(env.task.time_limit / env.ctrl_dt)
    tempos, after_end = [], 0
    while k < limit:
        v = float(tempo[min(int(s), T - 1)])
        idx = s + v - 1.0
        a, _ = interpolate_actions(actions, np.array([idx]))
        env.step(a[0])
        monitor.update()
        tempos.append(v)
        k += 1
        if env.has_nan():
            return TrialRecord(name, False, None, "nan", float(np.mean(tempos)), k)
        if monitor.success():
            if t_success is None:
                t_success = k * env.ctrl_dt
        else:
            t_success = None
        if idx >= T - 1:
            after_end += 1
            if after_end > settle_steps:
                break
        s += v
    success, failure = monitor.outcome()
    return TrialRecord(
        name,
        success,
        round(t_success, 4) if success and t_success else None,
        failure,
        float(np.mean(tempos)),
        k,
    )


def replay_file(
    path: str | Path,
    task: str,
    out_dir: str | Path | None = None,
    *,
    limit: int | None = None,
    progress: bool = False,
) -> dict:
    """Replay every episode (or the first ``limit``) of a retimed file; write ``eval.json``.

    Raises:
        UsageError: unknown task, bad limit.
        InputError: a file without ``action_chunks``/``tempo``/``states``, an action size
            other than the UR5e's, or states that do not fit the task's model.
    """
    from egospeedup.display import progress_bar
    from egospeedup.sim.env import UR5eEnv

    path = Path(path)
    if limit is not None and limit < 1:
        raise UsageError(f"--episodes must be >= 1, got {limit}")
    names = _check_replay_file(path, task)[:limit]
    env = UR5eEnv(task)
    records = []
    with (
        open_robot_file(path) as f,
        progress_bar(len(names), f"replay {task}", "ep", progress) as bar,
    ):
        for name in names:
            g = f["data"][name]
            states = g["states"]
            if states.ndim != 2 or states.shape[1] != env.get_state().shape[0]:
                raise InputError(
                    path,
                    f"episode {name!r}",
                    f"states have shape {states.shape}; the {task} model's state has {env.get_state().shape[0]} "
                    "values per step (was it collected for another task?)",
                )
            rec = replay_episode(env, read_actions(f, path, name), g["tempo"][()], states[0], name)
            records.append(rec)
            bar.update(1)
        retime_prov = f["data"].attrs.get("retime_provenance")
    report = {
        "provenance": run_record(
            "eval --replay",
            {"task": task, "mode": "replay", "settle_s": SETTLE_S, "episodes": len(names)},
            {"replay": file_record(path)},
        ),
        "retimed_with": json.loads(retime_prov).get("config") if retime_prov else None,
        "summary": summarize(records, env.task.failure_kinds),
        "trials": [asdict(r) for r in records],
    }
    if out_dir is not None:
        out = Path(out_dir) / "eval.json"
        with atomic_output(out) as tmp:
            tmp.write_text(to_json(report) + "\n", encoding="utf-8")
    return report


def replay_table(report: dict, name: str, *, markdown: bool = False) -> str:
    """The table of one replay report (``eval --replay``): success, times, failures."""
    s = report["summary"]
    fmt = lambda x: "-" if x is None else f"{x:.2f}"
    row = [
        name,
        f"{s['successes']}/{s['trials']} ({100 * s['success_rate']:.0f}%)",
        fmt(s["mean_time"]),
        fmt(s["median_time"]),
        *[str(v) for v in s["failures"].values()],
    ]
    task = report["provenance"]["config"]["task"]
    return render(
        ["run", "succ.", "mean (s)", "med. (s)", *s["failures"]],
        [row],
        title=f"{task}: open-loop replay",
        markdown=markdown,
    )
