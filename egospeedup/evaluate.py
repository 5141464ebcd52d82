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
    from tqdm import tqdm

    from egospeedup.sim.env import UR5eEnv

    path = Path(path)
    if limit is not None and limit < 1:
        raise UsageError(f"--episodes must be >= 1, got {limit}")
    names = _check_replay_file(path, task)[:limit]
    env = UR5eEnv(task)
    records = []
    with open_robot_file(path) as f:
        for name in tqdm(names, desc=f"replay {task}", unit="ep", disable=not progress):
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
    """One closed-loop trial of one run on one evaluation configuration and seed."""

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


def _worker_init(task: str, run_dirs: list[str], flow_steps: int | None) -> None:
    import torch

    from egospeedup.policy.policy import Policy
    from egospeedup.sim.env import UR5eEnv

    torch.set_num_threads(1)
    _WORKER["env"] = UR5eEnv(task)
    _WORKER["policies"] = [Policy(r, flow_steps=flow_steps) for r in run_dirs]


def _run_trial(spec: tuple[int, int, int, dict, int, str | None]) -> ClosedLoopTrial:
    """One closed-loop trial; with a video path, also render it to that MP4 file."""
    video_path = spec[-1]
    env = _WORKER["env"]
    if video_path is None:
        return _closed_loop(spec, env, None)
    from egospeedup.video import TrialVideo

    video = TrialVideo(env.model, video_path, fps=1.0 / env.ctrl_dt)
    try:
        trial = _closed_loop(spec, env, video)
    except BaseException:
        video.abort()
        raise
    video.close(trial.success)
    return replace(trial, video=Path(video_path).name)


def _closed_loop(spec: tuple, env, video) -> ClosedLoopTrial:
    import time as _time
    from collections import deque

    run, ci, seed, config, action_steps, _ = spec
    policy = _WORKER["policies"][run]
    policy.generator.manual_seed(seed * 1_000_003 + ci)
    obs = env.reset_to(config)
    if video is not None:
        video.capture(env.data)
    hist = deque([obs] * policy.obs_steps, maxlen=policy.obs_steps)
    monitor = env.task.monitor(env.data)
    limit = round(env.task.time_limit / env.ctrl_dt)
    confirm = round(CONFIRM_S / env.ctrl_dt)
    k, first, held, t_inf, t_phys, t_render = 0, None, 0, 0.0, 0.0, 0.0
    done = False
    while k < limit and not done:
        t0 = _time.perf_counter()
        chunk = policy.predict(list(hist))
        t1 = _time.perf_counter()
        t_inf += t1 - t0
        for a in chunk[:action_steps]:
            obs = env.step(a)
            hist.append(obs)
            monitor.update()
            k += 1
            if video is not None:
                t2 = _time.perf_counter()
                video.capture(env.data)
                t_render += _time.perf_counter() - t2
            if env.has_nan():
                done = True
                break
            if monitor.success():
                first = k if first is None else first
                held += 1
                if held >= confirm:
                    done = True
                    break
            else:
                first, held = None, 0
            if k >= limit:
                break
        t_phys += _time.perf_counter() - t1
    success, failure = monitor.outcome()
    success = success and first is not None and held >= confirm
    if not success and failure is None:
        failure = "timeout"
    return ClosedLoopTrial(
        run,
        ci,
        seed,
        bool(success),
        round(first * env.ctrl_dt, 4) if success else None,
        None if success else failure,
        k,
        t_inf,
        t_phys - t_render,
    )


def check_run_for_task(run_dir: Path, task: str, env_dims: dict[str, int]) -> None:
    """A run's observation keys and sizes, and its action size, must fit the task's environment.

    ``env_dims``: observation key -> size, as the task's environment produces them.
    """
    from egospeedup.policy.train import CHECKPOINT
    from egospeedup.sim import constants as C

    cfg_path = run_dir / "config.json"
    if not (run_dir / CHECKPOINT).is_file() or not cfg_path.is_file():
        raise InputError(
            run_dir,
            "",
            f"has no {CHECKPOINT} and config.json; expected a run directory from `egospeedup train`",
        )
    model = json.loads(cfg_path.read_text())["model"]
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


