"""Atomic outputs: write to a temporary file beside the target, rename on success.

An error (or Ctrl-C) part-way leaves the target exactly as it was: absent, or the
previous version. Every writer in egospeedup goes through :func:`atomic_output`.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterable, Iterator
from pathlib import Path

from egospeedup.errors import UsageError


def same_file(a: str | Path, b: str | Path) -> bool:
    """True when ``a`` and ``b`` name the same file (following links), existing or not."""
    a, b = Path(a), Path(b)
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def check_output_path(
    out: str | Path, inputs: Iterable[str | Path | None], *, force: bool = True
) -> Path:
    """Refuse an output path that is one of the inputs (it would be overwritten), a
    folder, or, with ``force=False`` (a command without ``--force``), an existing file.

    Raises:
        UsageError: if ``out`` is the same file as any of ``inputs``, an existing folder,
            or an existing file that ``force`` does not allow to replace.
    """
    out = Path(out)
    for src in inputs:
        if src is not None and same_file(out, src):
            raise UsageError(f"output {out} is the same file as input {src}; choose another path")
    if out.is_dir():
        raise UsageError(f"output {out} is a folder; expected a file path")
    if not force and out.exists():
        raise UsageError(f"{out} already exists; pass --force to replace it")
    return out


@contextlib.contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in ``path``'s folder; rename it onto ``path`` on success.

    The folder is created if needed. On any exception the temporary file is removed and
    ``path`` is left untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def copy_file(src: str | Path, dst: str | Path) -> None:
    """Copy a file's bytes as fast as the OS allows.

    Uses ``os.copy_file_range`` (an in-kernel copy, what ``cp`` does on Linux) and falls
    back to :func:`shutil.copyfile` where it is unsupported.
    """
    import shutil

    try:
        with open(src, "rb") as fi, open(dst, "wb") as fo:
            remaining = os.fstat(fi.fileno()).st_size
            while remaining > 0:
                n = os.copy_file_range(fi.fileno(), fo.fileno(), remaining)
                if n == 0:
                    break
                remaining -= n
            if remaining == 0:
                return
    except (AttributeError, OSError):
        pass
    shutil.copyfile(src, dst)
