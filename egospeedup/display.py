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