def run_label(run_dir: Path) -> str:
    return run_dir.name or str(run_dir)


def aggregate(
    trials: list[ClosedLoopTrial], n_runs: int, failure_kinds: tuple[str, ...]
) -> list[dict]:
    """Per run: success, mean/median successful time, speedup and paired tests vs run 0."""
    by_run = [[t for t in trials if t.run == r] for r in range(n_runs)]
    key = lambda t: (t.config, t.seed)
    ref = {key(t): t for t in by_run[0]}
    out = []
    for r, ts in enumerate(by_run):
        agg = summarize(ts, failure_kinds)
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
    progress: bool = False,
) -> dict:
    """Closed-loop evaluation of trained runs on the task's held-out configurations.

    Trials are ``trials`` configurations x ``seeds`` (the policy's sampling seeds), the
    same for every run, so trials pair up. The first run is the reference for speedup and
    the paired t-tests. Results do not depend on ``workers``.

    ``video``: render the first ``video`` trials of each run (in configuration, then seed
    order) to ``out_dir/videos/<run>_c<config>_s<seed>.mp4`` (see :mod:`egospeedup.video`);
    rendering does not change the trials.
    """
    import hashlib
    import multiprocessing as mp
    import shutil
    import tempfile

    if video:
        from egospeedup.video import ensure_offscreen_gl

        ensure_offscreen_gl()  # before MuJoCo is imported, here and in the workers
    from tqdm import tqdm

    from egospeedup.sim.collect import eval_configs
    from egospeedup.sim.env import UR5eEnv
    from egospeedup.sim.tasks import TASKS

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
    run_paths = [Path(r) for r in run_dirs]
    if not run_paths:
        raise UsageError("give at least one RUN_DIR")
    env = UR5eEnv(task)
    env_dims = {
        k: int(np.asarray(v).size) for k, v in env.reset_to(eval_configs(task, 1)[0]).items()
    }
    for r in run_paths:
        check_run_for_task(r, task, env_dims)
        model = json.loads((r / "config.json").read_text())["model"]
        if model["horizon"] < action_steps:
            raise UsageError(
                f"--action-steps {action_steps} exceeds the policy horizon {model['horizon']} of {r}"
            )
    labels = [run_label(r) for r in run_paths]
    if len(set(labels)) < len(labels):
        labels = [str(r) for r in run_paths]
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
    for r in range(len(run_paths)):
        for n, (ci, s) in enumerate((ci, s) for ci in range(trials) for s in seeds):
            path = None
            if n < video:
                path = str(staging / f"{_file_label(labels[r])}_c{ci:03d}_s{s}.mp4")
            specs.append((r, ci, s, configs[ci], action_steps, path))
    args = (task, [str(r) for r in run_paths], flow_steps)
    results: list[ClosedLoopTrial] = []
    bar = tqdm(total=len(specs), desc=f"eval {task}", unit="trial", disable=not progress)
    try:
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
    finally:
        bar.close()
    results = [replace(t, video=f"videos/{t.video}") if t.video is not None else t for t in results]
    aggs = aggregate(results, len(run_paths), env.task.failure_kinds)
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
                "confirm_s": CONFIRM_S,
                "time_limit_s": env.task.time_limit,
                "workers": workers,
                "video": video,
            },
            {
                label: {
                    "run_dir": str(r),
                    "checkpoint_sha256": hashlib.sha256(
                        (r / "checkpoint.pt").read_bytes()
                    ).hexdigest(),
                }
                for label, r in zip(labels, run_paths)
            },
        ),
        "runs": [{"label": label, **agg} for label, agg in zip(labels, aggs)],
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
