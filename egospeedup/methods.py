"""The methods of the comparison, one registered entry each.

A method is what turns the robot demonstrations into a policy: which tempo table it
reads, how its training file is made (``retime``), and which training options it adds.
Every consumer reads this registry: ``egospeedup methods`` (the table), ``report``
(names, order, Table I / II rows, the tempo figure's source) and the Snakemake workflow
(``experiments/paper/Snakefile``: one rule instance per entry). Adding a method is one
entry here plus the code of what it does.

An entry's ``label`` is its folder name in the workflow's layout
(``OUT/<task>/policies/<label>/``, ``OUT/<task>/eval/<label>/``) and its row key in the
tables. Nothing here imports numpy, torch or mujoco.
"""

from __future__ import annotations

from dataclasses import dataclass

TEMPO_TABLES: dict[str, tuple[str, ...]] = {
    "tempo": (),
    "tempo_global": ("--scope", "global"),
    "tempo_m5": ("--refs", "5"),
    "tempo_m10": ("--refs", "10"),
    "tempo_median": ("--agg", "median"),
    "tempo_shared": ("--share", "phase"),
}
"""Tempo tables of the layout (``OUT/<task>/<name>.csv``) -> ``egospeedup tempo`` options."""

PROXY_HORIZON = 32
"""DemoSpeedup's proxy chunk: twice the final H = 16 (the original's 'geometric consistency')."""

TABLES = ("I", "II", "beyond", "exec")
"""Where an entry belongs: the paper's Table I (methods), Table II (EgoSpeedUp's design
ablations), beyond the paper (variants this tool adds; reported beside, never in
place of, the paper's), or the execution-time speed-ups (a trained policy executed
faster, no training of its own; their own table beside Table I)."""


@dataclass(frozen=True)
class Method:
    """One method of the comparison.

    Attributes:
        label: folder and row key (``nominal``, ``egospeedup``, ...).
        name: the paper's name (or the variant's, for ``beyond``).
        table: ``I``, ``II`` or ``beyond`` (:data:`TABLES`).
        summary: one line on what it does.
        data: the training file: ``robot`` (the plain robot file), ``retimed`` (its own
            retimed file ``OUT/<task>/<label>.h5``) or another entry's label (that
            method's retimed file, e.g. a training variant of EgoSpeedUp's data).
        retime: ``retime`` options making its file (``data == "retimed"``); ``{tempo}``
            stands for its tempo table's path, ``{labels}`` for DemoSpeedup's labels.
        tempo_table: the tempo table it reads (a key of :data:`TEMPO_TABLES`), or None.
        train: extra ``train`` options.
        base: for a ``beyond`` variant, the entry it changes one thing of; for an
            ``exec`` method, the entry whose trained policies it executes.
        execute: ``eval`` options of an execution-time method (``--exec-tempo``,
            ``--exec-history``; ``{tempo}`` stands for its tempo table's path); such a
            method trains nothing: it evaluates ``base``'s policies.
    """

    label: str
    name: str
    table: str
    summary: str
    data: str = "retimed"
    retime: tuple[str, ...] = ()
    tempo_table: str | None = None
    train: tuple[str, ...] = ()
    base: str | None = None
    execute: tuple[str, ...] = ()

    @property
    def trains(self) -> bool:
        """Whether it trains policies of its own (an execution-time method does not)."""
        return not self.execute

    @property
    def exec_tempo(self) -> float | None:
        """The global execution tempo of an execution-time method (None: per phase, or
        not one)."""
        v = _value_after(self.execute, "--exec-tempo")
        return None if v is None or v == "{tempo}" else float(v)

    @property
    def exec_history(self) -> str | None:
        """The execution history of an execution-time method (None: not one)."""
        if not self.execute:
            return None
        return _value_after(self.execute, "--exec-history") or "recorded"

    @property
    def needs_labels(self) -> bool:
        """Whether its data needs DemoSpeedup's precise/casual labels (proxy, entropy)."""
        return "{labels}" in self.retime

    @property
    def speed_aug(self) -> tuple[float, float] | None:
        return _range_after(self.train, "--speed-aug")

    @property
    def autospeed(self) -> tuple[float, float] | None:
        return _range_after(self.train, "--autospeed")

    @property
    def tempo_source(self) -> str:
        """Where the tempo figure finds its tempo: ``data`` (the ``tempo`` of its training
        file), ``speed_aug`` (the drawn range), ``autospeed`` (the ratio head's
        ``ratio_tempo.h5``) or ``none`` (tempo 1)."""
        if self.execute:
            return "none"
        if self.speed_aug:
            return "speed_aug"
        if self.autospeed:
            return "autospeed"
        if self.label == "nominal" or (self.data == "robot"):
            return "none"
        return "data"

    def data_label(self) -> str | None:
        """The label whose retimed file it trains on (None: the plain robot file)."""
        if self.data == "robot":
            return None
        return self.label if self.data == "retimed" else self.data


def _value_after(opts: tuple[str, ...], flag: str) -> str | None:
    return opts[opts.index(flag) + 1] if flag in opts else None


def _range_after(opts: tuple[str, ...], flag: str) -> tuple[float, float] | None:
    if flag not in opts:
        return None
    lo, hi = opts[opts.index(flag) + 1].split(":")
    return float(lo), float(hi)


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
        train=(*base.train, "--obs-spacing", "tempo"),
        base=base.label,
    )


