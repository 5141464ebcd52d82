"""Evaluation in the simulation: where a policy (or a retimed dataset) meets the physics.

``replay_file`` is the open-loop check of a retimed dataset (``egospeedup eval --replay``):
each episode restarts from its recorded initial simulator state; demonstration time ``s``
advances by the tempo ``v(s)`` at each 10 Hz control step and the arm is sent the
interpolated action ``a(s + v(s) - 1)``, which is what a perfect policy trained on the
retimed chunks would execute. Success and failure come from the task's physics checks.
"""

from __future__ import annotations

import contextlib
import json
import os
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import h5py
import numpy as np

from egospeedup.atomic import atomic_output
from egospeedup.episodes import open_robot_file, read_actions, read_robot_index
from egospeedup.errors import InputError, UsageError
from egospeedup.eval.report import eval_table
from egospeedup.eval.stats import ClosedLoopTrial, aggregate, paired_t_test, summarize
from egospeedup.provenance import file_record, run_record, to_json
from egospeedup.retime import interpolate_actions
from egospeedup.sim import constants as C

__all__ = ["ClosedLoopTrial", "aggregate", "evaluate_runs", "paired_t_test", "replay_file"]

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
    from egospeedup.sim import constants as C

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


# --------------------------------------------------------------------------------------
# Closed-loop evaluation of trained policies
# --------------------------------------------------------------------------------------

CONFIRM_S = 0.5
"""A success must hold this long (simulated seconds) to count; its time is when it began."""


@dataclass(frozen=True)
class TrialSpec:
    """What one trial runs: method ``run``, its run directory ``member``, configuration
    index and dict, sampling seed, and an MP4 path to render to (or None)."""

    run: int
    member: int
    config: int
    config_dict: dict
    seed: int
    video_path: str | None = None


@dataclass(frozen=True)
class Method:
    """A method under evaluation: a label and its run directories (one per training seed)."""

    label: str
    runs: tuple[Path, ...]


_WORKER: dict = {}
"""The evaluation worker's simulation and policies (made once per process by _worker_init)."""


def _worker_init(
    task: str, methods: list[list[str]], flow_steps: int | None, action_steps: int, hysteresis: bool
) -> None:
    import torch

    from egospeedup.policy.policy import GripperDecoder, Policy
    from egospeedup.sim import constants as C
    from egospeedup.sim.env import UR5eEnv

    torch.set_num_threads(1)
    _WORKER["env"] = UR5eEnv(task)
    grip = GripperDecoder(index=C.GRIPPER_ACTION) if hysteresis else None
    _WORKER["policies"] = [
        [Policy(r, flow_steps=flow_steps, action_steps=action_steps, gripper=grip) for r in runs]
        for runs in methods
    ]


def _run_trial(spec: TrialSpec) -> ClosedLoopTrial:
    """One closed-loop trial; with a video path, also render it to that MP4 file."""
    env = _WORKER["env"]
    if spec.video_path is None:
        return _closed_loop(spec, env, None)
    from egospeedup.video import TrialVideo

    video = TrialVideo(env.model, spec.video_path, fps=1.0 / env.ctrl_dt)
    try:
        trial = _closed_loop(spec, env, video)
    except BaseException:
        video.abort()
        raise
    video.close(trial.success)
    return replace(trial, video=Path(spec.video_path).name)


def _closed_loop(spec: TrialSpec, env, video) -> ClosedLoopTrial:
    """Reset to the configuration, then ``policy.act(obs)`` -> ``env.step`` at 10 Hz until
    the success has held ``CONFIRM_S`` or the task's time limit."""
    import time as _time

    policy = _WORKER["policies"][spec.run][spec.member]
    policy.reset(seed=spec.seed * 1_000_003 + spec.config)
    obs = env.reset_to(spec.config_dict)
    if video is not None:
        video.capture(env.data)
    monitor = env.task.monitor(env.data)
    limit = round(env.task.time_limit / env.ctrl_dt)
    confirm = round(CONFIRM_S / env.ctrl_dt)
    k, first, held, t_inf, t_phys, t_render = 0, None, 0, 0.0, 0.0, 0.0
    while k < limit:
        t0 = _time.perf_counter()
        action = policy.act(obs)
        t1 = _time.perf_counter()
        obs = env.step(action)
        monitor.update()
        k += 1
        t2 = _time.perf_counter()
        t_inf += t1 - t0
        t_phys += t2 - t1
        if video is not None:
            video.capture(env.data)
            t_render += _time.perf_counter() - t2
        if env.has_nan():
            break
        if monitor.success():
            first = k if first is None else first
            held += 1
            if held >= confirm:
                break
        else:
            first, held = None, 0
    success, failure = monitor.outcome()
    success = success and first is not None and held >= confirm
    if not success and failure is None:
        failure = "timeout"
    return ClosedLoopTrial(
        spec.run,
        spec.config,
        spec.seed,
        bool(success),
        round(first * env.ctrl_dt, 4) if success else None,
        None if success else failure,
        k,
        t_inf,
        t_phys,
        member=spec.member,
        timed_out=not success and k >= limit,
    )


