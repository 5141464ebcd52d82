"""The methods of the comparison: the registry here, one module per family beside it.

A method is what turns the robot demonstrations into a policy: which tempo table it
reads, how its training file is made (:class:`Retime`), how it trains (:class:`Train`)
and, for an execution-time method, how it executes another's policies (:class:`Execute`),
all typed. Every consumer reads this registry: ``egospeedup methods`` (the table),
``report`` (names, order, Table I / II rows) and the Snakemake workflow
(``experiments/paper/Snakefile``: one rule instance per entry, its commands rendered
from the typed fields).

A method family with code of its own lives in its own module and implements the hooks
of :class:`egospeedup.policy.targets.Targets` that the training loop calls:

- :mod:`.chunks`: the training file's own chunks (Nominal, Global, EgoSpeedUp and its
  variants, DemoSpeedup: they differ in how ``retime`` makes the file);
- :mod:`.speedaug`: SpeedAug-prior's tempo drawn per sample;
- :mod:`.autospeed`: AutoSpeed's windows, objective and ratio head;
- :mod:`.demospeedup`: DemoSpeedup's entropy labels (``egospeedup entropy``);
- the execution-time speed-ups (``eval --exec-tempo``) are a trained policy run through
  :mod:`egospeedup.execution`; their entries here say only the tempo and history.

Adding a method that combines existing options is one entry here; adding one with its
own targets is one module with a :class:`~egospeedup.policy.targets.Targets` subclass,
:func:`register_targets` and an entry whose :class:`Train` names it (docs/layout.md,
"Adding a method").

An entry's ``label`` is its folder name in the workflow's layout
(``OUT/<task>/policies/<label>/``, ``OUT/<task>/eval/<label>/``) and its row key in the
tables. Nothing here imports numpy, torch or mujoco. The target families' registry is the
training loop's (:mod:`egospeedup.policy.targets`, re-exported here): the arrow runs from
the methods to the policy, never back.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

# The target families live with the training loop that calls them
# (egospeedup.policy.targets); the tool's own are declared as entry points in pyproject.toml.
from egospeedup.policy.targets import TARGETS as TARGETS
from egospeedup.policy.targets import register_targets as register_targets
from egospeedup.policy.targets import targets_for as targets_for
from egospeedup.policy.targets import unregister_targets as unregister_targets


@dataclass(frozen=True)
class TempoTable:
    """How a tempo table of the layout is made with ``egospeedup tempo`` (typed; the
    options are rendered from it by :meth:`args`).

    Attributes:
        scope: ``global`` for one tempo per episode (``--scope``), or None (per phase).
        refs: M human references drawn at random (``--refs``), or None (all).
        agg: ``median`` aggregation of the ratios (``--agg``), or None (the mean).
        share: ``phase`` for every episode the mean tempo of each phase (``--share``).
    """

    scope: str | None = None
    refs: int | None = None
    agg: str | None = None
    share: str | None = None

    def args(self) -> tuple[str, ...]:
        out: tuple[str, ...] = ()
        for flag, value in (
            ("--scope", self.scope),
            ("--refs", self.refs),
            ("--agg", self.agg),
            ("--share", self.share),
        ):
            if value is not None:
                out += (flag, str(value))
        return out


TEMPO_TABLES: dict[str, TempoTable] = {
    "tempo": TempoTable(),
    "tempo_global": TempoTable(scope="global"),
    "tempo_m5": TempoTable(refs=5),
    "tempo_m10": TempoTable(refs=10),
    "tempo_median": TempoTable(agg="median"),
    "tempo_shared": TempoTable(share="phase"),
}
"""Tempo tables of the layout (``OUT/<task>/<name>.csv``), typed."""

PROXY_HORIZON = 32
"""DemoSpeedup's proxy chunk: twice the final H = 16 (the original's 'geometric consistency')."""

TABLES = ("I", "II", "beyond", "exec")
"""Where an entry belongs: the paper's Table I (methods), Table II (EgoSpeedUp's design
ablations), beyond the paper (variants this tool adds; reported beside, never in
place of, the paper's), or the execution-time speed-ups (a trained policy executed
faster, no training of its own; their own table beside Table I)."""


@dataclass(frozen=True)
class Retime:
    """How a method's training file is made with ``egospeedup retime`` (typed; the
    options are rendered from it by :meth:`args`).

    Attributes:
        factor: one tempo for every step (``--factor``), or None.
        tempo: the method's tempo table (``--tempo``; :attr:`Method.tempo_table`).
        labels: DemoSpeedup's precise/casual labels (``--labels``).
        window: ``integrated`` (``--window``), or None for Eq. (7)'s start tempo.
        ramp: steps over which the tempo ramps at phase boundaries (``--ramp``), or None.
        resample: an ordinary file resampled at the tempo (``--resample``).
    """

    factor: float | None = None
    tempo: bool = False
    labels: bool = False
    window: str | None = None
    ramp: int | None = None
    resample: bool = False

    def args(self) -> tuple[str, ...]:
        """``retime`` options; ``{tempo}`` and ``{labels}`` stand for the paths."""
        out: tuple[str, ...] = ()
        if self.factor is not None:
            out += ("--factor", f"{self.factor:g}")
        if self.tempo:
            out += ("--tempo", "{tempo}")
        if self.labels:
            out += ("--labels", "{labels}")
        if self.window is not None:
            out += ("--window", self.window)
        if self.ramp is not None:
            out += ("--ramp", str(self.ramp))
        if self.resample:
            out += ("--resample",)
        return out


@dataclass(frozen=True)
class Train:
    """A method's own ``egospeedup train`` settings (typed; :meth:`args` renders them).

    Attributes:
        speed_aug: SpeedAug-prior's tempo range (``--speed-aug LO:HI``), or None.
        autospeed: AutoSpeed's candidate tempo range (``--autospeed LO:HI``), or None.
        obs_spacing: ``tempo`` for the tempo-spaced history (``--obs-spacing``), or None.
        obs_interp: ``linear`` blend of the spaced history (``--obs-interp``), or None.
        obs_steps: the observation history length (``--obs-steps``), or None (2).
        targets: a registered target family by name (``--targets``,
            :func:`register_targets`), or None (the file's chunks, or the family the
            ranges above select).
    """

    speed_aug: tuple[float, float] | None = None
    autospeed: tuple[float, float] | None = None
    obs_spacing: str | None = None
    obs_interp: str | None = None
    obs_steps: int | None = None
    targets: str | None = None

    def args(self) -> tuple[str, ...]:
        out: tuple[str, ...] = ()
        if self.targets is not None:
            out += ("--targets", self.targets)
        for flag, rng in (("--speed-aug", self.speed_aug), ("--autospeed", self.autospeed)):
            if rng is not None:
                out += (flag, f"{rng[0]:g}:{rng[1]:g}")
        if self.obs_spacing is not None:
            out += ("--obs-spacing", self.obs_spacing)
        if self.obs_interp is not None:
            out += ("--obs-interp", self.obs_interp)
        if self.obs_steps is not None:
            out += ("--obs-steps", str(self.obs_steps))
        return out


@dataclass(frozen=True)
class Execute:
    """An execution-time method's ``eval`` settings: a trained policy executed faster.

    Attributes:
        tempo: one execution tempo, or None for the method's tempo table per phase.
        history: ``recorded``, ``interpolated`` or ``substep`` (``--exec-history``).
        limit: a limit-aware tempo instead (``--exec-tempo limit@<limit>``): its cap, a
            number, ``{tempo}`` (the method's tempo table per phase), ``{tempo}:gripper``
            (the table's tempo in the phases a gripper event starts, the default cap
            elsewhere), or ``""`` (the default cap).
    """

    tempo: float | None = None
    history: str = "recorded"
    limit: str | None = None

    def args(self) -> tuple[str, ...]:
        if self.limit is not None:
            tempo = f"limit@{self.limit}" if self.limit else "limit"
        else:
            tempo = "{tempo}" if self.tempo is None else f"{self.tempo:g}"
        return ("--exec-tempo", tempo, "--exec-history", self.history)


@dataclass(frozen=True)
class Method:
    """One method of the comparison.

    Attributes:
        label: folder and row key (``nominal``, ``egospeedup``, ...).
        name: the paper's name (or the variant's, for ``beyond``).
        table: ``I``, ``II``, ``beyond`` or ``exec`` (:data:`TABLES`).
        summary: one line on what it does.
        data: the training file: ``robot`` (the plain robot file), ``retimed`` (its own
            retimed file ``OUT/<task>/<label>.h5``, made as :attr:`make` says) or another
            entry's label (that method's retimed file, e.g. a training variant of
            EgoSpeedUp's data).
        make: how its own retimed file is made (``data == "retimed"``), typed.
        tempo_table: the tempo table it reads (a key of :data:`TEMPO_TABLES`), or None.
        fit: its own training settings, typed.
        base: for a ``beyond`` variant, the entry it changes one thing of; for an
            ``exec`` method, the entry whose trained policies it executes.
        run: for an execution-time method, how it executes ``base``'s policies; such a
            method trains nothing.
    """

    label: str
    name: str
    table: str
    summary: str
    data: str = "retimed"
    make: Retime = Retime()
    tempo_table: str | None = None
    fit: Train = Train()
    base: str | None = None
    run: Execute | None = None

    @property
    def retime(self) -> tuple[str, ...]:
        """``retime`` options making its file; ``{tempo}`` stands for its tempo table's
        path, ``{labels}`` for DemoSpeedup's labels."""
        return self.make.args()

    @property
    def train(self) -> tuple[str, ...]:
        """Its extra ``train`` options."""
        return self.fit.args()

    @property
    def execute(self) -> tuple[str, ...]:
        """``eval`` options of an execution-time method (``{tempo}``: its tempo table's
        path); empty for a method that trains."""
        return () if self.run is None else self.run.args()

    @property
    def trains(self) -> bool:
        """Whether it trains policies of its own (an execution-time method does not)."""
        return self.run is None

    @property
    def exec_tempo(self) -> float | None:
        """The global execution tempo of an execution-time method (None: per phase,
        limit-aware, or not one)."""
        return None if self.run is None else self.run.tempo

    @property
    def exec_limit(self) -> bool:
        """Whether an execution-time method plans its chunks within the arm's limits."""
        return self.run is not None and self.run.limit is not None

    @property
    def exec_history(self) -> str | None:
        """The execution history of an execution-time method (None: not one)."""
        return None if self.run is None else self.run.history

    @property
    def needs_labels(self) -> bool:
        """Whether its data needs DemoSpeedup's precise/casual labels (proxy, entropy)."""
        return self.make.labels

    @property
    def speed_aug(self) -> tuple[float, float] | None:
        return self.fit.speed_aug

    @property
    def autospeed(self) -> tuple[float, float] | None:
        return self.fit.autospeed

    @property
    def family(self) -> str:
        """Its family's name: ``exec`` (an execution-time method) or the target family it
        trains with (:func:`family_of`)."""
        if self.run is not None:
            return "exec"
        return family_of(self.fit.targets, self.fit.speed_aug, self.fit.autospeed)

    @property
    def tempo_source(self) -> str:
        """Where the tempo figure finds its tempo when its runs are not at hand: ``data``
        (the ``tempo`` of its training file), ``speed_aug`` (the drawn range), ``run`` (the
        profile its training writes, :data:`egospeedup.policy.targets.TEMPO_PROFILE`) or
        ``none`` (tempo 1). A run at hand carries its own profile."""
        if self.run is not None:
            return "none"
        if self.family == "speedaug":
            return "speed_aug"
        if self.family != "chunks":
            return "run"
        if self.label == "nominal" or (self.data == "robot"):
            return "none"
        return "data"

    def tempo_label(self) -> str:
        """The label whose retimed file holds its per-step tempo (``tempo_source`` ``data``):
        its own, or for a resampled file, which holds none, its base's."""
        return self.base if self.make is not None and self.make.resample else self.label

    def data_label(self) -> str | None:
        """The label whose retimed file it trains on (None: the plain robot file)."""
        if self.data == "robot":
            return None
        return self.label if self.data == "retimed" else self.data


