"""The project's layering, read from the source with ``ast`` (imports at module and at function level).

* ``multifinger/`` (simulation core) imports no RL framework (torchrl, tensordict, gymnasium, pettingzoo)
  and nothing above it (envs, agents, scripts); torch only in ``multifinger/vision`` (GG-CNN);
* ``envs/`` (facades over the core) import neither agents nor scripts;
* ``agents/`` never import pybullet (the physics stays behind ``multifinger``) nor scripts;
* a script imports no other script (``scripts.x`` or, with ``scripts/`` on ``sys.path``, a sibling's name);
* the project's modules have no import cycle.
"""

from __future__ import annotations

import ast
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("multifinger", "envs", "agents", "scripts")
RL_FRAMEWORKS = ("torchrl", "tensordict", "gymnasium", "gym", "pettingzoo")
PYBULLET = ("pybullet", "pybullet_data", "pybullet_utils")
# folder → top-level import names it must not use
FORBIDDEN = {"multifinger": ("envs", "agents", "scripts", "torch") + RL_FRAMEWORKS,
             "envs": ("agents", "scripts"),
             "agents": ("scripts",) + PYBULLET}
ALLOWED = {"multifinger/vision": ("torch",)}  # GG-CNN runs on torch


@dataclass(frozen=True)
class Import:
    file: str  # relative to the tree's root
    line: int
    name: str  # the imported module, absolute (``from a import b`` gives ``a.b`` when that is a module)
    type_only: bool = False  # inside ``if TYPE_CHECKING:``: never executed, so no runtime cycle (layer rules still apply)

    def __str__(self) -> str:
        return f"{self.file}:{self.line} imports {self.name}"


def _module_name(rel: Path) -> str:
    parts = rel.with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_modules(root: Path) -> dict[str, Path]:
    """Dotted name → file of every ``.py`` under the layers' folders (scripts as ``scripts.<name>``)."""
    out = {}
    for layer in LAYERS:
        for path in sorted((root / layer).rglob("*.py")):
            out[_module_name(path.relative_to(root))] = path
    return out


def imports_of(root: Path, path: Path, modules: dict[str, Path]) -> list[Import]:
    """Every import statement in ``path`` (any depth: module, function, class, try blocks)."""
    rel = path.relative_to(root)
    mod = _module_name(rel)
    package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    in_scripts = rel.parts[0] == "scripts"
    out = []
    tree = ast.parse(path.read_text(), filename=str(path))
    type_only = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and _is_type_checking(node.test)
                 for stmt in node.body for n in ast.walk(stmt)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                name = alias.name
                if in_scripts and f"scripts.{name.split('.')[0]}" in modules:  # scripts/ is on sys.path
                    name = f"scripts.{name}"
                out.append(Import(str(rel), node.lineno, name, id(node) in type_only))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module
                if in_scripts and f"scripts.{base.split('.')[0]}" in modules:
                    base = f"scripts.{base}"
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                out.append(Import(str(rel), node.lineno, sub if sub in modules else base, id(node) in type_only))
    return out


def _is_type_checking(test: ast.expr) -> bool:
    """``TYPE_CHECKING`` or ``typing.TYPE_CHECKING``."""
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def all_imports(root: Path) -> tuple[dict[str, Path], list[Import]]:
    modules = project_modules(root)
    return modules, [imp for path in modules.values() for imp in imports_of(root, path, modules)]


def layer_violations(root: Path) -> list[str]:
    """The imports that break the folder rules, as ``file:line imports name (rule)``."""
    _, imports = all_imports(root)
    out = []
    for imp in imports:
        folder = Path(imp.file).parts[0]
        top = imp.name.split(".")[0]
        allowed = next((names for prefix, names in ALLOWED.items() if imp.file.startswith(prefix + "/")), ())
        if top in FORBIDDEN.get(folder, ()) and top not in allowed:
            out.append(f"{imp} ({folder}/ must not import {top})")
        if folder == "scripts" and top == "scripts":
            out.append(f"{imp} (a script must not import another script)")
    return sorted(set(out))  # ``from a import b, c`` is one import of ``a`` per name


