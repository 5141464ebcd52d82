"""The typed interface a method family implements: where its training targets come from,
and what tempo profile its runs show; and the registry of families.

The training loop (:mod:`egospeedup.policy.train`) knows no method by name, and imports
nothing from :mod:`egospeedup.methods`. For each policy it asks :func:`targets_for` for a
:class:`Targets` instance of the family its config selects, found among the families
registered at run time (:func:`register_targets`) and those the installed packages
declare as entry points of the group :data:`ENTRY_POINTS` (the tool's own:
``chunks``, ``speedaug``, ``autospeed``, declared in its ``pyproject.toml``; a package of
one's own can add a family the same way). Then it calls the hooks, in this order:

1. :meth:`Targets.check_data` on the loaded training file (a family that builds its own
   chunks refuses a retimed file);
2. :meth:`Targets.fit_targets` on the training split: the targets the action normaliser
   is fitted on (their range);
3. :meth:`Targets.attach`, once for the training and once for the validation split: a
   :class:`TargetSource` whose :meth:`TargetSource.draw` gives each batch's normalised
   targets, their mask, and the per-sample tempo when the family draws one (the
   tempo-spaced history then follows the draw);
4. :meth:`Targets.objective`: None for the flow-matching objective every family shares,
   or the family's own (AutoSpeed's per-sample selection);
5. :meth:`Targets.tempo_profile` of the loaded file: the tempo the run trains at, written into the run
   folder as :data:`TEMPO_PROFILE` (``report``'s tempo figure reads it).

The random draws a hook makes come from the generator it is handed, in the order a lone
run makes them, so every run is reproducible from its seed.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

if TYPE_CHECKING:
    import torch

    from egospeedup.policy.config import TrainConfig
    from egospeedup.policy.dataset import ChunkData
    from egospeedup.policy.normalizer import MinMax

TEMPO_PROFILE = "tempo_profile.h5"
"""A run's tempo profile, in its folder: ``/data/<demo>/tempo`` (T,) the tempo at every
recorded step of its training file (the layout of a retimed file's ``tempo``), or, for a
tempo drawn per sample, no demos and ``/data`` attribute ``tempo_range`` (lo, hi)."""


class TargetSource(Protocol):
    """One split's targets on the device (:meth:`Targets.attach`)."""

    def draw(
        self, rows: torch.Tensor, generator: torch.Generator | None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """``(x1, valid, tempo)`` of the samples ``rows``: (B, H, A) normalised targets
        relative to the chunk base, (B, H) bool mask, and (B,) the tempo drawn for each
        sample (None: the file's per-step tempo, fixed)."""
        ...


class Targets(ABC):
    """Where one policy's training targets come from (module docstring).

    Attributes:
        name: the family's name (``chunks``, ``speedaug``, ``autospeed``, ...).
        draws_tempo: whether :meth:`TargetSource.draw` draws a tempo per sample (the
            tempo-spaced history then uses the draw, not the file's tempo).
        selected_by: the ``train`` option that selects the family with its parameters
            (``--speed-aug LO:HI``), or None when ``--targets NAME`` alone does.
        cfg: the run's training config.
    """

    name: ClassVar[str]
    draws_tempo: ClassVar[bool] = False
    selected_by: ClassVar[str | None] = None

    def __init__(self, cfg: TrainConfig) -> None:
        self.cfg = cfg

    def check_data(self, data: ChunkData, path: Path) -> None:
        """Refuse a training file this family cannot train on (UsageError); default: any."""
        return None

    @abstractmethod
    def fit_targets(
        self, data: ChunkData, idx: np.ndarray, base: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(targets, valid)`` the action normaliser is fitted on: (N', H', A) targets
        relative to ``base`` (the (N, 1, A) chunk base of the samples ``idx``) and the
        (N', H') mask of the entries that count."""

    @abstractmethod
    def attach(
        self,
        data: ChunkData,
        idx: np.ndarray,
        base: np.ndarray,
        act_n: MinMax,
        device: torch.device,
    ) -> TargetSource:
        """The targets of the samples ``idx`` on ``device``, normalised by ``act_n``."""

    def objective(self):
        """The family's own training objective class (called as ``cls(member, model, ema,
        checkpoint)``, one per policy), or None for the shared flow-matching objective."""
        return None

    def tempo_profile(self, data: ChunkData) -> dict | None:
        """The tempo the run trains at on ``data``, known before training: ``{"demos":
        {name: (T,) tempo}}`` or ``{"range": (lo, hi)}``; None: tempo 1 (a plain file) or a
        profile the family writes itself when training ends (AutoSpeed's ratio head)."""
        return None


def write_tempo_profile(path: Path, profile: dict) -> Path:
    """Write a :meth:`Targets.tempo_profile` to ``path`` (atomically; :data:`TEMPO_PROFILE`)."""
    import h5py

    from egospeedup.atomic import atomic_output

    with atomic_output(path) as tmp, h5py.File(tmp, "w") as f:
        g = f.create_group("data")
        if "range" in profile:
            g.attrs["tempo_range"] = np.asarray(profile["range"], dtype=np.float64)
        for name, tempo in profile.get("demos", {}).items():
            g.create_dataset(f"{name}/tempo", data=np.asarray(tempo, dtype=np.float64))
    return path


def read_tempo_profile(path: Path) -> Path | tuple[float, float] | None:
    """What the tempo figure draws of a run's profile: the file itself (per-step tempo), a
    drawn range ``(lo, hi)``, or None (an unreadable or empty profile)."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            g = f.get("data")
            if g is None:
                return None
            if "tempo_range" in g.attrs:
                lo, hi = (float(x) for x in g.attrs["tempo_range"])
                return (lo, hi)
            return path if len(g) else None
    except OSError:
        return None


# ----------------------------------------------------------------------------- the registry
ENTRY_POINTS = "egospeedup.targets"
"""The entry-point group a package declares its target families in (``name =
"module:Class"``)."""

TARGETS: dict[str, str | type] = {}
"""Target families registered at run time (:func:`register_targets`): name -> the
:class:`Targets` subclass or the ``module:Class`` path it is imported from when a run
first trains with it. The installed families (:data:`ENTRY_POINTS`) come after these."""


def _installed() -> dict[str, str]:
    from importlib.metadata import entry_points

    return {ep.name: ep.value for ep in entry_points(group=ENTRY_POINTS)}


def families() -> dict[str, str | type]:
    """Every known family: the installed ones (:data:`ENTRY_POINTS`), then those
    registered at run time (which take precedence over an installed one of that name)."""
    return {**_installed(), **TARGETS}


DEFAULT_FAMILY = "chunks"
"""The family of a config that selects none: the training file's own chunks."""


def _load(name: str, known: dict[str, str | type]) -> type:
    """The class of family ``name`` (imported from its ``module:Class`` path)."""
    import importlib

    cls = known[name]
    if isinstance(cls, str):
        module, _, attr = cls.partition(":")
        cls = getattr(importlib.import_module(module), attr)
        if name in TARGETS:
            TARGETS[name] = cls
    return cls


def _option_field(option: str) -> str:
    """``--speed-aug`` -> ``speed_aug`` (the config field behind a train option)."""
    return option.lstrip("-").replace("-", "_")


def register_targets(name: str, cls: type | str) -> None:
    """Register a target family (a :class:`Targets` subclass or its ``module:Class``
    path) under ``name``, selectable as ``train --targets NAME``, in this process (a
    family for every process, the workers of ``train --jobs`` too, is declared as an entry
    point instead: :data:`ENTRY_POINTS`).

    Raises:
        ValueError: ``name`` is taken by another family.
    """
    have = families().get(name, cls)
    if have is not cls and have != cls:
        raise ValueError(f"target family {name!r} is registered already ({have})")
    TARGETS[name] = cls


def unregister_targets(name: str) -> None:
    """Remove a family added with :func:`register_targets` (tests)."""
    TARGETS.pop(name, None)


def targets_for(cfg: TrainConfig) -> Targets:
    """The :class:`Targets` of a training config (a new instance): the family
    ``cfg.targets`` names; else the family whose own option (:attr:`Targets.selected_by`,
    e.g. ``--speed-aug``) the config sets; else :data:`DEFAULT_FAMILY`.

    Raises:
        UsageError: an unknown ``--targets`` family, listing the known ones, or one that
            its own option selects (``--speed-aug``), naming that option.
    """
    from egospeedup.errors import UsageError

    known = families()
    name = cfg.targets
    if name is None:
        name = DEFAULT_FAMILY
        for other in known:
            opt = _load(other, known).selected_by
            if opt is not None and getattr(cfg, _option_field(opt), None) is not None:
                name = other
                break
    if name not in known:
        raise UsageError(
            f"unknown --targets {name!r}; expected one of {', '.join(known) or 'none'}"
            + ("" if known else f" (no package declares {ENTRY_POINTS} entry points)")
        )
    cls = _load(name, known)
    if cfg.targets is not None and cls.selected_by is not None:
        raise UsageError(
            f"--targets {name}: give {cls.selected_by} LO:HI instead; it selects the family "
            "with its tempo range"
        )
    return cls(cfg)