def _obs(base: Method, label: str) -> Method:
    """``base`` trained with ``--obs-spacing tempo`` on the same data (beyond the paper)."""
    data = "robot" if base.data == "robot" else base.data_label()
    return Method(
        label=label,
        name=f"{base.name} + tempo-spaced obs.",
        table="beyond",
        summary=f"{base.name}, its observation history spaced by the tempo in training "
        "(train --obs-spacing tempo)",
        data=data or "robot",
        fit=replace(base.fit, obs_spacing="tempo"),
        base=base.label,
    )


_PAPER: tuple[Method, ...] = (
    Method("nominal", "Nominal", "I", "the demonstrations at their recorded speed",
           make=Retime(factor=1)),
    Method("global2x", "Global 2x", "I", "every step 2x faster (Eq. 2 at v = 2)",
           make=Retime(factor=2)),
    Method("global4x", "Global 4x", "I", "every step 4x faster (Eq. 2 at v = 4)",
           make=Retime(factor=4)),
    Method("demospeedup", "DemoSpeedup", "I",
           "2x through precise, 4x through casual steps, labelled by a proxy's action entropy",
           make=Retime(labels=True)),
    Method("speedaug", "SpeedAug-prior", "I",
           "each sample's chunk at a tempo drawn from U[1, 3], no speed input",
           data="robot", fit=Train(speed_aug=(1.0, 3.0))),
    Method("autospeed", "AutoSpeed", "I",
           "per-sample tempo from 0.8..2.2 selected in training by the flow error",
           data="robot", fit=Train(autospeed=(0.8, 2.2))),
    Method("egospeedup", "EgoSpeedUp", "I",
           "phase-wise human tempo (Eqs. 4-7), chunk of Eq. 2",
           make=Retime(tempo=True), tempo_table="tempo"),
    Method("ego_global", "EgoSpeedUp w/ Global Tempo", "II",
           "one tempo per episode, its length over the mean human length",
           make=Retime(tempo=True), tempo_table="tempo_global"),
    Method("ego_m5", "EgoSpeedUp w/ M=5", "II", "5 human references drawn at random",
           make=Retime(tempo=True), tempo_table="tempo_m5"),
    Method("ego_m10", "EgoSpeedUp w/ M=10", "II", "10 human references drawn at random",
           make=Retime(tempo=True), tempo_table="tempo_m10"),
    Method("ego_median", "EgoSpeedUp w/ Median Aggregation", "II",
           "the median of the pairwise ratios instead of the mean",
           make=Retime(tempo=True), tempo_table="tempo_median"),
)  # fmt: skip

