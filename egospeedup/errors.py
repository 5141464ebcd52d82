"""The project's error hierarchy.

Library code raises these; only :mod:`egospeedup.cli` turns them into a one-line
message on stderr and a non-zero exit code. Every message names the file and the
place in it (episode, CSV line) and says what was expected.
"""

from __future__ import annotations

from pathlib import Path


class EgoSpeedupError(Exception):
    """Base class of every error egospeedup reports to a user."""

    exit_code: int = 1


class InputError(EgoSpeedupError):
    """An input file is missing, unreadable, malformed or inconsistent.

    Args:
        path: the offending file.
        where: the place inside it, e.g. ``"episode 'demo_3'"`` or ``"line 7"``;
            empty when the problem concerns the file as a whole.
        message: what is wrong and what was expected.
    """

    def __init__(self, path: str | Path, where: str, message: str) -> None:
        self.path = str(path)
        self.where = where
        self.message = message
        location = f"{self.path}: {where}" if where else self.path
        super().__init__(f"{location}: {message}")

    def __reduce__(self):  # picklable across processes (train --jobs)
        return (type(self), (self.path, self.where, self.message))


class UsageError(EgoSpeedupError):
    """Options that are inconsistent with each other or with the inputs."""

    exit_code = 2


class DemonstratorError(EgoSpeedupError):
    """A simulated demonstrator failed too often to record the demonstrations asked for
    (``egospeedup collect``): nothing is written."""
