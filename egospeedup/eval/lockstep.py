"""Many closed-loop trials at once: one simulation each, one batched forward for the plans.

``eval --lockstep N`` runs a worker's trials N at a time, each in its own thread with its
own simulation (:class:`egospeedup.sim.env.UR5eEnv`) and its own fork of the policy
(:meth:`egospeedup.policy.policy.Policy.fork`: its execution state and sampling
generator). The trial loop is :func:`egospeedup.eval.rollout.rollout`, unchanged. When a
trial needs a plan it draws its noise from its own generator, exactly as it would alone,
and hands its observation history to the batch's :class:`BatchSampler`; once every trial
still running is waiting for a plan, the sampler predicts all their chunks in one
forward per network and each trial goes on. So the network runs once per round of plans
instead of once per trial. Only one trial's thread runs at a time (the turn passes at
each plan): threads that ran side by side would contend for the interpreter at every
physics step, which measured slower than one trial at a time.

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
    """The trials of one batch, run one at a time, and their plans, a round at a time.

    Each trial runs in a thread, but only the one holding the turn runs (no two
    simulations contend for the interpreter): a trial runs until it needs a plan
    (:meth:`sample`) or ends (:meth:`leave`), then hands the turn to the next trial that
    can go on. When every trial still running waits for a plan, one forward per network
    predicts all of their chunks (:meth:`egospeedup.policy.policy.Policy.sample_chunks`
    with each trial's own noise, in the order of the trials' indices) and the trials go
    on in turn.

    Args:
        trials: the number of trials (indices 0 .. trials - 1).

    Attributes:
        rounds: the size of every forward run (for the benchmark).
    """

    def __init__(self, trials: int) -> None:
        self._turn = [threading.Event() for _ in range(trials)]
        self._state = ["ready"] * trials  # ready, waiting (for a plan) or done
        self._asks: dict[int, tuple[object, np.ndarray, torch.Tensor]] = {}
        self._answers: dict[int, np.ndarray] = {}
        self._error: BaseException | None = None
        self.rounds: list[int] = []

    @property
    def error(self) -> BaseException | None:
        """What stopped the batch: the first trial's or forward's exception."""
        return self._error

    def start(self) -> None:
        """Give the first trial the turn (the threads wait in :meth:`wait_turn`)."""
        self._pass(-1)

    def wait_turn(self, trial: int) -> None:
        """Block until ``trial`` holds the turn."""
        self._turn[trial].wait()
        self._turn[trial].clear()

    def sample(self, policy, history: np.ndarray, noise: torch.Tensor) -> np.ndarray:
        """The (H, A) chunk of ``policy`` (a fork with ``trial`` set) for its (S, D)
        history, from its (H, A) ``noise``; the turn passes on meanwhile."""
        tid = policy.trial
        self._asks[tid] = (policy, history, noise)
        self._state[tid] = "waiting"
        self._pass(tid)
        self.wait_turn(tid)
        if tid not in self._answers:
            raise RuntimeError("another trial of the batch failed") from self._error
        return self._answers.pop(tid)

    def leave(self, trial: int, error: BaseException | None = None) -> None:
        """``trial`` has ended (or failed with ``error``): the turn passes on."""
        self._state[trial] = "done"
        if error is not None and self._error is None:
            self._error = error
        self._pass(trial)

    def _pass(self, trial: int) -> None:
        """Hand the turn to the next trial after ``trial`` that can run; where none can,
        run the round's forwards first."""
        nxt = self._next_ready(trial)
        if nxt is None and self._asks:
            self._run()
            nxt = self._next_ready(-1)
        if nxt is not None:
            self._turn[nxt].set()

    def _next_ready(self, trial: int) -> int | None:
        n = len(self._state)
        for k in range(1, n + 1):
            j = (trial + k) % n
            if self._state[j] == "ready":
                return j
        return None

    def _run(self) -> None:
        """One forward per network for every waiting trial; they are ready again."""
        ids = sorted(self._asks)
        if self._error is None:
            by_net: dict[int, list[int]] = {}
            for i in ids:
                by_net.setdefault(id(self._asks[i][0].model), []).append(i)
            try:
                for group in by_net.values():
                    first = self._asks[group[0]][0]
                    hist = np.stack([self._asks[i][1] for i in group])
                    noise = torch.stack([self._asks[i][2] for i in group])
                    chunks = first.sample_chunks(hist, 1, None, noise)[:, 0]
                    for k, i in enumerate(group):
                        self._answers[i] = chunks[k]
                    self.rounds.append(len(group))
            except BaseException as exc:  # every waiting trial raises it in its thread
                self._error = exc
                self._answers.clear()
        for i in ids:
            self._state[i] = "ready"
        self._asks.clear()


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
    sampler = BatchSampler(len(specs))
    count: dict[tuple[int, int], int] = {}
    for spec in specs:
        count[(spec.run, spec.member)] = count.get((spec.run, spec.member), 0) + 1
    forks: list[object] = []
    for i, spec in enumerate(specs):
        base = policies[spec.run][spec.member]
        if isinstance(base, Policy):
            twin = base.fork(sampler)
            twin.trial = i
        elif count[(spec.run, spec.member)] > 1:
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
        sampler.wait_turn(i)
        err = None
        try:
            results[i] = rollout(forks[i], envs[i], specs[i])
        except BaseException as exc:
            err = exc
            errors.append(exc)
        finally:
            sampler.leave(i, err)

    threads = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(len(specs))]
    for t in threads:
        t.start()
    sampler.start()
    for t in threads:
        t.join()
    if errors:
        raise sampler.error or errors[0]
    return [r for r in results if r is not None], sampler.rounds