_BY_LABEL = {m.label: m for m in _PAPER}

_BEYOND: tuple[Method, ...] = (
    _obs(_BY_LABEL["egospeedup"], "egospeedup_obs"),
    _obs(_BY_LABEL["global2x"], "global2x_obs"),
    _obs(_BY_LABEL["global4x"], "global4x_obs"),
    _obs(_BY_LABEL["demospeedup"], "demospeedup_obs"),
    _obs(_BY_LABEL["speedaug"], "speedaug_obs"),
    Method("ego_integrated", "EgoSpeedUp, integrated window", "beyond",
           "each chunk entry at the tempo of the step it falls in (retime --window integrated)",
           make=Retime(tempo=True, window="integrated"), tempo_table="tempo",
           base="egospeedup"),
    Method("ego_ramp", "EgoSpeedUp, ramped tempo", "beyond",
           "the tempo ramps over 10 steps around each phase boundary (retime --ramp 10)",
           make=Retime(tempo=True, ramp=10), tempo_table="tempo",
           base="egospeedup"),
    Method("ego_ramp_obs", "EgoSpeedUp, ramped tempo + tempo-spaced obs.", "beyond",
           "the ramped tempo (retime --ramp 10) with tempo-spaced observations "
           "(train --obs-spacing tempo)",
           data="ego_ramp", fit=Train(obs_spacing="tempo"), base="ego_ramp"),
    Method("ego_shared", "EgoSpeedUp, shared tempo", "beyond",
           "every episode the mean tempo of each phase (tempo --share phase)",
           make=Retime(tempo=True), tempo_table="tempo_shared", base="egospeedup"),
    Method("egospeedup_obs_linear", "EgoSpeedUp + tempo-spaced obs., linear", "beyond",
           "the spaced history blended between the two recorded steps around t - k v "
           "instead of rounded to the nearest (train --obs-interp linear)",
           data="egospeedup", fit=Train(obs_spacing="tempo", obs_interp="linear"),
           base="egospeedup_obs"),
    Method("ego_shared_obs", "EgoSpeedUp, shared tempo + tempo-spaced obs.", "beyond",
           "the shared tempo (tempo --share phase) with tempo-spaced observations (train "
           "--obs-spacing tempo): the two changes that helped on Block, together",
           data="ego_shared", fit=Train(obs_spacing="tempo"), base="ego_shared"),
    Method("ego_single", "EgoSpeedUp, single-frame obs.", "beyond",
           "EgoSpeedUp's data, the policy conditioned on the current observation alone "
           "(train --obs-steps 1): no history whose spacing could mislead it",
           data="egospeedup", fit=Train(obs_steps=1), base="egospeedup"),
    Method("ego_resampled", "EgoSpeedUp, resampled file", "beyond",
           "EgoSpeedUp's tempo as a time-resampled file (retime --resample, the path of "
           "export-lerobot): about 1/v the frames, targets the next H resampled actions, "
           "a history spaced by the file itself",
           make=Retime(tempo=True, resample=True), tempo_table="tempo",
           base="egospeedup"),
)  # fmt: skip

