"""Open-loop replay of a retimed dataset: is a tempo executable at all?

``replay_file`` is the open-loop check of a retimed dataset (``egospeedup eval --replay``):
each episode restarts from its recorded initial simulator state; demonstration time ``s``
advances by the tempo ``v(s)`` at each 10 Hz control step and the arm is sent the
interpolated action ``a(s + v(s) - 1)``, which is what a perfect policy trained on the
retimed chunks would execute. Success and failure come from the task's physics checks.

With ``action_steps = K`` it replays the way a chunked policy executes instead
(:func:`replay_episode_chunked`): at each re-plan, the file's own retimed chunk
``action_chunks[t]`` of the demonstration step ``t`` reached, its first K entries, then
re-plan at the step those entries reached. It so tells a target problem (the chunks
themselves fail) from a learning problem (the chunks succeed, the policy does not).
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
from egospeedup.eval.grasp import GraspTimer
from egospeedup.eval.markdown import render
from egospeedup.eval.stats import summarize
from egospeedup.provenance import file_record, run_record, to_json
from egospeedup.retime import integrated_indices, interpolate_actions, retime_indices
from egospeedup.sim import constants as C
from egospeedup.sim import tasks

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
    grasp: dict | None = None
    peak_joint_speed: float | None = None
    peak_joint_speeds: list | None = None
    peak_tcp_speed: float | None = None
    capped_steps: int | None = None
    """The executed speeds (:class:`egospeedup.sim.env.ExecutedSpeeds`), as in a policy trial."""
    limited_steps: int | None = None
    peak_lag: float | None = None
    stop: dict | None = None
    """A protective stop or instability that ended the replay (as in a policy trial)."""


def _check_replay_file(path: Path, task: str) -> list[str]:
    tasks.check(task)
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


def _timer(env, obs: dict) -> GraspTimer:
    timer = GraspTimer(env.task.name, env.ctrl_dt)
    timer.start(obs)
    return timer


def replay_episode(
    env, actions: np.ndarray, tempo: np.ndarray, state0: np.ndarray, name: str
) -> TrialRecord:
    """Replay one retimed episode open-loop; see the module docstring."""
    timer = _timer(env, env.set_state(state0))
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
        obs = env.step(a[0])
        timer(a[0], obs)
        monitor.update()
        tempos.append(v)
        k += 1
        if env.stop is not None:
            break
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
    return _record(env, monitor, name, t_success, tempos, k, timer)


def _record(env, monitor, name, t_success, tempos, k, timer) -> TrialRecord:
    """The replay's record; a stop (protective stop, instability) is its failure."""
    success, failure = monitor.outcome()
    stop = env.stop
    if stop is not None:
        success, failure = False, stop.kind
    return TrialRecord(
        name,
        success,
        round(t_success, 4) if success and t_success else None,
        failure,
        float(np.mean(tempos)),
        k,
        timer.summary(),
        **env.speeds.record(),
        stop=None if stop is None else stop.record(),
    )


def chunk_sources(tempo: np.ndarray, horizon: int, window: str) -> np.ndarray:
    """(T, H) demonstration indices of a retimed file's chunk entries: Eq. (2)'s
    ``t + (j+1) v[t] - 1`` (``window = "start"``, and DemoSpeedup's walk approximated by
    its mean step, exact at the last entry) or :func:`integrated_indices`."""
    if window == "integrated":
        return integrated_indices(tempo, horizon)
    return retime_indices(tempo, horizon)


