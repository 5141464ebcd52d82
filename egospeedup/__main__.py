"""``python -m egospeedup`` is the ``egospeedup`` command."""

from egospeedup.cli import run

run()