_HISTORY_TAGS = {"recorded": "rec", "interpolated": "interp", "substep": "sub"}
_HISTORY_NAMES = {
    "recorded": "recorded history",
    "interpolated": "interpolated history",
    "substep": "substep history",
}


def _exec(v: float | None, history: str) -> Method:
    """Nominal's policies executed at tempo ``v`` (None: EgoSpeedUp's phase tempo table)."""
    tag = "ego" if v is None else f"{v:g}x"
    what = "EgoSpeedUp's phase tempo" if v is None else f"{v:g}x"
    return Method(
        label=f"exec_{tag}_{_HISTORY_TAGS[history]}",
        name=f"Nominal at {what}, {_HISTORY_NAMES[history]}",
        table="exec",
        summary=f"Nominal's policies, each chunk executed at {what} (Eq. 2 on the predicted "
        f"chunk), {_HISTORY_NAMES[history]}; no training",
        data="robot",
        tempo_table="tempo" if v is None else None,
        base="nominal",
        run=Execute(tempo=None if v is None else float(v), history=history),
    )


def _limit(tag: str, cap: str, what: str, history: str = "interpolated") -> Method:
    """Nominal's policies, each chunk planned as fast as the arm's limits allow up to a cap."""
    return Method(
        label=f"exec_lim{tag}_{_HISTORY_TAGS[history]}",
        name=f"Nominal within the arm's limits, {what}, {_HISTORY_NAMES[history]}",
        table="exec",
        summary=f"Nominal's policies, each chunk walked as fast as the rated joint speed and "
        f"the acceleration limit allow ({what}; docs/execution.md), {_HISTORY_NAMES[history]}; "
        "no training",
        data="robot",
        tempo_table="tempo" if "{tempo}" in cap else None,
        base="nominal",
        run=Execute(history=history, limit=cap),
    )