def replay_episode_chunked(
    env,
    chunks: np.ndarray,
    tempo: np.ndarray,
    state0: np.ndarray,
    name: str,
    action_steps: int,
    window: str = "start",
) -> TrialRecord:
    """Replay one retimed episode as a chunked policy executes its targets.

    From demonstration step ``t = 0``: execute ``chunks[t, 0..K-1]`` (K = ``action_steps``,
    one per control step), then re-plan at ``t' = round(src[t, K-1] + 1)``, the step the
    last executed entry reached (``src`` from :func:`chunk_sources`). At an integer
    uniform tempo this is :func:`replay_episode` step for step (tested). The episode ends
    :data:`SETTLE_S` after an entry at or past the last action, or at the time limit.

    Args:
        chunks: (T, H, A) the file's ``action_chunks``.
        tempo: (T,) its ``tempo``.
        action_steps: K, 1 <= K <= H.
        window: the file's ``retime_window`` (``start`` or ``integrated``).
    """
    timer = _timer(env, env.set_state(state0))
    monitor = env.task.monitor(env.data)
    T, H = chunks.shape[:2]
    src = chunk_sources(np.asarray(tempo, dtype=np.float64), H, window)
    settle_steps = round(SETTLE_S / env.ctrl_dt)
    limit = round(env.task.time_limit / env.ctrl_dt)
    t, k, t_success, tempos, after_end = 0, 0, None, [], 0
    while k < limit and after_end <= settle_steps:
        for j in range(action_steps):
            obs = env.step(chunks[t, j])
            timer(chunks[t, j], obs)
            monitor.update()
            tempos.append(float(tempo[t]))
            k += 1
            if env.stop is not None:
                break
            if monitor.success():
                t_success = k * env.ctrl_dt if t_success is None else t_success
            else:
                t_success = None
            if src[t, j] >= T - 1 - 1e-9:
                after_end += 1
            if k >= limit or after_end > settle_steps:
                break
        if env.stop is not None:
            break
        t = min(int(np.floor(src[t, action_steps - 1] + 1.0 + 0.5)), T - 1)
    return _record(env, monitor, name, t_success, tempos, k, timer)


def replay_file(
    path: str | Path,
    task: str,
    out_dir: str | Path | None = None,
    *,
    limit: int | None = None,
    action_steps: int | None = None,
    progress: bool = False,
    limits=None,
) -> dict:
    """Replay every episode (or the first ``limit``) of a retimed file; write ``eval.json``.

    ``action_steps = K`` replays chunk by chunk (:func:`replay_episode_chunked`); None
    replays step by step (:func:`replay_episode`). ``limits``: the arm's
    :class:`~egospeedup.sim.servo.ArmLimits` (default: the servo's).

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
    from egospeedup.sim.servo import DEFAULT_LIMITS

    limits = DEFAULT_LIMITS if limits is None else limits
    env = UR5eEnv(task, limits=limits)
    window = "start"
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
            if action_steps is None:
                rec = replay_episode(
                    env, read_actions(f, path, name), g["tempo"][()], states[0], name
                )
            else:
                H = g["action_chunks"].shape[1]
                if not 1 <= action_steps <= H:
                    raise UsageError(
                        f"--action-steps {action_steps} must be between 1 and the file's "
                        f"horizon H = {H}"
                    )
                window = str(f["data"].attrs.get("retime_window", "start"))
                rec = replay_episode_chunked(
                    env,
                    g["action_chunks"][()],
                    g["tempo"][()],
                    states[0],
                    name,
                    action_steps,
                    window,
                )
            records.append(rec)
            bar.update(1)
        retime_prov = f["data"].attrs.get("retime_provenance")
    report = {
        "provenance": run_record(
            "eval --replay",
            {
                "task": task,
                "mode": "replay" if action_steps is None else "chunked replay",
                "action_steps": action_steps,
                "window": window,
                "settle_s": SETTLE_S,
                "episodes": len(names),
                "arm": limits.record(),
            },
            {"replay": file_record(path)},
        ),
        "retimed_with": json.loads(retime_prov).get("config") if retime_prov else None,
        "summary": summarize(records, tasks.failure_kinds(env.task.name)),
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
    cfg = report["provenance"]["config"]
    task, k = cfg["task"], cfg.get("action_steps")
    return render(
        ["run", "succ.", "mean (s)", "med. (s)", *s["failures"]],
        [row],
        title=f"{task}: open-loop replay" + (f", chunks of {k} actions" if k else ""),
        markdown=markdown,
    )
