"""The ``egospeedup`` application: the typer app, what every command shares, and ``main``.

The commands live in the modules beside this one, by group (:mod:`.data`, :mod:`.sim`,
:mod:`.lerobot`, :mod:`.results`); each parses its options, calls one library function,
prints a short report and exits. Library errors
(:class:`egospeedup.errors.EgoSpeedupError`) and option errors become one line on stderr
and a non-zero exit code (:func:`main`); nothing prints a traceback. Heavy libraries are
imported inside the commands that need them, so ``--help``, ``tempo`` and ``retime`` start
fast and never import torch or mujoco.
"""

from __future__ import annotations

import dataclasses
import inspect
import sys
import typing
from collections.abc import Callable, Sequence
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer
from typer.core import TyperCommand, TyperGroup

from egospeedup import __version__
from egospeedup.atomic import check_output_path
from egospeedup.errors import EgoSpeedupError
from egospeedup.execution.history import HISTORIES
from egospeedup.extras import missing_extra
from egospeedup.sim import tasks as sim_tasks

try:  # recent typer ships its own click
    from typer import TyperException as _OptionError
except ImportError:  # older typer runs on click
    from click import ClickException as _OptionError


class _Help:
    """What every command's help shares, through click's public command methods: the
    usage line names arguments as most command lines do (``DATA...``, ``[RUNS]...`` when
    optional), and ``--help`` shows no placeholder for a value it does not take."""

    def collect_usage_pieces(self, ctx) -> list[str]:
        pieces = [self.options_metavar] if self.options_metavar else []
        for p in self.get_params(ctx):
            if p.param_type_name != "argument" or getattr(p, "hidden", False):
                continue
            name = (p.name or "").upper()
            name = name if p.required else f"[{name}]"
            pieces.append(name + ("..." if p.nargs != 1 else ""))
        return pieces

    def get_help_option(self, ctx):
        opt = super().get_help_option(ctx)
        if opt is not None:
            opt.metavar = ""
        return opt


class _Command(_Help, TyperCommand):
    pass


class _Group(_Help, TyperGroup):
    pass


app = typer.Typer(
    cls=_Group,
    name="egospeedup",
    help="Transfer the phase-wise tempo of human demonstrations to robot demonstrations "
    "(EgoSpeedUp), so that a behaviour-cloning policy learns to work faster.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"egospeedup {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option(
            "--version",
            callback=_version,
            is_eager=True,
            help="Print the version and exit.",
            metavar="",
        ),
    ] = False,
) -> None:
    """Transfer human manipulation tempo to robot demonstrations (EgoSpeedUp).

    Data flow: robot.h5 + human.csv --tempo--> tempo.csv --retime--> retimed.h5.
    """


# Enums are defined in the library; imported here only for their (tiny) module.

RobotFile = Annotated[
    Path,
    typer.Argument(
        help="Robot episodes, HDF5 in the robomimic layout (/data/<demo>/actions).",
        show_default=False,
    ),
]
RobotPhases = Annotated[
    Path | None,
    typer.Option(
        "--robot-phases",
        help="Phase table CSV (demo,phase,start,end) with robot boundaries, for episodes "
        "without a phase_boundaries attribute (or to override it).",
        show_default=False,
    ),
]
Force = Annotated[
    bool,
    typer.Option("--force", help="Replace outputs that already exist.", metavar=""),
]


def _refuse_existing(force: bool, *paths: Path | None, inputs: Sequence[Path | None] = ()) -> None:
    """The output rule of every command, before any work: each of ``paths`` (None: not
    written) must not be an input or a folder, nor an existing file without --force
    (:func:`egospeedup.atomic.check_output_path`, the one place the rule lives)."""

    for p in paths:
        if p is not None:
            check_output_path(p, inputs, force=force)


def _config_options(cls: type) -> Callable[[Callable], Callable]:
    """Add one option per field of the dataclass ``cls`` that carries CLI metadata
    (:func:`egospeedup.policy.config.option`): its flag, help, group, bounds or choices,
    and the dataclass default. The command receives them as keyword arguments named as
    the fields. Done through the function's ``__signature__``, the standard way to state a
    callable's parameters, which typer reads like any signature."""

    hints = typing.get_type_hints(cls)

    def deco(fn: Callable) -> Callable:
        sig = inspect.signature(fn, eval_str=True)
        params = [p for p in sig.parameters.values() if p.kind is not p.VAR_KEYWORD]
        for f in dataclasses.fields(cls):
            meta = f.metadata.get("cli")
            if meta is None:
                continue
            default = f.default_factory() if f.default is dataclasses.MISSING else f.default
            kind = hints[f.name]
            if meta["choices"]:
                kind = Enum(
                    "".join(w.title() for w in f.name.split("_")),
                    {(c if c.isidentifier() else f"v{c}"): c for c in meta["choices"]},
                    type=str,
                )
                default = kind(default)
            elif isinstance(default, list):
                kind, default = kind | None, None
            shown = default is not None
            opt = typer.Option(
                meta["flag"] or "--" + f.name.replace("_", "-"),
                help=meta["help"],
                min=meta["min"],
                max=meta["max"],
                metavar=meta["metavar"],
                rich_help_panel=meta["panel"],
                show_default=shown,
            )
            ann = Annotated[kind, opt]
            params.append(
                inspect.Parameter(
                    f.name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=ann
                )
            )
            fn.__annotations__[f.name] = ann
        fn.__annotations__.pop("config", None)
        fn.__signature__ = sig.replace(parameters=params)
        return fn

    return deco


