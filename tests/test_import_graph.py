"""The import graph of bapp has no cycle, and the figure stage reads data, not the simulation.

Every ``import`` of a module of bapp counts, at module level or inside a function: a cycle
hidden behind a function-level import is still a cycle of the design (docs/DESIGN: "cycles
are design smells"). Only imports under ``if TYPE_CHECKING:`` are left out: they never run.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path


from conftest import REPO, subprocess_env

PKG = REPO / "bapp"
#: the one module of the figure stage that replays a mission by design (Fig. 1, the animation)
REPLAY = "bapp.figures.mission_view"
SIMULATION = ("bapp.model.planners", "bapp.model.mission", "bapp.model.team")


def _modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PKG.rglob("*.py")):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    """The module of bapp that importing ``name`` loads last (a name inside a module: that module)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


class _Imports(ast.NodeVisitor):
    def __init__(self, module: str, is_package: bool) -> None:
        self.module, self.package = module, module if is_package else module.rpartition(".")[0]
        self.found: set[str] = set()

    def visit_If(self, node: ast.If) -> None:
        test = node.test
        if (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
                isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"):
            for child in node.orelse:
                self.visit(child)
            return
        self.generic_visit(node)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(alias.name)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            base = self.package
            for _ in range(node.level - 1):
                base = base.rpartition(".")[0]
            base = f"{base}.{node.module}" if node.module else base
        else:
            base = node.module or ""
        for alias in node.names:  # `from . import registry` imports the module bapp.model.registry
            self._add(f"{base}.{alias.name}" if f"{base}.{alias.name}" in MODULES else base)

    def _add(self, name: str) -> None:
        target = _resolve(name) if name == "bapp" or name.startswith("bapp.") else None
        if target is not None and target != self.module:
            self.found.add(target)


def import_graph() -> dict[str, set[str]]:
    graph = {}
    for module, path in MODULES.items():
        visitor = _Imports(module, path.name == "__init__.py")
        visitor.visit(ast.parse(path.read_text(), str(path)))
        graph[module] = visitor.found
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def reachable(graph: dict[str, set[str]], start: str, avoid: str | None = None) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        v = todo.pop()
        for w in graph.get(v, ()):
            if w not in seen and w != avoid:
                seen.add(w)
                todo.append(w)
    return seen


def test_the_checker_sees_function_level_imports_and_cycles():
    code = "def f():\n    from . import config\n"
    v = _Imports("bapp.model.registry", False)
    v.visit(ast.parse(code))
    assert v.found == {"bapp.model.config"}
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_bapp_has_no_import_cycle():
    graph = import_graph()
    assert len(graph) > 30 and "bapp.model.config" in graph["bapp.model.planners"]  # it reads the real tree
    assert cycles(graph) == []


def test_the_registry_imports_neither_planners_nor_configs():
    assert import_graph()["bapp.model.registry"] <= {"bapp.model.base"}
    assert not reachable(import_graph(), "bapp.model.registry") & {"bapp.model.planners", "bapp.model.config"}


def test_the_figure_stage_imports_the_simulation_only_through_the_replay_module():
    graph = import_graph()
    direct = sorted(m for m, deps in graph.items() if m.startswith("bapp.figures") and deps & set(SIMULATION))
    assert direct == [REPLAY]
    for module in MODULES:
        if module.startswith("bapp.figures") and module != REPLAY:
            assert not reachable(graph, module, avoid=REPLAY) & set(SIMULATION), module


def test_drawing_fig3_and_its_report_loads_neither_planners_nor_mission(tmp_path):
    """At run time too: the labels and colours come from the registry's data, not the classes."""
    code = textwrap.dedent(f"""
        import sys
        import pandas as pd
        from figures_helpers import fig3_frame
        from bapp.figures import fig3, style
        fig = fig3.build_fig3(fig3_frame())
        labels = sorted(l.get_label() for l in fig.axes[0].get_lines())
        assert "BAPP-TID" in labels, labels
        print(sorted(m for m in {SIMULATION!r} if m in sys.modules))
    """)
    env = subprocess_env()
    env["PYTHONPATH"] = f"{REPO / 'tests'}:{env['PYTHONPATH']}"
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() == "[]"