def check_run_for_task(
    run_dir: Path, task: str, env_dims: dict[str, int], allow_incomplete: bool = False
) -> dict:
    """A run's observation keys and sizes, and its action size, must fit the task's
    environment, and its checkpoint must have trained all its configured steps.

    ``env_dims``: observation key -> size, as the task's environment produces them.
    Returns ``{"trained_steps", "steps", "data_sha256"}`` for the report.
    """
    import torch

    from egospeedup.policy.checkpoint import CHECKPOINT, read_run_config
    from egospeedup.sim import constants as C

    config = read_run_config(run_dir)
    model = config["model"]
    if model["action_dim"] != C.ACTION_DIM:
        raise InputError(
            run_dir,
            "",
            f"the policy outputs {model['action_dim']} actions; the UR5e takes {C.ACTION_DIM}",
        )
    missing = [k for k in model["obs_keys"] if k not in env_dims]
    if missing:
        raise InputError(
            run_dir,
            "",
            f"the policy reads observation(s) {', '.join(missing)} that the {task} task does not provide "
            f"(it provides {', '.join(sorted(env_dims))}); was it trained on another task?",
        )
    for k, dim in zip(model["obs_keys"], model["obs_dims"]):
        if env_dims[k] != dim:
            raise InputError(
                run_dir,
                "",
                f"the policy expects obs/{k} of size {dim}; the {task} task gives {env_dims[k]}",
            )
    steps = int(config["train"]["steps"])
    trained = int(torch.load(run_dir / CHECKPOINT, map_location="cpu", weights_only=True)["step"])
    if trained < steps:
        if not allow_incomplete:
            raise InputError(
                run_dir,
                "",
                f"its checkpoint stopped at step {trained} of {steps} (interrupted training); "
                "finish it with `egospeedup train --resume`, or pass --allow-incomplete",
            )
        import sys

        print(
            f"egospeedup eval: warning: {run_dir} trained {trained} of {steps} steps",
            file=sys.stderr,
        )
    return {
        "trained_steps": trained,
        "steps": steps,
        "data_sha256": config["data"].get("sha256"),
        "horizon": int(model["horizon"]),
    }


def expand_method(path: Path) -> Method:
    """A run directory is a method of one run; a folder of run directories (``seed0/``,
    ``seed1/``, ... from ``train --seed`` given several times) is one method pooling them."""
    from egospeedup.phases import natural_key
    from egospeedup.policy.checkpoint import CONFIG, read_run_config

    label = path.name or str(path)
    if path.is_dir() and not (path / CONFIG).is_file():
        subs = sorted(
            (d for d in path.iterdir() if d.is_dir() and (d / CONFIG).is_file()),
            key=lambda d: natural_key(d.name),
        )
        if subs:
            return Method(label, tuple(subs))
    read_run_config(path)  # one clear error when it is neither
    return Method(label, (path,))


def run_label(run_dir: Path) -> str:
    return run_dir.name or str(run_dir)


