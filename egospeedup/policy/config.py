"""Hyperparameters of training, one documented field each (the paper's Table III where it applies)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

from egospeedup.errors import UsageError
from egospeedup.options import option

DEVICES = ("auto", "cpu", "cuda")
PRECISIONS = ("fp32", "bf16")
BACKBONES = ("dit", "mlp")
OBS_SPACINGS = ("1", "tempo")
"""``--obs-spacing``: ``1`` (the paper's: consecutive recorded steps) or ``tempo`` (the
steps the retimed robot will see at deployment,
:func:`egospeedup.policy.dataset.spaced_history`)."""
OBS_INTERPS = ("round", "linear")
"""How a fractional history position is placed: the nearest recorded step, or a linear
blend of the two around it."""

PANELS = ("Schedule", "Network", "Observations", "Machine")
"""The groups of ``egospeedup train --help``, in order."""


RELATIVE_KEY = "joint_pos"
"""The observation joint targets are predicted relative to by default (``--relative-key``)."""


@dataclass
class TrainConfig:
    """Everything that determines a training run (saved to ``config.json``)."""

    steps: int = option(6_000, help="Optimiser steps.", panel="Schedule", min=1)
    """Optimiser steps."""
    batch_size: int = option(256, help="Samples per step (paper: 64).", panel="Schedule", min=1)
    """Samples per step (paper: 64; 256 doubles the CPU throughput of the small network)."""
    lr: float = option(
        1e-3,
        help="Peak learning rate (paper: 1e-4, for a far larger model).",
        panel="Schedule",
        min=0.0,
    )
    """Peak learning rate. The paper's 1e-4 is for its 86 M-parameter DiTX; this 0.3 M model
    in a 10-minute CPU budget fits far better at 1e-3 (measured: validation loss 0.017 vs
    0.035, Block closed-loop success 6/10 vs 0/10). ``--lr 1e-4 --lr-final 1e-5`` gives
    the paper's schedule."""
    lr_final: float = option(
        1e-4,
        help="Final learning rate of the cosine decay (paper: 1e-5).",
        panel="Schedule",
        min=0.0,
    )
    """Learning rate at the end of the cosine decay (paper: 1e-5, see ``lr``)."""
    warmup_steps: int = 500
    """Linear warm-up steps before the cosine decay."""
    betas: tuple[float, float] = (0.9, 0.95)
    """AdamW betas (paper)."""
    weight_decay: float = 1e-3
    """AdamW weight decay (paper)."""
    ema_decay: float = 0.999
    """Decay of the EMA weights that are saved and used (warmed up as (1+k)/(10+k))."""
    seed: int = 0
    """Seeds the split, the initialisation, batch sampling and noise."""
    device: str = option(
        "auto",
        help="Where to train; auto picks cuda when present.",
        panel="Machine",
        choices=DEVICES,
    )
    """auto (cuda when present), cpu or cuda."""
    obs_keys: list[str] = option(  # noqa: RUF009 (option() is dataclasses.field)
        help="Observation keys (repeat the option).  \\[default: all 1-D-per-step obs]",
        panel="Observations",
        default_factory=list,
        metavar="<key>",
    )
    """Low-dimensional observation keys; empty: every obs/* with one vector per step."""
    obs_steps: int = option(
        2, help="Observation history length (paper: 2).", panel="Observations", min=1
    )
    """Observation history (paper: 2); the first step is repeated at an episode start."""
    obs_spacing: str = option(
        "1",
        help="Observation history in training: 1 = consecutive recorded steps (paper); tempo = k "
        "steps back at t - k*v, v the sample's tempo, as the retimed robot sees it at deployment.",
        panel="Observations",
        choices=OBS_SPACINGS,
    )
    """Spacing of the observation history in training: ``1`` (the paper's, consecutive
    recorded steps) or ``tempo``: entry k steps back at ``t - k v``, v the sample's tempo
    (a retimed file's window tempo, SpeedAug's draw), the spacing the retimed robot sees at
    deployment (:func:`egospeedup.policy.dataset.spaced_history`). Inference is unchanged."""
    obs_interp: str = option(
        "round",
        help="With --obs-spacing tempo: round to the nearest recorded step, or linear blend.",
        panel="Observations",
        choices=OBS_INTERPS,
    )
    """With ``obs_spacing = tempo``: ``round`` takes the nearest recorded step, ``linear``
    blends the two around ``t - k v``."""
    obs_clip: float = 1.5
    """Clip normalised observations to [-obs_clip, obs_clip] (training and inference;
    0: off); see :data:`egospeedup.policy.normalizer.OBS_CLIP`."""
    valid_fraction: float = 0.1
    """Fraction of episodes held out for validation (seeded, by episode)."""
    relative_to: str = option(
        RELATIVE_KEY,
        help="Predict the first action dimensions relative to this observation (the current "
        "joint positions, as wide or narrower than the actions); none: absolute targets. "
        "The default applies where the file has it.",
        panel="Observations",
        flag="--relative-key",
        metavar="KEY",
    )
    """Predict the joint targets relative to this observation (the current joint
    positions, in the first action dimensions), so the network resolves millimetres rather
    than the whole workspace; ``none`` or empty: absolute targets. The default
    (:data:`RELATIVE_KEY`) falls back to absolute targets where the file has no such key;
    any other key must be an observation of the run
    (:func:`egospeedup.policy.checkpoint.relative_frame`)."""
    backbone: str = option(
        "dit",
        help="Velocity network: dit (as the paper's DiTX) or mlp (faster, less precise).",
        panel="Network",
        choices=BACKBONES,
    )
    """Velocity network: ``dit`` (compact DiT over the action tokens, as the paper's DiTX)
    or ``mlp`` (residual MLP over the flattened chunk; ~2x the CPU throughput, but far
    less precise per sample: Block Nominal 10/50 against the DiT's 48/50 at the same
    6000 x 256 samples). See :mod:`egospeedup.policy.network`."""
    mlp_width: int = 512
    """Width of the MLP backbone."""
    mlp_layers: int = 3
    """Residual blocks of the MLP backbone."""
    d_model: int = 64
    """Transformer width (``dit``)."""
    n_layers: int = 3
    """Transformer blocks (``dit``)."""
    n_heads: int = 4
    """Attention heads (``dit``)."""
    dropout: float = 0.0
    """Dropout in attention and MLP."""
    consistency_fraction: float = option(
        0.0,
        help="Share of each batch on ManiFlow's consistency objective (0: off).",
        panel="Network",
        flag="--consistency",
        min=0.0,
        max=1.0,
    )
    """Share of each batch trained with ManiFlow's consistency objective (0: off, plain
    flow matching). Off by default: without ManiFlow's step-size conditioning one
    velocity field has to serve as instantaneous and average velocity, it costs two more
    forward passes per sample, and the paper samples with 10 steps anyway."""
    consistency_dt: float = 0.1
    """Step between the two times compared by the consistency objective."""
    joint_noise: float = option(
        0.0,
        help="Training noise (rad) on the observed joints, targets kept (0: off).",
        panel="Observations",
        min=0.0,
    )
    """Std (rad) of noise added to the observed joint positions during training, with the
    relative targets shifted by the same amount, so the policy learns to steer back to the
    demonstrated targets from perturbed states (noise injection as in DART); 0 = off."""
    horizon: int | None = option(
        None,
        help="Chunk length H for plain robot files (a retimed file's chunks fix it); "
        "DemoSpeedup's proxy uses 32.  \\[default: 16]",
        panel="Network",
        min=1,
    )
    """Chunk length H of a plain robot file's nominal chunks (None: 16; a retimed file's
    chunks fix it). DemoSpeedup's proxy is trained with twice the final chunk (32)."""
    speed_aug: list[float] | None = None
    """SpeedAug-prior (Nam & Hwang 2025): ``[lo, hi]``; each training sample's chunk is
    Eq. (2) at a tempo drawn per sample, v ~ U[lo, hi], held within the chunk; no speed
    input. None: off. The paper's comparison uses 1:3. The original code is not public:
    a uniform draw per sample is the widest prior over the range (every window sees every
    tempo over training), which the method's later RL stage would narrow."""
    autospeed: list[float] | None = None
    """AutoSpeed (Hu et al. 2026): ``[lo, hi]`` of the candidate tempos (grid step 0.1;
    below 1 allowed); targets selected per sample during training, see
    :mod:`egospeedup.methods.autospeed.model`. None: off. The paper's comparison uses 0.8:2.2."""
    targets: str | None = option(
        None,
        help="Train on a method family's own targets, by its registered name.  "
        "\\[default: the file's chunks; --speed-aug and --autospeed select theirs]",
        panel="Schedule",
        metavar="<name>",
    )
    """A target family registered with :func:`egospeedup.policy.targets.register_targets` (a
    method with targets of its own, docs/layout.md); None: the family ``speed_aug`` or
    ``autospeed`` selects, else the training file's chunks."""
    flow_steps: int = 10
    """Euler steps of the sampler at inference (paper: 10)."""
    checkpoint_every: int = option(
        1000, help="Save a checkpoint every K steps.", panel="Machine", min=1
    )
    """Save a checkpoint every K steps (and at the end)."""
    log_every: int = 100
    """Log training loss every K steps; validation loss at every checkpoint."""
    threads: int = option(2, help="torch CPU threads (in all).", panel="Machine", min=1)
    """torch CPU threads."""
    precision: str = option(
        "fp32",
        help="Training arithmetic: bf16 autocasts the network passes (faster on CPUs with AMX or "
        "AVX-512 BF16; weights and loss stay float32).",
        panel="Machine",
        choices=PRECISIONS,
    )
    """Arithmetic of the training forward/backward passes: ``fp32``, or ``bf16``
    (``torch.autocast``; weights, optimiser, EMA and loss stay float32). On CPUs with
    AMX/AVX-512 BF16 it is ~1.35x the samples/s of fp32 (``bench/bench_train.py``);
    inference always runs in float32."""

    def check(self) -> None:
        """Refuse a config no run can have (one line naming the option and what is valid)."""
        for f in fields(self):
            meta = f.metadata.get("cli")
            if not meta:
                continue
            flag = meta["flag"] or "--" + f.name.replace("_", "-")
            v = getattr(self, f.name)
            if meta["choices"] and v not in meta["choices"]:
                *rest, last = meta["choices"]
                raise UsageError(f"{flag} {v!r}: expected {', '.join(rest)} or {last}")
            if v is None or isinstance(v, (str, list)):
                continue
            if meta["min"] is not None and v < meta["min"]:
                raise UsageError(f"{flag} {v}: expected >= {meta['min']}")
            if meta["max"] is not None and v > meta["max"]:
                raise UsageError(f"{flag} {v}: expected <= {meta['max']}")
        if self.obs_spacing == "tempo" and self.autospeed is not None:
            raise UsageError(
                "--obs-spacing tempo is not available with --autospeed: its tempo is selected "
                "from the network's predictions on the observation history itself"
            )
        if self.precision != "fp32" and self.autospeed is not None:
            raise UsageError(
                "--precision bf16 applies to plain training; --autospeed trains in fp32"
            )
        if self.speed_aug is not None and self.autospeed is not None:
            raise UsageError("--speed-aug and --autospeed are different methods; give one")
        if self.targets is not None and (self.speed_aug or self.autospeed) is not None:
            raise UsageError(
                f"--targets {self.targets} and --speed-aug/--autospeed are different methods; "
                "give one"
            )

    def to_dict(self) -> dict:
        d = asdict(self)
        d["betas"] = list(self.betas)
        for k in ("speed_aug", "autospeed"):  # a tuple and its saved JSON list compare equal
            if d[k] is not None:
                d[k] = [float(x) for x in d[k]]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        known = {f.name for f in fields(cls)}
        kw = {k: v for k, v in d.items() if k in known}
        if "betas" in kw:
            kw["betas"] = tuple(kw["betas"])
        for k in ("speed_aug", "autospeed"):
            if kw.get(k) is not None:
                kw[k] = [float(x) for x in kw[k]]
        return cls(**kw)


def parse_tempo_range(text: str, option: str) -> list[float]:
    """``"LO:HI"`` -> ``[lo, hi]`` with ``0 < lo < hi``, both finite (``--speed-aug 1:3``).

    Raises:
        UsageError: naming ``option`` and what was expected.
    """
    import math

    from egospeedup.errors import UsageError

    parts = text.split(":")
    try:
        lo, hi = (float(p) for p in parts) if len(parts) == 2 else (None, None)
    except ValueError:
        lo, hi = None, None
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi)):
        raise UsageError(f"{option} {text!r}: expected LO:HI, two numbers such as 1:3")
    if not 0 < lo < hi:
        raise UsageError(
            f"{option} {text}: expected 0 < LO < HI (tempo factors; 1 = the recorded speed)"
        )
    return [lo, hi]
