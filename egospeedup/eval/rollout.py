"""One closed-loop trial: a policy, an environment and a held-out configuration.

The loop is the LeRobot one: ``policy.reset()`` at the trial's start, then at each 10 Hz
control step ``action = policy.act(obs)`` and ``obs = env.step(action)``; the policy owns
its normaliser, observation history and action queue. The task's monitor reads success
and failure from the simulator state only; nothing here knows which method made the
policy. The policy may ask for observations within the coming control period
(``policy.observe_back()``: its ``substep`` execution history), which the environment
makes and the loop hands back with the next observation. The trial ends when success
has held :data:`CONFIRM_S`, when the arm protective-stops or the simulation leaves physics
(:class:`egospeedup.sim.env.ArmStop`: the failure ``protective_stop`` or ``sim_unstable``,
never a success, with what tripped it in ``stop``), or at the task's time limit (a failure
in the phase it was in, flagged ``timed_out``). Every trial records the phase it ended in
(``end_phase``, the task's phase name, found online by
:class:`egospeedup.execution.PhaseTracker` over the task's phase schema), the
time it ended (``end_time``, s) and when each phase began (``phase_starts``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from egospeedup.eval.grasp import GraspTimer
from egospeedup.eval.stats import ClosedLoopTrial
from egospeedup.execution import PhaseSchema, PhaseTracker
from egospeedup.sim import constants as C

CONFIRM_S = 0.5
"""A success must hold this long (simulated seconds) to count; its time is when it began."""


def task_schema(task) -> PhaseSchema:
    """A task's (class or instance) phases and their start events."""
    return PhaseSchema(task.phase_names, task.phase_starts)


@dataclass(frozen=True)
class TrialSpec:
    """What one trial runs: method ``run``, its run directory ``member`` (training seed),
    the configuration's index and dict, the sampling seed, and an MP4 path to render to
    (or None). Trials of different methods with equal (config, member, seed) are paired."""

    run: int
    member: int
    config: int
    config_dict: dict
    seed: int
    video_path: str | None = None

    @property
    def sampling_seed(self) -> int:
        """The policy's noise seed for this trial (one per configuration and seed)."""
        return self.seed * 1_000_003 + self.config


def rollout(policy, env, spec: TrialSpec, video=None, observer=None) -> ClosedLoopTrial:
    """Run ``spec`` with ``policy`` (a :class:`egospeedup.policy.policy.Policy`) in ``env``
    (a :class:`egospeedup.sim.env.UR5eEnv` of the task); ``video``, when given, captures
    every control step (rendering only reads the state). ``observer``, when given, is
    called after every control step as ``observer(action, obs)`` (the executed action and
    the observation it led to); it must only read them. Every trial gets the grasp
    timing of :mod:`egospeedup.eval.grasp` in the record (read-only too)."""
    policy.reset(seed=spec.sampling_seed)
    obs = env.reset_to(spec.config_dict)
    timer = GraspTimer(env.task.name, env.ctrl_dt)
    timer.start(obs)
    tracker = PhaseTracker(task_schema(env.task), env.task.motion_key(), C.GRIPPER_CLOSED_THRESHOLD)
    phase_starts = [0.0]
    tracker.observe(obs)
    if video is not None:
        video.capture(env.data)
    monitor = env.task.monitor(env.data)
    limit = round(env.task.time_limit / env.ctrl_dt)
    confirm = round(CONFIRM_S / env.ctrl_dt)
    k, first, held, t_inf, t_phys = 0, None, 0, 0.0, 0.0
    past = None
    while k < limit:
        t0 = time.perf_counter()
        action = policy.act(obs, past)
        back = policy.observe_back()  # the substep history's wish, before a re-plan
        t1 = time.perf_counter()
        obs = env.step(action, back)
        past = env.past_observations if back else None
        monitor.update()
        k += 1
        t_inf += t1 - t0
        t_phys += time.perf_counter() - t1
        timer(action, obs)
        before = tracker.phase
        tracker.executed(float(action[C.GRIPPER_ACTION]))
        tracker.observe(obs)
        phase_starts.extend([round(k * env.ctrl_dt, 4)] * (tracker.phase - before))
        if observer is not None:
            observer(action, obs)
        if video is not None:
            video.capture(env.data)
        if env.stop is not None:
            break
        if monitor.success():
            first = k if first is None else first
            held += 1
            if held >= confirm:
                break
        else:
            first, held = None, 0
    stop = env.stop
    success, failure = monitor.outcome()
    success = stop is None and success and first is not None and held >= confirm
    if stop is not None:
        failure = stop.kind
    elif not success and failure is None:
        failure = "timeout"
    names = env.task.phase_names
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
        timed_out=not success and stop is None and k >= limit,
        grasp=timer.summary(),
        **env.speeds.record(),
        stop=None if stop is None else stop.record(),
        end_phase=names[min(tracker.phase, len(names) - 1)],
        end_time=round(stop.time if stop is not None else k * env.ctrl_dt, 4),
        phase_starts=phase_starts,
    )
