"""Many closed-loop trials at once: one simulation each, one batched forward for the plans.

``eval --lockstep N`` runs a worker's trials N at a time, each in its own thread with its
own simulation (:class:`egospeedup.sim.env.UR5eEnv`) and its own fork of the policy
(:meth:`egospeedup.policy.policy.Policy.fork`: its execution state and sampling
generator). The trial loop is :func:`egospeedup.eval.rollout.rollout`, unchanged. When a
trial needs a plan it draws its noise from its own generator, exactly as it would alone,
and hands its observation history to the :class:`BatchSampler` of its policy; once every
trial still running is waiting for a plan, the sampler predicts all their chunks in one
forward of the network and each trial goes on. So the network runs once per round of
plans instead of once per trial, and MuJoCo, which releases the GIL while it steps,
steps the threads' simulations side by side.

What a trial does depends only on its own simulation, observations and noise, never on
the other trials or on how many run together, up to the float rounding of a batched
matrix product against a one-row one (``docs/evaluation.md`` states by how much, measured
on the shipped policies).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence

import numpy as np
import torch

from egospeedup.eval.rollout import TrialSpec, rollout
from egospeedup.eval.stats import ClosedLoopTrial


class BatchSampler:
    """The plans of ``live`` trials of one network, predicted a round at a time.

    :meth:`sample` blocks its trial's thread until every trial still running has asked
    (or ended: :meth:`leave`); the last to ask runs one forward for all of them
    (:meth:`egospeedup.policy.policy.Policy.sample_chunks` with each trial's own noise),
    in the order of the trials' indices, and wakes the others.

    Args:
        live: the number of trials that will ask.

    Attributes:
        rounds: the size of every forward run (for the benchmark).
    """

    def __init__(self, live: int) -> None:
        self._cv = threading.Condition()
        self._live = int(live)
        self._asks: dict[int, tuple[object, np.ndarray, torch.Tensor]] = {}
        self._answers: dict[int, np.ndarray] = {}
        self._error: BaseException | None = None
        self.rounds: list[int] = []

    def sample(self, policy, history: np.ndarray, noise: torch.Tensor) -> np.ndarray:
        """The (H, A) chunk of ``policy`` (a fork with ``trial`` set) for its (S, D)
        history, from its (H, A) ``noise``."""
        tid = policy.trial
        with self._cv:
            if self._error is not None:
                raise RuntimeError("another trial of the batch failed") from self._error
            self._asks[tid] = (policy, history, noise)
            if len(self._asks) >= self._live:
                self._run()
            else:
                self._cv.wait_for(lambda: tid in self._answers or self._error is not None)
            if tid not in self._answers:
                raise RuntimeError("another trial of the batch failed") from self._error
            return self._answers.pop(tid)

    def leave(self) -> None:
        """A trial has ended: the round no longer waits for it."""
        with self._cv:
            self._live -= 1
            if self._asks and len(self._asks) >= self._live and self._error is None:
                self._run()

    def _run(self) -> None:
        """One forward for every waiting trial (the lock is held)."""
        ids = sorted(self._asks)
        first = self._asks[ids[0]][0]
        hist = np.stack([self._asks[i][1] for i in ids])
        noise = torch.stack([self._asks[i][2] for i in ids])
        try:
            chunks = first.sample_chunks(hist, 1, None, noise)[:, 0]
        except BaseException as exc:
            self._error = exc
            self._asks.clear()
            self._cv.notify_all()
            raise
        for k, i in enumerate(ids):
            self._answers[i] = chunks[k]
        self._asks.clear()
        self.rounds.append(len(ids))
        self._cv.notify_all()


def run_lockstep(
    specs: Sequence[TrialSpec],
    policies: Sequence[Sequence[object]],
    make_env: Callable[[], object],
    envs: list,
) -> tuple[list[ClosedLoopTrial], list[int]]:
    """Run ``specs`` together, one thread each; returns their trials in the order of
    ``specs`` and the sizes of the forwards run.

    Args:
        specs: the trials (none with a video).
        policies: ``policies[run][member]``, the worker's policies: a tool
            :class:`~egospeedup.policy.policy.Policy` is forked per trial and its plans
            batched with those of the other trials of the same policy; any other policy
            object must be one per trial (it is used as it is, one trial at a time).
        make_env: builds one more simulation where ``envs`` holds too few.
        envs: the worker's simulations, reused from batch to batch (grown in place).

    Raises:
        whatever a trial raised (the other trials are stopped at their next plan).
    """
    from egospeedup.policy.policy import Policy

    while len(envs) < len(specs):
        envs.append(make_env())
    groups: dict[tuple[int, int], list[int]] = {}
    for i, spec in enumerate(specs):
        groups.setdefault((spec.run, spec.member), []).append(i)
    samplers = {key: BatchSampler(len(idx)) for key, idx in groups.items()}
    forks: list[object] = []
    for i, spec in enumerate(specs):
        base = policies[spec.run][spec.member]
        if isinstance(base, Policy):
            twin = base.fork(samplers[(spec.run, spec.member)])
            twin.trial = i
        elif len(groups[(spec.run, spec.member)]) > 1:
            raise ValueError(
                "a policy that is not the tool's runs one trial at a time; lockstep needs "
                "one policy object per trial or the tool's Policy"
            )
        else:
            twin = base
        forks.append(twin)
    results: list[ClosedLoopTrial | None] = [None] * len(specs)
    errors: list[BaseException] = []

    def one(i: int) -> None:
        spec = specs[i]
        try:
            results[i] = rollout(forks[i], envs[i], spec)
        except BaseException as exc:
            errors.append(exc)
        finally:
            samplers[(spec.run, spec.member)].leave()

    threads = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(len(specs))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    if errors:
        first = next((e for e in errors if not isinstance(e, RuntimeError)), errors[0])
        raise first
    rounds = [n for s in samplers.values() for n in s.rounds]
    return [r for r in results if r is not None], rounds
