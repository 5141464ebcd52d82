"""Config fields that are command-line options: one declaration gives the dataclass
default, the option's flag, help, group and bounds (``TrainConfig``,
``HumanSegmentConfig``; the CLI reads them in ``cli._config_options``)."""

from __future__ import annotations

from dataclasses import field
from typing import Any


def option(
    default: Any = None,
    *,
    help: str,
    panel: str,
    flag: str | None = None,
    min: float | None = None,
    max: float | None = None,
    choices: tuple[str, ...] | None = None,
    default_factory: Any = None,
    metavar: str | None = None,
) -> Any:
    """A config dataclass field that a command exposes as an option: its help line, its
    group in ``--help`` (``panel``), its flag (default ``--field-name``), bounds or
    choices. The CLI builds the option from this alone (``cli._config_options``)."""
    meta = {
        "cli": {
            "help": help,
            "panel": panel,
            "flag": flag,
            "min": min,
            "max": max,
            "choices": choices,
            "metavar": metavar,
        }
    }
    if default_factory is not None:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)
