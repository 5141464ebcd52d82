"""The house's shape: no import circle anywhere in the package (a module-level or a
function-level import alike), so each layer can be read and used from below."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "egospeedup"


def import_graph() -> dict[str, set[str]]:
    """module -> the package's modules it imports (at any depth of its code)."""
    mods = {}
    for p in PACKAGE.rglob("*.py"):
        name = ".".join(p.relative_to(PACKAGE.parent).with_suffix("").parts)
        mods[name.removesuffix(".__init__")] = p
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, p in mods.items():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    graph[m].add(sub if sub in mods else node.module)
            elif isinstance(node, ast.Import):
                graph[m].update(a.name for a in node.names)
        graph[m] = {t for t in graph[m] if t in mods and t != m}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_checker_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_import_circle_in_the_package():
    graph = import_graph()
    assert "egospeedup.eval.markdown" in graph["egospeedup.eval.exec_report"]
    assert cycles(graph) == []


def test_the_training_loop_imports_nothing_above_it():
    """policy/ (the one training loop) never imports methods/ (which configures it): its
    target families come from its own registry and the installed entry points."""
    graph = import_graph()
    up = {
        (m, t)
        for m, targets in graph.items()
        if m.startswith("egospeedup.policy")
        for t in targets
        if t.startswith(("egospeedup.methods", "egospeedup.eval", "egospeedup.cli"))
    }
    assert up == set()


def test_the_tools_families_are_installed_entry_points():
    from egospeedup.policy.targets import ENTRY_POINTS, families

    found = families()
    assert {"chunks", "speedaug", "autospeed"} <= set(found), ENTRY_POINTS
    assert found["chunks"] == "egospeedup.methods.chunks:FileChunks"


def test_the_registry_and_the_training_loop_agree_on_each_methods_family():
    """Each method's family as the registry names it is the family the training loop
    resolves from the same training options."""
    from egospeedup import methods as M
    from egospeedup.policy.config import TrainConfig
    from egospeedup.policy.targets import targets_for

    for m in M.REGISTRY.values():
        if m.run is not None:  # an execution-time method trains nothing
            continue
        cfg = TrainConfig(
            targets=m.fit.targets,
            speed_aug=list(m.fit.speed_aug) if m.fit.speed_aug else None,
            autospeed=list(m.fit.autospeed) if m.fit.autospeed else None,
        )
        assert targets_for(cfg).name == m.family, m.label