_EXEC: tuple[Method, ...] = (
    *(_exec(v, "recorded") for v in (1, 2, 3, 4, 5, 6)),
    *(_exec(v, "interpolated") for v in (2, 3, 4, 5, 6)),
    *(_exec(v, "substep") for v in (2, 3, 4)),
    _exec(None, "recorded"),
    _exec(None, "interpolated"),
    _exec(None, "substep"),
    _limit("2", "2", "cap 2x"),
    _limit("3", "3", "cap 3x"),
    _limit("_ego", "{tempo}", "cap the human's phase tempo"),
    _limit("_grip", "{tempo}:gripper", "the human's tempo in the gripper phases, cap 6x elsewhere"),
    # ~0.1 rad: about the 90th percentile of how much Nominal's consecutive plans disagree
    # on its own training demonstrations (bench/plan_disagreement.py: Block 0.13, Rope 0.087)
    _limit("3u", "3~0.1", "cap 3x, lowered where consecutive plans disagree (scale 0.1 rad)"),
)
"""The execution-time speed-ups (docs/execution.md): Nominal executed at 2-6x with the
recorded and the interpolated history (the success-speed curves), the substep history
at 2-4x, and at EgoSpeedUp's own phase tempo with each of the three histories (the
recorded against the reconstructed ones: the same policy and targets, only the history
differs); at 1x,
Nominal's policies evaluated again (exactly Table I's execution: its trials, up to float
rounding on another CPU model, and the executed speeds Table I's records predate)."""

REGISTRY: dict[str, Method] = {m.label: m for m in (*_PAPER, *_BEYOND, *_EXEC)}
"""Every method, by label, in the order of the tables: Table I (the paper's order),
Table II, the variants beyond the paper, then the execution-time speed-ups."""