def _strongly_connected(graph: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative)."""
    index, low, on_stack, stack, comps, counter = {}, {}, set(), [], [], [0]
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter[0]
                    counter[0] += 1
                    stack.append(nxt)
                    on_stack.add(nxt)
                    work.append((nxt, iter(sorted(graph[nxt]))))
                elif nxt in on_stack:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                comps.append(sorted(comp))
    return comps


def import_cycles(root: Path) -> list[str]:
    """One line per cycle (a strongly connected group of modules), listing every import among its modules."""
    modules, imports = all_imports(root)
    edges: dict[str, set[str]] = {m: set() for m in modules}
    where: dict[tuple[str, str], list[Import]] = {}
    for imp in imports:
        src = _module_name(Path(imp.file))
        if imp.name in modules and imp.name != src and not imp.type_only:
            edges[src].add(imp.name)
            where.setdefault((src, imp.name), []).append(imp)
    out = []
    for comp in _strongly_connected(edges):
        if len(comp) < 2:
            continue
        inside = {str(i) for a in comp for b in comp for i in where.get((a, b), [])}
        out.append(f"cycle {' <-> '.join(comp)}: " + "; ".join(sorted(inside)))
    return sorted(out)


# ------------------------------------------------------------------ the project
def _fail_with(found: list[str], what: str) -> None:
    if found:
        pytest.fail(f"{len(found)} {what}:\n" + "\n".join(found), pytrace=False)


@pytest.mark.parametrize("layer", ["multifinger", "envs", "agents", "scripts"])
def test_layer_imports(layer):
    _fail_with([v for v in layer_violations(ROOT) if v.startswith(layer + "/")], f"forbidden imports in {layer}/")


def test_no_import_cycles():
    _fail_with(import_cycles(ROOT), "import cycles")


# ------------------------------------------------------------------ the checker itself
def _write(root: Path, rel: str, text: str) -> None:
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_checker_on_a_small_tree(tmp_path):
    for layer in LAYERS[:3]:
        _write(tmp_path, f"{layer}/__init__.py", "")
    _write(tmp_path, "multifinger/core.py", "import numpy\nfrom multifinger import stats\n")
    _write(tmp_path, "multifinger/stats.py", "import math\n")
    _write(tmp_path, "multifinger/vision/__init__.py", "")
    _write(tmp_path, "multifinger/vision/net.py", "import torch\nfrom .. import core\nfrom . import other\n")
    _write(tmp_path, "multifinger/vision/other.py", "")
    _write(tmp_path, "envs/env.py", "import gymnasium\nimport pybullet\nfrom multifinger.core import x\n")
    _write(tmp_path, "agents/sac.py", "import torch, torchrl\nfrom envs import env\n")
    _write(tmp_path, "scripts/a.py", "import sys\nfrom multifinger import stats\nimport agents.sac\n")
    _write(tmp_path, "scripts/b.py", "import numpy\n")
    assert layer_violations(tmp_path) == [] and import_cycles(tmp_path) == []
    _, imports = all_imports(tmp_path)
    assert {str(i) for i in imports if i.file == "multifinger/vision/net.py"} == {
        "multifinger/vision/net.py:1 imports torch", "multifinger/vision/net.py:2 imports multifinger.core",
        "multifinger/vision/net.py:3 imports multifinger.vision.other"}

    # one violation of each rule, at function level where the rule allows it
    _write(tmp_path, "multifinger/core.py", "import numpy\nfrom multifinger import stats\n\n\n"
                                            "def f():\n    import torch\n    from agents import sac\n")
    _write(tmp_path, "envs/env.py", "import gymnasium\n\n\ndef g():\n    from agents.sac import x\n")
    _write(tmp_path, "agents/sac.py", "import torch\ntry:\n    import pybullet_data\nexcept ImportError:\n    pass\n")
    _write(tmp_path, "scripts/a.py", "import b\nfrom scripts.b import main\n")
    assert layer_violations(tmp_path) == sorted([
        "multifinger/core.py:6 imports torch (multifinger/ must not import torch)",
        "multifinger/core.py:7 imports agents.sac (multifinger/ must not import agents)",
        "envs/env.py:5 imports agents.sac (envs/ must not import agents)",
        "agents/sac.py:3 imports pybullet_data (agents/ must not import pybullet_data)",
        "scripts/a.py:1 imports scripts.b (a script must not import another script)",
        "scripts/a.py:2 imports scripts.b (a script must not import another script)"])

    # a cycle of three modules closed by a function-level relative import
    _write(tmp_path, "multifinger/stats.py", "def h():\n    from .vision import net\n")
    assert import_cycles(tmp_path) == [
        "cycle multifinger.core <-> multifinger.stats <-> multifinger.vision.net: "
        "multifinger/core.py:2 imports multifinger.stats; multifinger/stats.py:2 imports multifinger.vision.net; "
        "multifinger/vision/net.py:2 imports multifinger.core"]
    # an import under ``if TYPE_CHECKING:`` closes no runtime cycle, but still counts for the folder rules
    _write(tmp_path, "multifinger/stats.py", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                                             "    from .vision import net\n    import agents.sac\n")
    assert import_cycles(tmp_path) == []
    assert "multifinger/stats.py:4 imports agents.sac (multifinger/ must not import agents)" in layer_violations(tmp_path)


def test_checker_catches_violations_injected_into_a_copy_of_the_project(tmp_path):
    for layer in LAYERS:
        shutil.copytree(ROOT / layer, tmp_path / layer, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"),
                        dirs_exist_ok=False)
    before_layers, before_cycles = set(layer_violations(tmp_path)), set(import_cycles(tmp_path))
    assert before_layers == set(layer_violations(ROOT))  # the copy reads as the project

    def append(rel: str, text: str) -> int:
        """Append ``text`` (ending in its import line) to ``rel``; the line number of that import."""
        path = tmp_path / rel
        path.write_text(path.read_text().rstrip("\n") + "\n" + text)
        return len(path.read_text().splitlines())

    line_mf = append("multifinger/geometry.py", "\n\ndef _injected():\n    import pettingzoo\n")
    line_ag = append("agents/baseline.py", "\n\ndef _injected():\n    import pybullet as pb\n")
    line_sc = append("scripts/soak.py", "import probe_memory\n")
    _write(tmp_path, "multifinger/_injected_a.py", "from multifinger import _injected_b\n")
    _write(tmp_path, "multifinger/_injected_b.py", "def f():\n    from . import _injected_a\n")
    new_layers = set(layer_violations(tmp_path)) - before_layers
    assert new_layers == {
        f"multifinger/geometry.py:{line_mf} imports pettingzoo (multifinger/ must not import pettingzoo)",
        f"agents/baseline.py:{line_ag} imports pybullet (agents/ must not import pybullet)",
        f"scripts/soak.py:{line_sc} imports scripts.probe_memory (a script must not import another script)"}
    assert set(import_cycles(tmp_path)) - before_cycles == {
        "cycle multifinger._injected_a <-> multifinger._injected_b: multifinger/_injected_a.py:1 imports "
        "multifinger._injected_b; multifinger/_injected_b.py:2 imports multifinger._injected_a"}