_PAPER: tuple[Method, ...] = (
    Method("nominal", "Nominal", "I", "the demonstrations at their recorded speed",
           retime=("--factor", "1")),
    Method("global2x", "Global 2x", "I", "every step 2x faster (Eq. 2 at v = 2)",
           retime=("--factor", "2")),
    Method("global4x", "Global 4x", "I", "every step 4x faster (Eq. 2 at v = 4)",
           retime=("--factor", "4")),
    Method("demospeedup", "DemoSpeedup", "I",
           "2x through precise, 4x through casual steps, labelled by a proxy's action entropy",
           retime=("--labels", "{labels}")),
    Method("speedaug", "SpeedAug-prior", "I",
           "each sample's chunk at a tempo drawn from U[1, 3], no speed input",
           data="robot", train=("--speed-aug", "1:3")),
    Method("autospeed", "AutoSpeed", "I",
           "per-sample tempo from 0.8..2.2 selected in training by the flow error",
           data="robot", train=("--autospeed", "0.8:2.2")),
    Method("egospeedup", "EgoSpeedUp", "I",
           "phase-wise human tempo (Eqs. 4-7), chunk of Eq. 2",
           retime=("--tempo", "{tempo}"), tempo_table="tempo"),
    Method("ego_global", "EgoSpeedUp w/ Global Tempo", "II",
           "one tempo per episode, its length over the mean human length",
           retime=("--tempo", "{tempo}"), tempo_table="tempo_global"),
    Method("ego_m5", "EgoSpeedUp w/ M=5", "II", "5 human references drawn at random",
           retime=("--tempo", "{tempo}"), tempo_table="tempo_m5"),
    Method("ego_m10", "EgoSpeedUp w/ M=10", "II", "10 human references drawn at random",
           retime=("--tempo", "{tempo}"), tempo_table="tempo_m10"),
    Method("ego_median", "EgoSpeedUp w/ Median Aggregation", "II",
           "the median of the pairwise ratios instead of the mean",
           retime=("--tempo", "{tempo}"), tempo_table="tempo_median"),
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
           retime=("--tempo", "{tempo}", "--window", "integrated"), tempo_table="tempo",
           base="egospeedup"),
    Method("ego_ramp", "EgoSpeedUp, ramped tempo", "beyond",
           "the tempo ramps over 10 steps around each phase boundary (retime --ramp 10)",
           retime=("--tempo", "{tempo}", "--ramp", "10"), tempo_table="tempo",
           base="egospeedup"),
    Method("ego_ramp_obs", "EgoSpeedUp, ramped tempo + tempo-spaced obs.", "beyond",
           "the ramped tempo (retime --ramp 10) with tempo-spaced observations "
           "(train --obs-spacing tempo)",
           data="ego_ramp", train=("--obs-spacing", "tempo"), base="ego_ramp"),
    Method("ego_shared", "EgoSpeedUp, shared tempo", "beyond",
           "every episode the mean tempo of each phase (tempo --share phase)",
           retime=("--tempo", "{tempo}"), tempo_table="tempo_shared", base="egospeedup"),
    Method("egospeedup_obs_linear", "EgoSpeedUp + tempo-spaced obs., linear", "beyond",
           "the spaced history blended between the two recorded steps around t - k v "
           "instead of rounded to the nearest (train --obs-interp linear)",
           data="egospeedup", train=("--obs-spacing", "tempo", "--obs-interp", "linear"),
           base="egospeedup_obs"),
    Method("ego_shared_obs", "EgoSpeedUp, shared tempo + tempo-spaced obs.", "beyond",
           "the shared tempo (tempo --share phase) with tempo-spaced observations (train "
           "--obs-spacing tempo): the two changes that helped on Block, together",
           data="ego_shared", train=("--obs-spacing", "tempo"), base="ego_shared"),
    Method("ego_single", "EgoSpeedUp, single-frame obs.", "beyond",
           "EgoSpeedUp's data, the policy conditioned on the current observation alone "
           "(train --obs-steps 1): no history whose spacing could mislead it",
           data="egospeedup", train=("--obs-steps", "1"), base="egospeedup"),
    Method("ego_resampled", "EgoSpeedUp, resampled file", "beyond",
           "EgoSpeedUp's tempo as a time-resampled file (retime --resample, the path of "
           "export-lerobot): about 1/v the frames, targets the next H resampled actions, "
           "a history spaced by the file itself",
           retime=("--tempo", "{tempo}", "--resample"), tempo_table="tempo",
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
    tempo = "{tempo}" if v is None else f"{v:g}"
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
        execute=("--exec-tempo", tempo, "--exec-history", history),
    )


_EXEC: tuple[Method, ...] = (
    *(_exec(v, "recorded") for v in (1, 2, 3, 4, 5, 6)),
    *(_exec(v, "interpolated") for v in (2, 3, 4, 5, 6)),
    *(_exec(v, "substep") for v in (2, 3, 4)),
    _exec(None, "recorded"),
    _exec(None, "interpolated"),
    _exec(None, "substep"),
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


GROUPS: dict[str, tuple[str, ...]] = {
    "paper": tuple(m.label for m in _PAPER),
    "obs": tuple(
        m.label
        for m in _BEYOND
        if "--obs-spacing" in m.train and m.base in {p.label for p in _PAPER if p.table == "I"}
    ),
    "beyond": tuple(m.label for m in _BEYOND),
    "exec": tuple(m.label for m in _EXEC),
}
"""Named selections (the workflow's ``methods``): the paper's Table I and II; the
tempo-spaced-observation variant of every retimed method of Table I (the table beside
Table I); every variant beyond the paper; the execution-time speed-ups."""

REFERENCE = _PAPER[0].label
"""The reference of every table (speedup 1): Nominal."""
OURS = _BY_LABEL["egospeedup"].label
"""The method the paper's significance marks test: EgoSpeedUp."""
OURS_BEYOND = _BEYOND[0].label
"""The variant the marks of the table beside the paper test: EgoSpeedUp + tempo-spaced obs."""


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
