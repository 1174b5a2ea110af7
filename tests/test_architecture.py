"""The layout's rules (docs/architecture.md), checked on the source.

* No import cycle among the project's modules, counting imports inside functions.
* The engine side (``tigrain``) never imports ``analysis``; ``apps`` are not imported by
  the library.
* The light entry points import no Taichi.
* No module is over about 800 lines; no ``sys.path`` edit anywhere; no file names the
  ``shared/`` folder that the repository does not contain.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("tigrain", "analysis", "apps", "benchmarks", "examples")


def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in (ROOT / pkg).rglob("*.py"):
            parts = p.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = p
    return out


def imports(name: str, path: Path, known: dict[str, Path]) -> set[str]:
    """The project modules ``name`` imports anywhere in its source (functions included)."""
    tree = ast.parse(path.read_text())
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()

    def resolve(target: str) -> None:
        while target and target not in known:
            target = target.rpartition(".")[0]
        if target and target != name:
            found.add(target)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                resolve(alias.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            for alias in node.names:
                full = f"{mod}.{alias.name}"
                resolve(full if full in known else mod)
    return found


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    known = modules()
    return {name: imports(name, path, known) for name, path in known.items()}


def test_no_import_cycle(graph):
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    assert cycles == []


def test_the_library_imports_neither_analysis_nor_apps(graph):
    bad = [(a, b) for a, targets in graph.items() for b in targets
           if a.split(".")[0] == "tigrain" and b.split(".")[0] in ("analysis", "apps")]
    bad += [(a, b) for a, targets in graph.items() for b in targets
            if a.split(".")[0] == "analysis" and b.split(".")[0] == "apps"]
    assert bad == []


@pytest.mark.parametrize("module", ["tigrain", "tigrain.engine", "tigrain.io.schema",
                                    "tigrain.protocol.checkpoint", "tigrain.sweep",
                                    "analysis.io", "analysis.figures", "analysis.readings"])
def test_light_entry_points_import_no_taichi(module):
    code = f"import sys, {module}; assert 'taichi' not in sys.modules, 'taichi imported'"
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=120)


def test_modules_stay_small():
    long = {str(p.relative_to(ROOT)): n for p in modules().values()
            if (n := len(p.read_text().splitlines())) > 820}
    assert long == {}


def test_no_sys_path_edits_and_no_shared_folder():
    here = Path(__file__).resolve()
    files = [p for p in ROOT.rglob("*") if p.is_file() and p.suffix in (".py", ".md", ".toml",
                                                                       ".sh")
             and not any(part.startswith(".") or part in ("runs", "build") for part in
                         p.relative_to(ROOT).parts) and p != here]
    edits = [str(p.relative_to(ROOT)) for p in files if p.suffix == ".py"
             and ("sys.path.insert" in p.read_text() or "sys.path.append" in p.read_text())]
    shared = [str(p.relative_to(ROOT)) for p in files if "shared/" in p.read_text()]
    assert edits == [] and shared == []