def _group(name: str) -> tuple[str, ...]:
    table = {"paper": ("I", "II"), "beyond": ("beyond",), "exec": ("exec",)}
    if name == "obs":
        first = {m.label for m in REGISTRY.values() if m.table == "I"}
        return tuple(
            m.label
            for m in REGISTRY.values()
            if m.table == "beyond" and m.fit.obs_spacing == "tempo" and m.base in first
        )
    return tuple(m.label for m in REGISTRY.values() if m.table in table[name])


class _Groups(Mapping):
    """The named selections, computed from :data:`REGISTRY` on each access (a method
    registered later belongs to its group)."""

    _NAMES = ("paper", "obs", "beyond", "exec")

    def __getitem__(self, name: str) -> tuple[str, ...]:
        if name not in self._NAMES:
            raise KeyError(name)
        return _group(name)

    def __iter__(self):
        return iter(self._NAMES)

    def __len__(self) -> int:
        return len(self._NAMES)


GROUPS: Mapping[str, tuple[str, ...]] = _Groups()
"""Named selections (the workflow's ``methods``): the paper's Table I and II; the
tempo-spaced-observation variant of every retimed method of Table I (the table beside
Table I); every variant beyond the paper; the execution-time speed-ups. Views of the
registry by table, so a method :func:`register` adds is in its group."""

REFERENCE = _PAPER[0].label
"""The reference of every table (speedup 1): Nominal."""
OURS = _BY_LABEL["egospeedup"].label
"""The method the paper's significance marks test: EgoSpeedUp."""
OURS_BEYOND = _BEYOND[0].label
"""The variant the marks of the table beside the paper test: EgoSpeedUp + tempo-spaced obs."""


def family_of(
    targets: str | None,
    speed_aug: object | None = None,
    autospeed: object | None = None,
) -> str:
    """The target family a method's training selects (the registry's view, without
    importing the families): ``targets`` by name, else AutoSpeed's or SpeedAug's range,
    else the file's chunks (what :func:`egospeedup.policy.targets.targets_for` resolves
    from the families' own options)."""
    if targets is not None:
        return targets
    if autospeed is not None:
        return "autospeed"
    if speed_aug is not None:
        return "speedaug"
    return "chunks"


def register(method: Method) -> Method:
    """Add ``method`` to the registry (after the entries there); returns it.

    Raises:
        ValueError: its label is taken, or its table, data or base is not one the
            registry knows.
    """
    if method.label in REGISTRY:
        raise ValueError(f"method {method.label!r} is registered already")
    if method.table not in TABLES:
        raise ValueError(
            f"method {method.label!r}: table {method.table!r}; expected one of {', '.join(TABLES)}"
        )
    for ref in (method.base, None if method.data in ("robot", "retimed") else method.data):
        if ref is not None and ref not in REGISTRY:
            raise ValueError(f"method {method.label!r} refers to unknown method {ref!r}")
    REGISTRY[method.label] = method
    return method


def unregister(label: str) -> None:
    """Remove a method added with :func:`register` (tests that register a toy method)."""
    REGISTRY.pop(label, None)


def get(label: str) -> Method:
    """The entry of ``label``.

    Raises:
        UsageError: an unknown label, listing the known ones.
    """
    from egospeedup.errors import UsageError

    try:
        return REGISTRY[label]
    except KeyError:
        raise UsageError(
            f"unknown method {label!r}; expected one of {', '.join(REGISTRY)}"
        ) from None


def select(spec: list[str] | tuple[str, ...]) -> list[str]:
    """Labels of a selection: labels and group names (:data:`GROUPS`), in order, once each.

    Raises:
        UsageError: an unknown label or group, listing the valid ones.
    """
    from egospeedup.errors import UsageError

    out: list[str] = []
    for s in spec:
        if s in GROUPS:
            out += GROUPS[s]
        elif s in REGISTRY:
            out.append(s)
        else:
            raise UsageError(
                f"unknown method {s!r}; expected a group ({', '.join(GROUPS)}) or one of "
                f"{', '.join(REGISTRY)}"
            )
    return list(dict.fromkeys(out))


def in_table(table: str) -> list[Method]:
    """The entries of Table ``table`` (``I``, ``II`` or ``beyond``), in order."""
    return [m for m in REGISTRY.values() if m.table == table]


def names() -> dict[str, str]:
    """label -> name, every entry in registry order (the tables' row names and order)."""
    return {m.label: m.name for m in REGISTRY.values()}