def evaluate_runs(
    run_dirs: list[str | Path],
    task: str,
    out_dir: str | Path | None = None,
    *,
    trials: int = 20,
    seeds: list[int] | None = None,
    workers: int = 1,
    action_steps: int = 8,
    flow_steps: int | None = None,
    video: int = 0,
    gripper_hysteresis: bool = True,
    allow_incomplete: bool = False,
    progress: bool = False,
) -> dict:
    """Closed-loop evaluation of trained methods on the task's held-out configurations.

    Each entry of ``run_dirs`` is a method: a run directory, or a folder of run
    directories (training seeds) pooled as one method. Its trials are ``trials``
    configurations x its training seeds x ``seeds`` (the policy's sampling seeds), the
    same for every method, so trials pair up by (configuration, training-seed index,
    sampling seed). The first method is the reference for speedup and the paired
    t-tests. Results do not depend on ``workers``. Execution is identical for every
    method: ``action_steps`` actions per predicted chunk, and with
    ``gripper_hysteresis`` the gripper command decoded open/closed with hysteresis
    (:class:`egospeedup.policy.policy.GripperDecoder`).

    ``video``: render the first ``video`` trials of each method (in configuration, then
    seed order) to ``out_dir/videos/<method>_c<config>_s<seed>.mp4`` (see
    :mod:`egospeedup.video`); rendering does not change the trials.
    """
    import hashlib
    import multiprocessing as mp
    import shutil
    import tempfile

    if video:
        from egospeedup.video import ensure_offscreen_gl

        ensure_offscreen_gl()  # before MuJoCo is imported, here and in the workers
    from egospeedup.display import progress_bar
    from egospeedup.sim.env import UR5eEnv
    from egospeedup.sim.tasks import eval_configs

    C.check_task(task)
    if trials < 1:
        raise UsageError(f"--trials must be >= 1, got {trials}")
    if workers < 1:
        raise UsageError(f"--workers must be >= 1, got {workers}")
    if action_steps < 1:
        raise UsageError(f"--action-steps must be >= 1, got {action_steps}")
    if video < 0:
        raise UsageError(f"--video must be >= 0, got {video}")
    if video and out_dir is None:
        raise UsageError("--video needs a report folder: add -o REPORT_DIR")
    seeds = list(seeds) if seeds else [0]
    if not run_dirs:
        raise UsageError("give at least one RUN_DIR")
    methods = [expand_method(Path(r)) for r in run_dirs]
    env = UR5eEnv(task)
    env_dims = {
        k: int(np.asarray(v).size) for k, v in env.reset_to(eval_configs(task, 1)[0]).items()
    }
    run_info = {}
    for m in methods:
        for r in m.runs:
            info = run_info[str(r)] = check_run_for_task(r, task, env_dims, allow_incomplete)
            if info["horizon"] < action_steps:
                raise UsageError(
                    f"--action-steps {action_steps} exceeds the policy horizon {info['horizon']} of {r}"
                )
    labels = [m.label for m in methods]
    if len(set(labels)) < len(labels):
        labels = [str(r) for r in run_dirs]
    staging: Path | None = None
    made_out = False
    if video:
        from egospeedup.video import check_offscreen

        check_offscreen(env.model)
        made_out = not Path(out_dir).exists()
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".videos.", suffix=".tmp", dir=out_dir))
    configs = eval_configs(task, trials)
    specs = []
    for r, m in enumerate(methods):
        order = [(ci, j, s) for ci in range(trials) for j in range(len(m.runs)) for s in seeds]
        for n, (ci, j, s) in enumerate(order):
            path = None
            if n < video:
                tag = f"_t{j}" if len(m.runs) > 1 else ""
                path = str(staging / f"{_file_label(labels[r])}{tag}_c{ci:03d}_s{s}.mp4")
            specs.append(TrialSpec(r, j, ci, configs[ci], s, path))
    args = (
        task,
        [[str(x) for x in m.runs] for m in methods],
        flow_steps,
        action_steps,
        gripper_hysteresis,
    )
    results: list[ClosedLoopTrial] = []
    try:
        with progress_bar(len(specs), f"eval {task}", "trial", progress) as bar:
            if workers == 1:
                _worker_init(*args)
                for spec in specs:
                    results.append(_run_trial(spec))
                    bar.update(1)
            else:
                ctx = mp.get_context("spawn")
                with ctx.Pool(workers, initializer=_worker_init, initargs=args) as pool:
                    for res in pool.imap(_run_trial, specs, chunksize=1):
                        results.append(res)
                        bar.update(1)
    except BaseException:
        if staging is not None:
            shutil.rmtree(staging, ignore_errors=True)
            if made_out:
                with contextlib.suppress(OSError):
                    Path(out_dir).rmdir()
        raise
    results = [replace(t, video=f"videos/{t.video}") if t.video is not None else t for t in results]
    aggs = aggregate(results, len(methods), env.task.failure_kinds)
    table = eval_table(labels, aggs, task)
    report = {
        "provenance": run_record(
            "eval",
            {
                "task": task,
                "trials": trials,
                "seeds": seeds,
                "action_steps": action_steps,
                "flow_steps": flow_steps,
                "gripper_hysteresis": gripper_hysteresis,
                "confirm_s": CONFIRM_S,
                "time_limit_s": env.task.time_limit,
                "workers": workers,
                "video": video,
            },
            {
                label: {
                    "runs": [
                        {
                            "run_dir": str(r),
                            **run_info[str(r)],
                            "checkpoint_sha256": hashlib.sha256(
                                (r / "checkpoint.pt").read_bytes()
                            ).hexdigest(),
                        }
                        for r in m.runs
                    ]
                }
                for label, m in zip(labels, methods)
            },
        ),
        "runs": [
            {"label": label, "run_dirs": [str(r) for r in m.runs], **agg}
            for label, m, agg in zip(labels, methods, aggs)
        ],
        "trials": [{**asdict(t), "run": labels[t.run]} for t in results],
        "table": table,
    }
    if out_dir is not None:
        out = Path(out_dir)
        with atomic_output(out / "eval.json") as tmp:
            tmp.write_text(to_json(report) + "\n", encoding="utf-8")
        with atomic_output(out / "table.md") as tmp:
            tmp.write_text(eval_table(labels, aggs, task, markdown=True), encoding="utf-8")
        from egospeedup.plots import plot_eval

        plot_eval(out, labels, aggs, task)
        if staging is not None:
            _install_videos(staging, out / "videos")
    return report


def _file_label(label: str) -> str:
    """A run label made safe for a file name."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in label).strip(".") or "run"


def _install_videos(staging: Path, target: Path) -> None:
    """Replace ``target`` (the previous videos, if any) by the finished ``staging`` folder."""
    import shutil

    umask = os.umask(0)
    os.umask(umask)
    staging.chmod(0o777 & ~umask)  # mkdtemp made it private
    old = None
    if target.exists():
        old = target.with_name(f".{target.name}.old.{os.getpid()}")
        os.replace(target, old)
    os.replace(staging, target)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
