"""The import graph of our packages: no cycles, at module level or inside functions, and
imports inside functions only where they keep a heavy library out of a light import.

Read from the source (``ast``), not by importing, so an import inside a function counts
although it never ran. An edge goes to the module an import names: ``from vision.tracking
import BallTracker`` is an edge to ``vision.tracking``, ``from vision.tracking import
tracker`` (a submodule) to ``vision.tracking.tracker``.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("armstrike", "kinematics", "sim", "datagen", "vision", "rl")
HEAVY = frozenset({
    "torch", "torchvision", "segmentation_models_pytorch", "stable_baselines3", "sb3_contrib",
    "onnx", "onnxruntime", "openvino", "nncf", "matplotlib", "albumentations", "cv2", "pybullet", "ray", "optuna",
    "tensorboard", "imageio", "tyro", "tqdm", "safetensors", "nbclient", "nbformat", "gymnasium",
    "importlinter", "grimp", "scipy", "PIL", "sqlalchemy",
})
"""Libraries whose import costs enough (or that are optional enough) to load only when used."""


@dataclass(frozen=True)
class Import:
    source: str
    target: str
    line: int
    in_function: bool


def modules(root: Path = ROOT) -> dict[str, Path]:
    """Every module of our packages, by dotted name."""
    out = {}
    for pkg in PACKAGES:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _resolve(name: str, known: dict[str, Path]) -> str | None:
    while name and name not in known:
        name = name.rpartition(".")[0]
    return name or None


def imports(known: dict[str, Path]) -> list[Import]:
    """Every import statement in our modules, resolved to a first-party module or, for a
    third-party one, its top-level name."""
    found = []
    for mod, path in known.items():
        tree = ast.parse(path.read_text(), str(path))
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        in_func: set[int] = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                in_func.update(id(n) for n in ast.walk(node) if n is not node)
        for node in ast.walk(tree):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(package.split(".")[:len(package.split(".")) - node.level + 1] + ([base] if base else []))
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
            for name in names:
                target = _resolve(name, known) if name.split(".")[0] in PACKAGES else name.split(".")[0]
                if target and target != mod:
                    found.append(Import(mod, target, node.lineno, id(node) in in_func))
    return found


def cycles(edges: list[Import]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        if e.target.split(".")[0] in PACKAGES:
            graph.setdefault(e.source, set()).add(e.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    sys.setrecursionlimit(10_000)

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def heavy_modules(edges: list[Import]) -> set[str]:
    """Our modules that import a heavy library at module level, themselves or through ours."""
    top: dict[str, set[str]] = {}
    for e in edges:
        if not e.in_function:
            top.setdefault(e.source, set()).add(e.target)
    heavy = {m for m, ts in top.items() if ts & HEAVY}
    changed = True
    while changed:
        changed = False
        for m, ts in top.items():
            if m not in heavy and ts & heavy:
                heavy.add(m)
                changed = True
    return heavy


def lazy_import_violations(edges: list[Import]) -> list[str]:
    """Imports inside functions of anything but a heavy library or one of our heavy modules."""
    heavy = heavy_modules(edges)
    bad = []
    for e in edges:
        if not e.in_function:
            continue
        ours = e.target.split(".")[0] in PACKAGES
        if (ours and e.target not in heavy) or (not ours and e.target not in HEAVY):
            bad.append(f"{e.source}:{e.line} imports {e.target} inside a function")
    return bad


def test_no_import_cycles_at_module_level_or_inside_functions() -> None:
    found = cycles(imports(modules()))
    assert not found, "import cycles (move the shared piece to a module both import):\n" + "\n".join(
        " <-> ".join(c) for c in found)


def test_functions_import_only_heavy_libraries() -> None:
    bad = lazy_import_violations(imports(modules()))
    assert not bad, "import these at the top of the module:\n" + "\n".join(bad)


def test_the_checks_find_a_cycle_and_a_hidden_import(tmp_path: Path) -> None:
    """Both checks fail on a tree made to break them, so their passing above means something."""
    pkg = tmp_path / "vision"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from vision.b import g\n\ndef f():\n    return g\n")
    (pkg / "b.py").write_text("import json\n\ndef g():\n    from vision import a\n    import os\n    return a, os\n")
    edges = imports(modules(tmp_path))
    assert cycles(edges) == [["vision.a", "vision.b"]]
    assert lazy_import_violations(edges) == ["vision.b:4 imports vision.a inside a function",
                                             "vision.b:5 imports os inside a function"]