def _field_value(value: object) -> object:
    """An option's value as the config field holds it (an Enum choice as its string)."""
    return value.value if isinstance(value, Enum) else value


def _given(ctx: typer.Context, name: str) -> bool:
    """Whether option ``name`` was given on the command line (not left at its default)."""
    return getattr(ctx.get_parameter_source(name), "name", "") == "COMMANDLINE"


class Window(str, Enum):
    """How a phase tempo becomes chunk indices (``retime --window``)."""

    start = "start"
    integrated = "integrated"


class Share(str, Enum):
    """Whose tempo a phase gets (``tempo --share``)."""

    episode = "episode"
    phase = "phase"


TaskName = Enum("TaskName", {n: n for n in sim_tasks.names()}, type=str)
"""The simulated tasks (:mod:`egospeedup.sim.tasks`), as ``--task`` choices."""


ExecHistory = Enum("ExecHistory", {h: h for h in HISTORIES}, type=str)
"""``eval --exec-history`` (:data:`egospeedup.execution.history.HISTORIES`)."""


_STATE = {"interrupt_reported": False}
"""Set by a command that reports its own Ctrl-C (train: what it saved)."""


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default ``sys.argv[1:]``) and return the exit code."""
    args = list(sys.argv[1:] if argv is None else argv)
    sub = next((a for a in args if not a.startswith("-")), "")
    prog = f"egospeedup {sub}".strip() if sub in _command_names() else "egospeedup"
    _STATE["interrupt_reported"] = False
    try:
        rv = app(args=args, prog_name="egospeedup", standalone_mode=False)
        if rv == 130 and not _STATE["interrupt_reported"]:  # typer turns Ctrl-C into Exit(130)
            _fail(prog, "interrupted; no output was written")
        return rv if isinstance(rv, int) else 0
    except EgoSpeedupError as exc:
        _fail(prog, str(exc))
        return exc.exit_code
    except _OptionError as exc:  # option parsing (click's ClickException)
        if type(exc).__name__ == "NoArgsIsHelpError":
            typer.echo(exc.format_message())
            return 0
        ctx = getattr(exc, "ctx", None)
        path = ctx.command_path if ctx is not None else prog
        _fail(path, f"{_plain(exc.format_message())} (see '{path} --help')")
        return getattr(exc, "exit_code", 2)
    except (KeyboardInterrupt, typer.Abort):
        _fail(prog, "interrupted; no output was written")
        return 130
    except ModuleNotFoundError as exc:  # a light install without the extra a command needs
        message = missing_extra(exc)
        if message is None:
            raise
        _fail(prog, message)
        return 1
    except OSError as exc:  # e.g. an unwritable output folder
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        _fail(prog, f"{where}{exc.strerror or exc}")
        return 1


def _fail(prog: str, message: str) -> None:
    print(f"{prog}: error: {' '.join(message.split())}", file=sys.stderr)


_VALIDATOR_WORDING = (
    ("Value error, ", ""),
    ("Input should be greater than or equal to ", "expected a number >= "),
    ("Input should be less than or equal to ", "expected a number <= "),
    (
        "Input should be a valid integer, unable to parse string as an integer",
        "expected an integer",
    ),
    ("Input should be a valid number, unable to parse string as a number", "expected a number"),
)
"""typer 0.29 validates options with pydantic and passes its wording through."""


def _plain(message: str) -> str:
    """An option error in the tool's words rather than the validator library's."""
    for theirs, ours in _VALIDATOR_WORDING:
        message = message.replace(theirs, ours)
    return message


def _command_names() -> set[str]:
    return {c.name or c.callback.__name__ for c in app.registered_commands}


def run() -> None:
    """Console-script entry point."""
    raise SystemExit(main())


def _reflow(doc: str) -> str:
    """A docstring as help text: the line breaks inside a paragraph become spaces (rich
    keeps them, so sentences broke mid-line), paragraphs stay apart."""
    return "\n\n".join(" ".join(p.split()) for p in inspect.cleandoc(doc).split("\n\n"))
