"""Lockstep evaluation (`eval --lockstep N`): trials side by side, one batched forward per
round of plans; each trial's outcome is its own (tested exactly with a row-wise chunk
function, where no batched product can round differently)."""

from __future__ import annotations

import dataclasses
import threading
from pathlib import Path

import numpy as np
import pytest
import torch

from egospeedup.eval.lockstep import BatchSampler

NOMINAL = Path(__file__).resolve().parents[1] / "data" / "policies" / "paper" / "block" / "nominal"


class _Rowwise:
    """A stand-in network output: each row's chunk is a function of its own history and
    noise only (the batch cannot change a row)."""

    horizon, action_dim = 4, 2

    def __init__(self):
        self.calls = []

    def sample_chunks(self, hist, n, flow_steps, noise):
        self.calls.append(len(hist))
        out = hist[:, -1, 0][:, None, None] + noise.numpy()
        return out.reshape(len(hist), 1, self.horizon, self.action_dim)


def _run(sampler, body, n):
    threads = []
    for i in range(n):

        def one(i=i):
            sampler.wait_turn(i)
            err = None
            try:
                body(i)
            except Exception as exc:
                err = exc
            finally:
                sampler.leave(i, err)

        threads.append(threading.Thread(target=one))
    for t in threads:
        t.start()
    sampler.start()
    for t in threads:
        t.join(timeout=10)
    assert not any(t.is_alive() for t in threads)


def test_a_round_waits_for_every_live_trial_and_a_trial_that_leaves():
    net = _Rowwise()
    sampler = BatchSampler(3)
    got, order = {}, []
    plans = {0: 2, 1: 3, 2: 1}

    def body(i):
        me = type("Fork", (), {"trial": i, "model": net, "sample_chunks": net.sample_chunks})()
        for k in range(plans[i]):
            order.append(i)  # only the trial holding the turn runs
            noise = torch.full((4, 2), float(10 * i + k))
            got[(i, k)] = sampler.sample(me, np.full((2, 3), float(i)), noise)

    _run(sampler, body, 3)
    assert sampler.rounds == [3, 2, 1]  # every live trial once per round; finished ones leave
    assert order == [0, 1, 2, 0, 1, 1]
    for (i, k), chunk in got.items():
        np.testing.assert_array_equal(chunk, i + np.full((4, 2), 10.0 * i + k))


def test_a_failing_forward_stops_every_waiting_trial():
    class Broken:
        model = None

        def sample_chunks(self, *a):
            raise ValueError("boom")

    sampler = BatchSampler(2)
    errors = []

    def body(i):
        me = Broken()
        me.trial = i
        try:
            sampler.sample(me, np.zeros((2, 3)), torch.zeros(4, 2))
        except Exception as exc:
            errors.append(type(exc).__name__)

    _run(sampler, body, 2)
    assert sorted(errors) == ["RuntimeError", "RuntimeError"]
    assert isinstance(sampler._error, ValueError)


@pytest.mark.skipif(not NOMINAL.is_dir(), reason="the shipped Block policies")
def test_lockstep_gives_each_trial_its_own_outcome(monkeypatch):
    """Block, the shipped Nominal policies' shapes, with the network replaced by a
    row-wise function of each trial's history and noise: lockstep 1 and lockstep 6
    (two workers' worth of batches, two training seeds) give the same trials, step for
    step; the forwards ran in rounds of several trials."""
    from egospeedup.eval import runner
    from egospeedup.policy.policy import Policy

    def rowwise(self, histories, n=1, flow_steps=None, noise=None):
        arr = np.asarray(histories, dtype=np.float32)
        B = len(arr)
        if noise is None:
            noise = torch.randn((B, self.horizon, self.action_dim), generator=self.generator)
        q = arr[:, -1, None, :]  # the newest observation (any row-wise function would do)
        out = np.zeros((B, self.horizon, self.action_dim), dtype=np.float32)
        out[..., :6] = q[..., 6:12] + 0.02 * noise.numpy()[..., :6]
        out[..., 6] = noise.numpy()[..., 6] > 0
        return out[:, None]

    monkeypatch.setattr(Policy, "sample_chunks", rowwise)
    rounds = []
    real = runner._Worker.run_batch

    def spy(self, specs):
        out = real(self, specs)
        rounds.extend(self.rounds)
        self.rounds.clear()
        return out

    monkeypatch.setattr(runner._Worker, "run_batch", spy)
    runs = [str(NOMINAL)]

    def trials(n):
        cfg = runner.EvalConfig("block", trials=3, lockstep=n, action_steps=8)
        cfg = dataclasses.replace(cfg)
        rec = runner.evaluate_runs(runs, cfg)
        keep = ("config", "member", "seed", "success", "time", "failure", "steps", "grasp")
        return [{k: t[k] for k in keep} for t in rec["trials"]]

    alone, together = trials(1), trials(6)
    assert together == alone and len(alone) == 6
    assert max(rounds) == 3  # three trials of each training seed's policy per round
