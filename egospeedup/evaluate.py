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
import statistics
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import h5py
import numpy as np

from egospeedup.atomic import atomic_output
from egospeedup.episodes import open_robot_file, read_actions, read_robot_index
from egospeedup.errors import InputError, UsageError
from egospeedup.provenance import file_record, run_record, to_json
from egospeedup.retime import interpolate_actions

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
    from egospeedup.sim.tasks import TASKS

    if task not in TASKS:
        raise UsageError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")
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


def summarize(records: list, failure_kinds: tuple[str, ...]) -> dict:
    """Success rate, mean/median successful time and failure counts."""
    times = [r.time for r in records if r.success and r.time is not None]
    fails = {k: 0 for k in failure_kinds}
    for r in records:
        if not r.success:
            fails[r.failure or "unknown"] = fails.get(r.failure or "unknown", 0) + 1
    return {
        "trials": len(records),
        "successes": sum(r.success for r in records),
        "success_rate": sum(r.success for r in records) / max(len(records), 1),
        "mean_time": statistics.fmean(times) if times else None,
        "median_time": statistics.median(times) if times else None,
        "failures": fails,
    }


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


@dataclass
class ClosedLoopTrial:
    """One closed-loop trial of one method on one evaluation configuration.

    ``run`` is the method's index, ``member`` the index of its training seed (run
    directory), ``seed`` the sampling seed; trials of different methods with the same
    (config, member, seed) are paired. ``timed_out``: the trial reached the time limit
    (it still counts as a failure of the phase it was in).
    """

    run: int
    config: int
    seed: int
    success: bool
    time: float | None
    failure: str | None
    steps: int
    inference_s: float
    physics_s: float
    video: str | None = None
    member: int = 0
    timed_out: bool = False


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


def paired_t_test(a: list[float], b: list[float]) -> dict:
    """Two-sided paired t-test of ``a - b`` (the paper's significance test).

    Returns ``{"n", "mean_diff", "t", "p"}``; ``t`` and ``p`` are None with fewer than 2
    pairs, and p = 1 when every difference is zero.
    """
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    n = int(d.size)
    if n < 2:
        return {"n": n, "mean_diff": float(d.mean()) if n else None, "t": None, "p": None}
    sd = float(d.std(ddof=1))
    if sd == 0.0:
        return {
            "n": n,
            "mean_diff": float(d.mean()),
            "t": 0.0 if d.mean() == 0 else float("inf"),
            "p": 1.0 if d.mean() == 0 else 0.0,
        }
    from scipy.stats import t as student_t

    t = float(d.mean() / (sd / np.sqrt(n)))
    return {
        "n": n,
        "mean_diff": float(d.mean()),
        "t": t,
        "p": float(2.0 * student_t.sf(abs(t), n - 1)),
    }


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


def aggregate(
    trials: list[ClosedLoopTrial], n_runs: int, failure_kinds: tuple[str, ...]
) -> list[dict]:
    """Per method: success, mean/median successful time, speedup and paired tests vs
    method 0. Trials pair by (configuration, training-seed index, sampling seed)."""
    by_run = [[t for t in trials if t.run == r] for r in range(n_runs)]
    key = lambda t: (t.config, t.member, t.seed)
    ref = {key(t): t for t in by_run[0]}
    out = []
    for r, ts in enumerate(by_run):
        agg = summarize(ts, failure_kinds)
        agg["timeouts"] = sum(t.timed_out for t in ts)
        ref_mean = out[0]["mean_time"] if out else agg["mean_time"]
        agg["speedup"] = (ref_mean / agg["mean_time"]) if ref_mean and agg["mean_time"] else None
        if r > 0:
            pairs = [(t, ref[key(t)]) for t in ts if key(t) in ref]
            agg["t_test_success"] = paired_t_test(
                [float(a.success) for a, _ in pairs], [float(b.success) for _, b in pairs]
            )
            both = [(a, b) for a, b in pairs if a.success and b.success]
            agg["t_test_time"] = paired_t_test([a.time for a, _ in both], [b.time for _, b in both])
        inf = sum(t.inference_s for t in ts)
        phys = sum(t.physics_s for t in ts)
        agg["inference_fraction"] = inf / max(inf + phys, 1e-12)
        out.append(agg)
    return out


def format_report(labels: list[str], aggs: list[dict], task: str, alpha: float = 0.05) -> str:
    """The Table-I style markdown table; * marks p < alpha against the first run."""
    from egospeedup.display import format_table

    def fmt(x: float | None, spec: str = ".2f") -> str:
        return "-" if x is None else format(x, spec)

    def star(a: dict, key: str) -> str:
        p = (a.get(key) or {}).get("p")
        return "*" if p is not None and p < alpha else ""

    kinds = list(aggs[0]["failures"])
    rows = []
    for name, a in zip(labels, aggs):
        rows.append(
            [
                name,
                f"{a['successes']}/{a['trials']} ({100 * a['success_rate']:.0f}%){star(a, 't_test_success')}",
                fmt(a["mean_time"]) + star(a, "t_test_time"),
                fmt(a["median_time"]),
                "-" if a["speedup"] is None else f"{a['speedup']:.2f}x",
                *[str(a["failures"].get(k, 0)) for k in kinds],
            ]
        )
    return format_table(
        ["run", "succ.", "mean (s)", "med. (s)", "speedup", *kinds],
        rows,
        f"{task}: closed-loop evaluation (* p < {alpha} vs {labels[0]}, paired t-test)",
    )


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
    from egospeedup.sim.tasks import TASKS, eval_configs

    if task not in TASKS:
        raise UsageError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")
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
    table = format_report(labels, aggs, task)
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
            tmp.write_text(_markdown(labels, aggs, task), encoding="utf-8")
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


def _markdown(labels: list[str], aggs: list[dict], task: str) -> str:
    kinds = list(aggs[0]["failures"])
    lines = [
        f"# {task}: closed-loop evaluation",
        "",
        "| run | succ. | mean (s) | med. (s) | speedup | " + " | ".join(kinds) + " |",
        "| --- | --- | --- | --- | --- | " + " | ".join("---" for _ in kinds) + " |",
    ]

    def f(x: float | None) -> str:
        return "-" if x is None else f"{x:.2f}"

    def star(a: dict, key: str) -> str:
        p = (a.get(key) or {}).get("p")
        return "\\*" if p is not None and p < 0.05 else ""

    for name, a in zip(labels, aggs):
        speed = "-" if a["speedup"] is None else f"{a['speedup']:.2f}x"
        fails = " | ".join(str(a["failures"].get(k, 0)) for k in kinds)
        lines.append(
            f"| {name} | {a['successes']}/{a['trials']} ({100 * a['success_rate']:.0f}%){star(a, 't_test_success')} | "
            f"{f(a['mean_time'])}{star(a, 't_test_time')} | {f(a['median_time'])} | {speed} | {fails} |"
        )
    lines += ["", f"\\* p < 0.05 against {labels[0]} (two-sided paired t-test over paired trials)."]
    return "\n".join(lines) + "\n"
