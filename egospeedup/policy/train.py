"""`egospeedup train`: fit the flow-matching chunk policy to (retimed) robot files.

Several policies train **in one process** as an ensemble: K members (training seeds,
and datasets whose observation and action sizes match), their weights stacked along a
leading dimension and run together with ``torch.func.vmap``, so the small network's
per-step dispatch cost is paid once for all K. Each member is exactly a lone run: its
own data split, initialisation (``torch.manual_seed(seed)``), normalisers, and one
``torch.Generator`` of its own that draws its batches and noise in the same order as a
lone run; its gradient is clipped on its own, and AdamW and the EMA are elementwise, so
the members differ from lone runs only by floating-point reassociation.

Each member writes a complete run directory (see :mod:`egospeedup.policy.checkpoint`):
``config.json``, ``checkpoint.pt`` (written atomically every ``checkpoint_every`` steps
and at the end), ``train_log.csv`` (step, loss, val_loss, lr, samples_per_s) and
``loss.png``. ``resume=True`` continues from the checkpoints and gives the same result
as an uninterrupted run; Ctrl-C, or SIGTERM (``kill``, a scheduler's time limit), saves
every member and stops cleanly.
"""

from __future__ import annotations

import copy
import json
import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from egospeedup.atomic import atomic_output
from egospeedup.errors import InputError, UsageError
from egospeedup.policy.checkpoint import (
    CHECKPOINT,
    CONFIG,
    RunMeta,
    build_model,
    checkpoint_step,
    chunk_base,
    relative_frame,
)
from egospeedup.policy.config import RELATIVE_KEY, TrainConfig
from egospeedup.policy.dataset import ChunkData, load_chunk_data, spaced_history
from egospeedup.policy.flow import consistency_count, draw_noise, flow_loss, masked_mse
from egospeedup.policy.loop import run_loop
from egospeedup.policy.network import count_parameters, ensemble_linear, mlp_forward
from egospeedup.policy.normalizer import MinMax
from egospeedup.policy.runlog import (
    TrainResult,
    learning_rate,
)
from egospeedup.policy.runlog import read_log as _read_log
from egospeedup.policy.targets import TEMPO_PROFILE, Targets, targets_for, write_tempo_profile
from egospeedup.provenance import file_record, run_record, sha256_file, to_json

RESUMABLE = ("steps", "device", "threads", "checkpoint_every", "log_every")
"""TrainConfig fields that may differ on --resume (the rest define the run)."""


@contextmanager
def sigterm_interrupts(forward: bool = False) -> Iterator[None]:
    """Within the block, SIGTERM stops training as Ctrl-C does (checkpoints saved).

    A background run (``nohup``, a job scheduler, ``timeout``) is ended with SIGTERM, which
    by default kills the process where it stands and loses the steps since the last
    checkpoint. The handler raises :class:`KeyboardInterrupt` once (the training loop saves
    on it); further SIGTERMs are ignored while it saves (``kill -9`` still ends it), so a
    signal sent to the whole process group cannot kill a worker half-way through its save.
    With ``forward``, the signal is passed on to this process's worker processes first (the
    ``--jobs`` workers), which save their members in the same way. Only the main thread can
    set handlers; elsewhere the block runs unchanged. The previous handler is restored on
    leaving the block.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)

    def handler(signum: int, frame: object) -> None:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if forward:
            import multiprocessing as mp

            for child in mp.active_children():
                os.kill(child.pid, signal.SIGTERM)
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise UsageError("--device cuda but no CUDA device is available; use --device cpu or auto")
    if name not in ("cpu", "cuda"):
        raise UsageError(f"unknown device {name!r}; expected auto, cpu or cuda")
    return torch.device(name)


@dataclass(frozen=True)
class MemberSpec:
    """One policy of a training process: its data, run directory and config (own seed).

    ``explicit``: the config fields the caller set (the CLI passes the options given on
    the command line); on ``--resume`` only those are checked against the saved run. None
    (a library call): every field is the caller's and is checked."""

    data_path: Path
    run_dir: Path
    cfg: TrainConfig
    explicit: frozenset[str] | None = None


