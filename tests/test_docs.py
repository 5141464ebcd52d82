"""The docs' tables are the files `egospeedup report` wrote, never typed by hand."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _render_module():
    spec = importlib.util.spec_from_file_location("render", ROOT / "docs" / "render.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_included_table_equals_its_generated_file():
    r = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "render.py"), "--check"],
        capture_output=True, text=True, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr


def test_render_fills_a_block_and_reports_a_missing_file(tmp_path, monkeypatch):
    mod = _render_module()
    monkeypatch.setattr(mod, "ROOT", tmp_path)
    (tmp_path / "t.md").write_text("# Table I\n\n| a | b |\n| --- | --- |\n| 1 | 2 |\n")
    page = tmp_path / "page.md"
    text = "intro\n<!-- include: t.md -->\nstale\n<!-- end include -->\nafter\n"
    new, missing = mod.render(text, page)
    assert new == (
        "intro\n<!-- include: t.md -->\n#### Table I\n\n| a | b |\n| --- | --- |\n| 1 | 2 |\n"
        "<!-- end include -->\nafter\n"
    )
    assert missing == [] and mod.render(new, page)[0] == new
    _, missing = mod.render("<!-- include: nope.md -->\n<!-- end include -->\n", page)
    assert missing == ["page.md: nope.md does not exist"]
