"""A trained policy: the one object that owns inference.

:class:`Policy` loads a run directory (through :mod:`egospeedup.policy.checkpoint`, never
the training module) and owns everything between an observation and an executed action:
the observation history, normalisation, the relative joint frame, flow sampling, the
queue of actions still to execute from the last chunk, and the decoding of the gripper
command. A control loop only calls :meth:`Policy.reset` at the start of a trial and
:meth:`Policy.act` once per control step (LeRobot's ``select_action`` pattern).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from egospeedup.errors import UsageError
from egospeedup.execution import ExecTempo, Executor, GripperDecoder, PhaseSchema
from egospeedup.policy.checkpoint import build_model, chunk_base, load_checkpoint
from egospeedup.policy.flow import sample
from egospeedup.policy.network import TracedVelocity
from egospeedup.policy.normalizer import MinMax

__all__ = ["GripperDecoder", "Policy"]


class Policy:
    """The EMA network of a run with its normalisers, behind an execution loop.

    The network, its normalisers and the relative joint frame predict a chunk
    (:meth:`predict`); an :class:`egospeedup.execution.Executor` owns the rest, exactly
    as it would for any other policy: the observation history, the queue of actions still
    to execute, the execution tempo and the gripper's decoding.

    Args:
        run_dir: a run directory from ``egospeedup train``.
        device: torch device for inference.
        flow_steps: Euler steps of the sampler (default: the run's ``flow_steps``).
        action_steps: actions executed from each predicted chunk before re-planning
            (1 <= n <= H; default: 8, or H if shorter).
        gripper: decode the gripper command with hysteresis (None: pass it through).
        seed: seeds the sampling noise (also settable per trial in :meth:`reset`).
        exec_tempo: execute the chunks faster (:mod:`egospeedup.execution`): at each
            re-plan the predicted chunk is resampled by Eq. (2) at the tempo of the
            current phase and ``entries_per_plan(v, action_steps, H)`` of its entries are
            executed; the history is rebuilt as ``exec_tempo.history`` says. None (or
            tempo 1 with the default entries): the plain execution, bit for bit.
        ctrl_dt: the control period (s), for the ``substep`` history.
        schema: the phases and their start events, for a per-phase tempo (default: the
            paper's four-phase schema under the tempo's phase names, where it has four).
        object_key: the observation the schema's motion event reads (default: found).
    """

    def __init__(
        self,
        run_dir: str | Path,
        device: str = "cpu",
        flow_steps: int | None = None,
        action_steps: int | None = None,
        gripper: GripperDecoder | None = None,
        seed: int = 0,
        exec_tempo: ExecTempo | None = None,
        ctrl_dt: float = 0.1,
        schema: PhaseSchema | None = None,
        object_key: str | None = None,
    ) -> None:
        ck = load_checkpoint(run_dir, device)
        self.run_dir = Path(run_dir)
        self.cfg, self.meta = ck["config"], ck["meta"]
        self.device = torch.device(device)
        self.model = build_model(self.meta, self.cfg).to(self.device)
        self.model.load_state_dict(ck["ema"])
        self.model.eval()
        self._traced: dict = {}  # the traced forward, made at the first plan; forks share it
        self.obs_norm = MinMax.from_state(ck["obs_norm"]).to(self.device)
        self.act_norm = MinMax.from_state(ck["act_norm"]).to(self.device)
        self.flow_steps = flow_steps or self.cfg.flow_steps
        self.trained_steps = int(ck["step"])
        if action_steps is None:
            action_steps = min(8, self.horizon)
        if not 1 <= action_steps <= self.horizon:
            raise UsageError(
                f"--action-steps {action_steps} must be between 1 and the policy horizon "
                f"{self.horizon} of {run_dir}"
            )
        self.action_steps = action_steps
        self.gripper = gripper
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        if exec_tempo is not None and exec_tempo.is_identity:
            exec_tempo = None  # tempo 1: exactly the plain path
        if exec_tempo is not None and exec_tempo.history == "substep" and self.obs_steps > 2:
            raise UsageError(
                f"--exec-history substep rebuilds one observation back; {run_dir} conditions "
                f"on {self.obs_steps} (use --exec-history interpolated)"
            )
        if (
            schema is None
            and exec_tempo is not None
            and exec_tempo.per_phase
            and len(exec_tempo.phase_names) == 4
        ):
            schema = PhaseSchema.four_phase(exec_tempo.phase_names)
        self.exec_tempo = exec_tempo
        self.ctrl_dt = float(ctrl_dt)
        self.sampler = None  # a BatchSampler that batches this policy's plans with others'
        self._executor_args = {
            "horizon": self.horizon,
            "obs_steps": self.obs_steps,
            "plan_steps": action_steps,
            "tempo": exec_tempo,
            "schema": schema,
            "object_key": object_key,
            "gripper": gripper,
            "flatten": self.flatten,
            "ctrl_dt": self.ctrl_dt,
            "action_dim": self.action_dim,
        }
        self.executor = Executor(self._chunk, **self._executor_args)

    def fork(self, sampler=None) -> Policy:
        """Another policy of this network (shared, not copied): its own execution state
        (:class:`~egospeedup.execution.Executor`) and sampling generator, so it runs a
        trial of its own beside this one; with ``sampler``, its plans go to that batch
        sampler (:class:`egospeedup.eval.lockstep.BatchSampler`), which predicts many
        trials' chunks in one forward, each from its own trial's noise."""
        import copy

        twin = copy.copy(self)
        twin.generator = torch.Generator(device=self.device).manual_seed(0)
        twin.sampler = sampler
        twin._executor_args = {**self._executor_args, "flatten": twin.flatten}
        twin.executor = Executor(twin._chunk, **twin._executor_args)
        return twin

    # ---------------------------------------------------------------- properties
    @property
    def velocity(self) -> TracedVelocity:
        """The network's forward as the sampler runs it: traced at the first plan
        (:class:`~egospeedup.policy.network.TracedVelocity`, bit for bit the eager
        network, without Python's cost per operation), shared with this policy's forks."""
        if "net" not in self._traced:
            self._traced["net"] = TracedVelocity(
                self.model, self.horizon, self.action_dim, self.obs_steps, self.meta.obs_dim
            )
        return self._traced["net"]

    @property
    def obs_keys(self) -> list[str]:
        return list(self.meta.obs_keys)

    @property
    def horizon(self) -> int:
        return int(self.meta.horizon)

    @property
    def action_dim(self) -> int:
        return int(self.meta.action_dim)

    @property
    def obs_steps(self) -> int:
        return int(self.cfg.obs_steps)

    # ---------------------------------------------------------------- control loop
    def reset(self, seed: int | None = None) -> None:
        """Forget the history and the queued actions (start of a trial); reseed sampling."""
        self.executor.reset()
        if seed is not None:
            self.generator.manual_seed(seed)

    @property
    def phase(self) -> int | None:
        """The phase the execution tempo is following (per-phase tempo only)."""
        return self.executor.phase

    def observe_back(self) -> tuple[float, ...]:
        """Seconds before the next observation at which the policy also wants the state
        (the ``substep`` history, before a step after which it re-plans; else empty). The
        control loop passes them to the environment's ``step`` and the observations it
        made there to :meth:`act` as ``past``."""
        return self.executor.observe_back()

    def act(self, obs: dict[str, np.ndarray], past: dict | None = None) -> np.ndarray:
        """One action (A,) for the current observation dict (:meth:`Executor.step`).

        Appends ``obs`` to the history (the first observation of a trial fills it), and
        predicts a new chunk when the queue of actions from the last one is empty, of
        which the first ``action_steps`` are queued (at an execution tempo: the chunk
        resampled by Eq. 2, :func:`egospeedup.execution.exec_chunk`). ``past``: the
        observations :meth:`observe_back` asked for, by seconds back.
        """
        return self.executor.step(obs, past=past)

    # ---------------------------------------------------------------- chunks
    def _chunk(self, history: np.ndarray) -> np.ndarray:
        """The executor's chunk policy: :meth:`predict` (looked up at every plan), or,
        with a batch sampler, the same chunk from the sampler's batched forward (the
        noise drawn here, from this policy's generator, as :meth:`predict` draws it)."""
        if self.sampler is None:
            return self.predict(history)
        arr = self._history_array(history)
        noise = torch.randn((1, self.horizon, self.action_dim), generator=self.generator)
        return self.sampler.sample(self, arr, noise[0])

    def flatten(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """One observation dict -> the (D,) vector the network was trained on."""
        return np.concatenate(
            [np.asarray(obs[k], dtype=np.float32).reshape(-1) for k in self.obs_keys]
        )

    def _history_array(self, obs_history) -> np.ndarray:
        if (
            isinstance(obs_history, (list, tuple))
            and obs_history
            and isinstance(obs_history[0], dict)
        ):
            return np.stack([self.flatten(o) for o in obs_history])
        return np.asarray(obs_history, dtype=np.float32)

    def predict(self, obs_history, flow_steps: int | None = None) -> np.ndarray:
        """(S, D) array or list of S obs dicts -> (H, A) action chunk in original units."""
        arr = self._history_array(obs_history)
        if arr.shape != (self.obs_steps, self.meta.obs_dim):
            raise ValueError(
                f"obs_history has shape {arr.shape}; expected ({self.obs_steps}, {self.meta.obs_dim})"
            )
        return self.sample_chunks(arr[None], 1, flow_steps)[0, 0]

    @torch.inference_mode()
    def sample_chunks(
        self,
        histories: np.ndarray,
        n: int = 1,
        flow_steps: int | None = None,
        noise: torch.Tensor | None = None,
    ) -> np.ndarray:
        """``n`` sampled chunks for each of B observation histories, in one batch.

        Args:
            histories: (B, S, D) observation histories (unnormalised).
            n: samples per history.
            noise: (B * n, H, A) starting noise (default: drawn from the policy's
                generator).

        Returns:
            (B, n, H, A) action chunks in original units.
        """
        arr = np.asarray(histories, dtype=np.float32)
        if arr.ndim != 3 or arr.shape[1:] != (self.obs_steps, self.meta.obs_dim):
            raise ValueError(
                f"histories have shape {arr.shape}; expected (B, {self.obs_steps}, {self.meta.obs_dim})"
            )
        B = arr.shape[0]
        obs = self.obs_norm.encode(torch.from_numpy(arr).to(self.device), self.cfg.obs_clip)
        obs = obs.repeat_interleave(n, dim=0)
        x = sample(
            self.velocity,
            obs,
            self.horizon,
            self.action_dim,
            flow_steps or self.flow_steps,
            self.generator,
            noise,
        )
        chunks = self.act_norm.decode(x).cpu().numpy().reshape(B, n, self.horizon, -1)
        base = chunk_base(arr[:, -1], self.meta.relative, self.action_dim)
        return chunks + base[:, None, None, :]
