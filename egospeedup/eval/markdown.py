"""Tables as text: aligned for the terminal, markdown pipe tables for files. The one
leaf every report module draws with (nothing here imports the others)."""

from __future__ import annotations

from collections.abc import Sequence


def render(
    header: Sequence[str],
    rows: Sequence[Sequence[object]],
    *,
    title: str = "",
    notes: Sequence[str] = (),
    markdown: bool = False,
) -> str:
    """A table as aligned text (terminal) or as a markdown pipe table (files).

    Cells may carry ``**bold**`` and ``*`` marks; in text they print as they are.
    """
    if not markdown:
        from egospeedup.display import format_table

        body = format_table(header, rows, title)
        return body + "".join(f"\n{n}" for n in notes)
    esc = lambda c: str(c).replace("|", "\\|")
    lines = [f"# {title}", ""] if title else []
    lines.append("| " + " | ".join(esc(h) for h in header) + " |")
    lines.append("| " + " | ".join("---" for _ in header) + " |")
    lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
    if notes:
        lines += ["", *notes]
    return "\n".join(lines) + "\n"
