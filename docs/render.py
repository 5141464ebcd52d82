"""Fill the generated tables into the docs: every block

    <!-- include: runs/paper/table1.md -->
    ...
    <!-- end include -->

in docs/*.md and README.md gets the current text of that file (a table `egospeedup
report` wrote from the tracked eval.json files), so no result is typed by hand.
``--check`` changes nothing and exits 1 naming each block that differs (the test suite
runs it). Run from the project root: ``python docs/render.py`` (``make docs``).
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BLOCK = re.compile(
    r"(<!-- include: (?P<path>\S+) -->\n)(?P<body>.*?)(<!-- end include -->)", re.DOTALL
)


def pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def render(text: str, page: Path) -> tuple[str, list[str]]:
    """``text`` with every include block refreshed, and the paths that were missing."""
    missing: list[str] = []

    def fill(m: re.Match) -> str:
        src = ROOT / m.group("path")
        if not src.is_file():
            missing.append(f"{page.relative_to(ROOT)}: {m.group('path')} does not exist")
            return m.group(0)
        body = src.read_text(encoding="utf-8")
        body = re.sub(r"^# ", "#### ", body, flags=re.MULTILINE)  # a table's title, not a page's
        return m.group(1) + body.rstrip("\n") + "\n" + m.group(4)

    return BLOCK.sub(fill, text), missing


def main(argv: list[str]) -> int:
    check = "--check" in argv
    stale, errors = [], []
    for page in pages():
        old = page.read_text(encoding="utf-8")
        new, missing = render(old, page)
        errors += missing
        if new != old:
            stale.append(str(page.relative_to(ROOT)))
            if not check:
                page.write_text(new, encoding="utf-8")
    for e in errors:
        print(f"render: {e}", file=sys.stderr)
    if check and stale:
        print(f"render: out of date: {', '.join(stale)} (run make docs)", file=sys.stderr)
        return 1
    if not check:
        for s in stale:
            print(f"updated {s}")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