class _Tensors:
    """One split of the dataset on the device: the normalised observations and histories,
    and the targets of the run's method family (:meth:`Targets.attach`)."""

    def __init__(
        self,
        data: ChunkData,
        idx: np.ndarray,
        obs_n: MinMax,
        act_n: MinMax,
        device: torch.device,
        rel: dict | None,
        targets: Targets,
        obs_clip: float = 0.0,
        obs_interp: str | None = None,
    ) -> None:
        self.obs = obs_n.encode(torch.from_numpy(data.obs).to(device), obs_clip)
        self.rel, self.obs_scale, self.act_scale = rel, obs_n.scale, act_n.scale
        self.hist = torch.from_numpy(data.history[idx]).to(device)
        self.interp, self.obs_steps = obs_interp, data.history.shape[1]
        self.first = data.episode_first[idx]
        if obs_interp is not None and not targets.draws_tempo:  # the file's tempo, fixed
            i0, i1, w = spaced_history(idx, self.first, data.tempo[idx], self.obs_steps, obs_interp)
            self.spaced = tuple(torch.from_numpy(a).to(device) for a in (i0, i1, w))
        base = chunk_base(data.obs[idx], rel, data.action_dim)[:, None, :]
        self.src = targets.attach(data, idx, base, act_n, device)

    def __len__(self) -> int:
        return len(self.hist)

    def batch(
        self, rows: torch.Tensor, noise: float = 0.0, generator: torch.Generator | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(chunks, obs history, mask) of ``rows``; with ``noise`` > 0 the observed joint
        positions are perturbed by eps ~ N(0, noise^2) (the same at every history step) and
        the relative targets by -eps, i.e. the demonstrated absolute targets are kept."""
        x1, valid, tempo = self.src.draw(rows, generator)
        obs = self._history(rows, tempo)
        if noise > 0 and self.rel is not None:
            o, d = self.rel["offset"], self.rel["dims"]
            eps = noise * torch.randn((len(rows), d), generator=generator, device=x1.device)
            obs = obs.clone()
            obs[:, :, o : o + d] += (2.0 * eps / self.obs_scale[o : o + d])[:, None, :]
            x1 = x1.clone()
            x1[:, :, :d] -= (2.0 * eps / self.act_scale[:d])[:, None, :]
        return x1, obs, valid

    def _history(self, rows: torch.Tensor, tempo: torch.Tensor | None) -> torch.Tensor:
        """(B, S, D) normalised observation histories of ``rows``: consecutive steps, or
        with ``--obs-spacing tempo`` spaced by each sample's tempo (the file's, or the
        family's draw ``tempo``), see :func:`egospeedup.policy.dataset.spaced_history`."""
        if self.interp is None:
            return self.obs[self.hist[rows]]
        if tempo is None:
            i0, i1, w = (a[rows] for a in self.spaced)
        else:
            r = rows.cpu().numpy()
            step = self.hist[rows, -1].cpu().numpy()
            parts = spaced_history(
                step, self.first[r], tempo.cpu().numpy(), self.obs_steps, self.interp
            )
            i0, i1, w = (torch.from_numpy(a).to(rows.device) for a in parts)
        o0 = self.obs[i0]
        if self.interp == "round":
            return o0
        w = w.to(o0.dtype)[..., None]
        return o0 * (1 - w) + self.obs[i1] * w


class _Member:
    """Everything one policy of the ensemble owns apart from its (stacked) weights."""

    def __init__(self, spec: MemberSpec, data: ChunkData, data_hash: str, device: torch.device):
        cfg = spec.cfg
        self.spec, self.cfg, self.run_dir = spec, cfg, spec.run_dir
        self.ckpt_path = spec.run_dir / CHECKPOINT
        train_idx, val_idx = data.split(cfg.valid_fraction, cfg.seed)
        if len(train_idx) == 0:
            raise InputError(spec.data_path, "", "no training samples after the validation split")
        self.meta = RunMeta(
            obs_keys=tuple(data.obs_keys),
            obs_dims=tuple(data.obs_dims),
            obs_dim=int(data.obs.shape[1]),
            action_dim=data.action_dim,
            horizon=data.horizon,
            retimed=data.retimed,
            episodes=len(data.episodes),
            train_samples=len(train_idx),
            valid_samples=len(val_idx),
            relative=relative_frame(
                data.obs_keys,
                data.obs_dims,
                data.action_dim,
                cfg.relative_to,
                required=cfg.relative_to != RELATIVE_KEY,
            ),
        )
        self.data_record = file_record(spec.data_path, sha256=data_hash)
        # seeding: the initialisation from the global seed, everything after from gen
        torch.manual_seed(cfg.seed)
        self.gen = torch.Generator(device=device).manual_seed(cfg.seed)
        rel = self.meta.relative
        steps_obs = torch.from_numpy(np.unique(data.history[train_idx]))
        self.obs_n = MinMax.fit(torch.from_numpy(data.obs)[steps_obs])
        self.targets = targets_for(cfg)
        self.targets.check_data(data, spec.data_path)
        base = chunk_base(data.obs[train_idx], rel, data.action_dim)[:, None, :]
        targets, valid = self.targets.fit_targets(data, train_idx, base)
        self.profile = self.targets.tempo_profile(data)
        self.act_n = MinMax.fit(torch.from_numpy(targets[valid]))
        self.model = build_model(self.meta, cfg).to(device)
        self.torch_rng = torch.get_rng_state()
        self.step = 0
        self.log_rows: list[list] = []
        self.data, self.train_idx, self.val_idx = data, train_idx, val_idx
        self.device = device

    def load(self) -> dict:
        ck = torch.load(self.ckpt_path, map_location=self.device, weights_only=True)
        if "optimizer" not in ck:
            raise UsageError(
                f"{self.ckpt_path} is a policy exported for inference only (no optimiser "
                "state); it cannot be resumed"
            )
        self.gen.set_state(
            ck["generator"].to(self.gen.get_state().device)
            if self.device.type == "cpu"
            else ck["generator"]
        )
        self.torch_rng = ck["torch_rng"]
        self.obs_n, self.act_n = (
            MinMax.from_state(ck["obs_norm"]),
            MinMax.from_state(ck["act_norm"]),
        )
        self.step = int(ck["step"])
        self.log_rows = _read_log(self.run_dir / "train_log.csv", self.step)
        return ck

    def state(self) -> dict:
        """What every method's checkpoint holds of this member besides its weights."""
        return {
            "generator": self.gen.get_state(),
            "torch_rng": self.torch_rng,
            "step": self.step,
            "obs_norm": self.obs_n.state(),
            "act_norm": self.act_n.state(),
            "config": json.dumps(self.cfg.to_dict()),
            "meta": json.dumps(self.meta.to_dict()),
        }

    def tensors(self) -> None:
        o, a = self.obs_n.to(self.device), self.act_n.to(self.device)
        rel, t, clip = self.meta.relative, self.targets, self.cfg.obs_clip
        sp = self.cfg.obs_interp if self.cfg.obs_spacing == "tempo" else None
        self.tr = _Tensors(self.data, self.train_idx, o, a, self.device, rel, t, clip, sp)
        self.va = (
            _Tensors(self.data, self.val_idx, o, a, self.device, rel, t, clip, sp)
            if len(self.val_idx)
            else None
        )
        del self.data  # the tensors hold what training needs

    def write_config(self, group: list[str], parameters: int) -> None:
        cfg = self.cfg
        config = {
            "train": cfg.to_dict(),
            "model": {**self.meta.to_dict(), "parameters": parameters, "device": str(self.device)},
            "data": self.data_record,
            "trained_with": group,
            "provenance": run_record("train", cfg.to_dict(), {"data": self.data_record}),
        }
        self.run_dir.mkdir(parents=True, exist_ok=True)
        with atomic_output(self.run_dir / CONFIG) as tmp:
            tmp.write_text(to_json(config) + "\n")
        if self.profile is not None:  # the tempo it trains at, for report's figure
            write_tempo_profile(self.run_dir / TEMPO_PROFILE, self.profile)


def _check_specs(specs: list[MemberSpec], resume: bool) -> list[MemberSpec]:
    """Validate a group once: shared schedule, distinct run folders, resume rules."""
    if not specs:
        raise UsageError("nothing to train")
    for s in specs:
        for p in (s.run_dir, *s.run_dir.parents):
            if p.is_file():
                raise UsageError(f"-o {p} is a file; a run goes into a folder")
    first = specs[0].cfg
    for s in specs:
        s.cfg.check()
    dirs = [s.run_dir.resolve() for s in specs]
    if len(set(dirs)) < len(dirs):
        raise UsageError("two policies of this command would write the same run folder")
    shared = [f for f in first.to_dict() if f != "seed"]
    for s in specs[1:]:
        a, b = first.to_dict(), s.cfg.to_dict()
        diff = [f for f in shared if a[f] != b[f]]
        if diff:
            raise UsageError(f"policies trained together must share {', '.join(diff)}")
    out = []
    for s in specs:
        ck = s.run_dir / CHECKPOINT
        if resume:
            if not ck.is_file():
                raise UsageError(f"--resume but {ck} does not exist")
            saved_all = json.loads((s.run_dir / CONFIG).read_text())
            saved = TrainConfig.from_dict(saved_all["train"])
            given = s.cfg.to_dict()
            changed = [
                f
                for f, v in saved.to_dict().items()
                if f not in RESUMABLE and f != "seed" and given.get(f) != v and _explicit(s, f)
            ]
            if changed:
                raise UsageError(
                    f"--resume cannot change {', '.join('--' + c.replace('_', '-') for c in changed)} "
                    f"of {s.run_dir} (it was trained with "
                    + ", ".join(f"{c}={saved.to_dict()[c]}" for c in changed)
                    + "); start a new run instead"
                )
            trained = checkpoint_step(ck)
            if s.cfg.steps < trained:
                raise UsageError(
                    f"--resume --steps {s.cfg.steps}: {s.run_dir} has already trained "
                    f"{trained} steps; give more steps to continue"
                )
            if s.cfg.steps == trained:
                raise UsageError(
                    f"{s.run_dir} has already trained its {trained} steps; give --steps "
                    f"above {trained} to continue"
                )
            kw = {f: getattr(s.cfg, f) for f in RESUMABLE}
            out.append(replace(s, cfg=replace(saved, **kw)))
        else:
            if ck.exists():
                raise UsageError(
                    f"{s.run_dir} already holds a run; pass --resume to continue it or choose "
                    "another folder"
                )
            out.append(s)
    return out


def _explicit(spec: MemberSpec, field: str) -> bool:
    """Whether ``field`` of a resumed member was set by the caller: named in
    ``spec.explicit`` (the CLI: the options given on its command line), or, for a library
    call without it, every field (the config given is the run's)."""
    return spec.explicit is None or field in spec.explicit


def train(
    data_path: str | Path,
    run_dir: str | Path,
    cfg: TrainConfig,
    *,
    resume: bool = False,
    progress: bool = False,
    stop_after: int | None = None,
) -> TrainResult:
    """Train (or resume) one policy. ``stop_after`` ends this call early at that step (tests)."""
    spec = MemberSpec(Path(data_path), Path(run_dir), cfg)
    return train_group([spec], resume=resume, progress=progress, stop_after=stop_after)[0]


def train_jobs(
    specs: list[MemberSpec],
    jobs: int,
    *,
    resume: bool = False,
    progress: bool = False,
) -> list[TrainResult]:
    """Train the policies of ``specs`` split over ``jobs`` processes side by side.

    Each process trains its share as one :func:`train_group` ensemble with
    ``max(1, threads // jobs)`` torch threads; the members are the same runs as in one
    group (each is what a lone run with its seed is), so only the wall time changes. On a
    small CPU, 1-thread processes side by side outrun one process with several threads
    (measured: ``bench/bench_train.py``). Results come back in the order of ``specs``.
    """
    specs = [replace(s, data_path=Path(s.data_path), run_dir=Path(s.run_dir)) for s in specs]
    jobs = max(1, min(jobs, len(specs)))
    if jobs == 1:
        return train_group(specs, resume=resume, progress=progress)
    _check_specs(specs, resume)  # refuse before any process starts
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    threads = max(1, specs[0].cfg.threads // jobs)
    parts = [
        [replace(s, cfg=replace(s.cfg, threads=threads)) for s in specs[j::jobs]]
        for j in range(jobs)
    ]
    with (
        sigterm_interrupts(forward=True),
        ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool,
    ):
        futures = [
            pool.submit(_train_part, part, resume, progress and j == 0)
            for j, part in enumerate(parts)
        ]
        try:
            done = [f.result() for f in futures]
        except KeyboardInterrupt:  # the workers got the signal too: let them save
            done = [f.result() for f in futures]
    by_dir = {r.run_dir: r for part in done for r in part}
    return [by_dir[s.run_dir] for s in specs]


def _train_part(specs: list[MemberSpec], resume: bool, progress: bool) -> list[TrainResult]:
    """One process of :func:`train_jobs`."""
    return train_group(specs, resume=resume, progress=progress)


def train_group(
    specs: list[MemberSpec],
    *,
    resume: bool = False,
    progress: bool = False,
    stop_after: int | None = None,
) -> list[TrainResult]:
    """Train (or resume) several policies in one process, as one vmapped ensemble.

    Every member shares the schedule (steps, batch size, model, optimiser settings) and
    differs in seed and data; datasets must have the same observation size, action size
    and horizon. Each member is what a lone run with its seed would be (module docstring).

    Raises:
        UsageError: mismatched configs or shapes, an existing run without --resume, a
            resume that cannot continue.
        InputError: unreadable data.
    """
    with sigterm_interrupts():
        return _train_group(specs, resume=resume, progress=progress, stop_after=stop_after)


def _train_group(
    specs: list[MemberSpec], *, resume: bool, progress: bool, stop_after: int | None
) -> list[TrainResult]:
    """The body of :func:`train_group`."""
    specs = _check_specs(
        [replace(s, data_path=Path(s.data_path), run_dir=Path(s.run_dir)) for s in specs], resume
    )
    cfg = specs[0].cfg
    device = resolve_device(cfg.device)
    torch.set_num_threads(max(1, cfg.threads))

    cache: dict[Path, tuple[ChunkData, str]] = {}
    members = []
    for s in specs:
        key = s.data_path.resolve()
        if key not in cache:
            cache[key] = (
                load_chunk_data(s.data_path, cfg.obs_keys or None, cfg.obs_steps, cfg.horizon),
                sha256_file(s.data_path),  # each file is read once for its hash
            )
        data, digest = cache[key]
        members.append(_Member(s, data, digest, device))
    m0 = members[0].meta
    for m in members[1:]:
        if (m.meta.obs_dim, m.meta.action_dim, m.meta.horizon) != (
            m0.obs_dim,
            m0.action_dim,
            m0.horizon,
        ) or m.meta.obs_keys != m0.obs_keys:
            raise UsageError(
                f"{m.spec.data_path} and {members[0].spec.data_path} differ in observation keys, "
                "action size or horizon; train them in separate commands"
            )
    cache.clear()
    K = len(members)

    models = [m.model for m in members]
    emas = [copy.deepcopy(m.model) for m in members]
    cks: list[dict | None] = [None] * K
    if resume:
        for k, (m, model, ema) in enumerate(zip(members, models, emas)):
            ck = cks[k] = m.load()
            if ck["meta"] and RunMeta.from_dict(json.loads(ck["meta"])) != m.meta:
                raise InputError(m.spec.data_path, "", f"does not match the data of {m.run_dir}")
            saved = json.loads((m.run_dir / CONFIG).read_text())
            if saved["data"]["sha256"] != m.data_record["sha256"]:
                raise InputError(
                    m.spec.data_path,
                    "",
                    f"is not the file {m.run_dir} was trained on (its hash differs); resume with "
                    f"{saved['data'].get('path', 'that file')}",
                )
            model.load_state_dict(ck["model"])
            ema.load_state_dict(ck["ema"])
        if len({m.step for m in members}) > 1:
            raise UsageError("runs resumed together must have stopped at the same step")
    for m in members:
        m.tensors()
    own = members[0].targets.objective()  # a family's own objective (AutoSpeed's)
    if own is not None:
        results = []
        for m, model, ema, ck in zip(members, models, emas, cks):
            obj = own(m, model, ema, ck)
            results += run_loop(
                obj, cfg, ck and ck["optimizer"], progress=progress, stop_after=stop_after
            )
        return results
    obj = _FlowObjective(members, models, emas, device)
    del models, emas
    state = _stack_optimizer([ck["optimizer"] for ck in cks]) if resume else None
    return run_loop(obj, cfg, state, progress=progress, stop_after=stop_after)


class _FlowObjective:
    """The flow-matching loss (with the consistency term) on each member's targets: the
    retimed file's chunks, the plain chunks, or SpeedAug's drawn tempo. The K members'
    weights are stacked and run as one ensemble (module docstring)."""

    def __init__(self, members: list[_Member], models, emas, device: torch.device) -> None:
        from torch.func import functional_call, stack_module_state, vmap

        cfg = members[0].cfg
        self.members, self.cfg, self.device = members, cfg, device
        K = len(members)
        params, _ = stack_module_state(models)
        ema_params, _ = stack_module_state(emas)
        ema_params = {k: v.detach() for k, v in ema_params.items()}
        self.names = names = list(params)
        self.stacked, self.ema_stacked = params, ema_params
        template = copy.deepcopy(models[0]).to("meta")
        self.n_params = count_parameters(models[0])

        def call(p, x, t, o):
            return functional_call(template, p, (x, t, o))

        if cfg.backbone == "mlp":  # K networks as one batched matmul per layer

            def ensemble(p):
                return lambda x, t, o: mlp_forward(
                    p, x, t, o, cfg.mlp_layers, template.t_dim, ensemble_linear
                )

        elif K == 1:  # one module: call it directly on member 0's weights (no vmap overhead)

            def ensemble(p):
                return lambda x, t, o: call({n: v[0] for n, v in p.items()}, x[0], t[0], o[0])[None]

        else:  # any module: torch.func.vmap over the stacked weights
            vcall = vmap(call)

            def ensemble(p):
                return lambda x, t, o: vcall(p, x, t, o)

        self.call = call
        self.net, self.ema_net = ensemble(params), ensemble(ema_params)
        self.params = [params[n] for n in names]
        self.ema_pairs = [(ema_params[n], params[n]) for n in names]
        self.fused = True  # one pass over the weights per step (measured: bench/bench_train.py)
        self.desc = "train" if K == 1 else f"train x{K}"
        self.n_c = consistency_count(cfg.batch_size, cfg.consistency_fraction)
        m0 = members[0].meta
        self.shape = (cfg.batch_size, m0.horizon, m0.action_dim)
        self.autocast = torch.autocast(
            device.type, dtype=torch.bfloat16, enabled=cfg.precision == "bf16"
        )  # the passes only: parameters, optimiser, EMA and the loss stay float32

    def loss(self, step: int) -> torch.Tensor:
        cfg, dev = self.cfg, self.device
        xs, os_, ms, x0s, ts, tcs = [], [], [], [], [], []
        for m in self.members:  # each member draws what a lone run draws, in that order
            rows = torch.randint(len(m.tr), (cfg.batch_size,), generator=m.gen, device=dev)
            x1, obs, mask = m.tr.batch(rows, cfg.joint_noise, m.gen)
            x0, t, tc = draw_noise(self.shape, self.n_c, cfg.consistency_dt, m.gen, dev)
            xs.append(x1), os_.append(obs), ms.append(mask)
            x0s.append(x0), ts.append(t), tcs.append(tc)
        stack = torch.stack
        with self.autocast:
            loss, _ = flow_loss(
                self.net,
                self.ema_net,
                stack(xs),
                stack(os_),
                stack(ms),
                stack(x0s),
                stack(ts),
                stack(tcs),
                cfg.consistency_dt,
            )
        return loss.float()

    def clip(self) -> None:
        _clip_per_member(self.params, 1.0)

    def checkpoint(self, k: int, opt_state: dict) -> dict:
        return {
            "model": {n: self.stacked[n][k].detach().clone() for n in self.names},
            "ema": {n: self.ema_stacked[n][k].clone() for n in self.names},
            "optimizer": _member_optimizer(opt_state, k),
        }

    def validate(self, k: int) -> float | None:
        m = self.members[k]
        return _validate(self.call, {n: self.ema_stacked[n][k] for n in self.names}, m.va, m.cfg)

    def postfix(self, last: list[float], sps: float) -> str:
        K = len(self.members)
        return f"loss={sum(last) / K:.4f} sps={sps * K:.0f}"

    def finish(self) -> None:
        pass


def _clip_per_member(stacked: list[torch.Tensor], max_norm: float) -> None:
    """``clip_grad_norm_`` for each member on its own: the norm over member k's slices."""
    grads = [p.grad for p in stacked if p.grad is not None]
    if not grads:
        return
    sq = torch.stack([g.pow(2).flatten(1).sum(1) for g in grads]).sum(0)  # (K,)
    scale = (max_norm / (sq.sqrt() + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))


def _member_optimizer(state: dict, k: int) -> dict:
    """The AdamW state of member k, in the layout of a lone run's optimiser."""
    out = {"param_groups": copy.deepcopy(state["param_groups"]), "state": {}}
    for i, st in state["state"].items():
        out["state"][i] = {
            name: (v[k].clone() if torch.is_tensor(v) and v.dim() > 0 else v)
            for name, v in st.items()
        }
    return out


def _stack_optimizer(states: list[dict]) -> dict:
    """Stack lone runs' AdamW states into the ensemble's (inverse of _member_optimizer)."""
    out = {"param_groups": copy.deepcopy(states[0]["param_groups"]), "state": {}}
    for i, st in states[0]["state"].items():
        out["state"][i] = {
            name: (
                torch.stack([s["state"][i][name] for s in states])
                if torch.is_tensor(v) and v.dim() > 0
                else v
            )
            for name, v in st.items()
        }
    return out


@torch.no_grad()
def _validate(call, ema_params: dict, va: _Tensors | None, cfg: TrainConfig) -> float | None:
    """Flow-matching loss of one member's EMA weights on its validation split (fixed noise)."""
    if va is None:
        return None
    dev = va.hist.device
    g = torch.Generator(device=dev).manual_seed(cfg.seed + 1)
    n = min(len(va), 2048)
    rows = torch.arange(n, device=dev)
    x1, obs, mask = va.batch(rows, 0.0, g)  # SpeedAug draws its tempos from g too
    x0 = torch.randn(x1.shape, generator=g, device=x1.device)
    t = torch.rand(n, generator=g, device=x1.device)
    tt = t[:, None, None]
    v = call(ema_params, (1 - tt) * x0 + tt * x1, t, obs)
    return float(masked_mse(v, x1 - x0, mask))


__all__ = ["MemberSpec", "TrainResult", "learning_rate", "train", "train_group"]
