"""Plain-text tables for the terminal (no heavy imports)."""

from __future__ import annotations

from collections.abc import Sequence


def format_table(header: Sequence[str], rows: Sequence[Sequence[object]], title: str = "") -> str:
    """Align ``rows`` under ``header``; text columns left, numeric columns right."""
    cells = [[str(c) for c in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]

    def numeric(i: int) -> bool:
        vals = [r[i].rstrip("x%s").replace(".", "", 1).lstrip("+-") for r in cells[1:]]
        return bool(vals) and all(v.isdigit() for v in vals if v not in ("", "-"))

    right = [numeric(i) for i in range(len(header))]

    def line(r: Sequence[str]) -> str:
        return "  ".join(
            c.rjust(w) if ra else c.ljust(w) for c, w, ra in zip(r, widths, right)
        ).rstrip()

    out = [title] if title else []
    out += [line(cells[0]), "  ".join("-" * w for w in widths)]
    out += [line(r) for r in cells[1:]]
    return "\n".join(out)


class _LineProgress:
    """Progress for logs: one line on stderr every ``step`` percent (no terminal needed).

    Like tqdm's ``delay``, nothing is printed during the first ``delay`` seconds, so work
    that ends sooner (a retime of a small file) leaves the log clean; ``clock`` is the time
    source (seconds), for tests."""

    def __init__(
        self, total: int, desc: str, unit: str, step: int = 10, delay: float = 2.0, clock=None
    ) -> None:
        import time

        self.total, self.desc, self.unit, self.step = max(total, 1), desc, unit, step
        self.clock = clock or time.monotonic
        self.start, self.delay = self.clock(), delay
        self.n = 0
        self._next = step

    def update(self, k: int = 1) -> None:
        import sys

        self.n += k
        pct = 100 * self.n // self.total
        if pct >= self._next or self.n == self.total:
            if self.clock() - self.start >= self.delay:
                print(f"{self.desc}: {self.n}/{self.total} {self.unit}s ({pct}%)", file=sys.stderr)
            while self._next <= pct:
                self._next += self.step

    def set_postfix_str(self, s: str) -> None:  # tqdm's API; lines carry no postfix
        pass

    def close(self) -> None:
        pass


class _NoProgress:
    """The progress API, showing nothing."""

    def update(self, k: int = 1) -> None:
        pass

    def set_postfix_str(self, s: str) -> None:
        pass

    def close(self) -> None:
        pass


class progress_bar:
    """A progress bar on stderr: tqdm on a terminal, a line every 10 % otherwise (so logs
    under nohup or CI show progress), nothing when ``enabled`` is false."""

    def __init__(self, total: int, desc: str, unit: str = "it", enabled: bool = True) -> None:
        import sys

        if not enabled:
            self.bar = _NoProgress()
        elif sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit)
        else:
            self.bar = _LineProgress(total, desc, unit)

    def __enter__(self):
        return self.bar

    def __exit__(self, *exc) -> None:
        self.bar.close()
