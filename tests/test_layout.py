"""The stage layout (issue 24), read from the source with :mod:`ast`: what may import what.

Every module of ``tlnav_lib`` is parsed (``tlnav_lib/data/`` is not library code) and every import
counts: at the top, inside functions and under ``TYPE_CHECKING``; relative imports are resolved and
``from pkg import name`` where ``name`` is a module imports that module. The lazy facade
``tlnav_lib/__init__.py`` is exempt as an importer. The rules:

* no import cycles between modules (networkx's strongly connected components);
* no module imports a private name (``_x``, not a dunder) from a module of another subpackage, nor
  reaches one as an attribute of an imported module (``errors`` and ``pipeline``, the top-level
  modules, count as the subpackage ``tlnav_lib``);
* the stage ranks: a module imports only its own stage or lower ranks (``RANKS``), ``logic`` and
  ``vehicle`` not each other, ``check`` neither ``planning.product`` nor ``tracking``;
* no module over 1,000 lines, no function over 100 lines of code (its lines minus its docstring,
  blank lines and comment-only lines);
* each subpackage's ``__init__.py`` has a docstring.

The checks are functions of the package's folder, so they can be run on another tree too::

    import sys; sys.path.insert(0, "tests"); import test_layout
    print(test_layout.layout_violations(pathlib.Path("/tmp/old/tlnav_lib")))
"""

from __future__ import annotations

import ast
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import networkx as nx
import pytest

import tlnav_lib

PACKAGE_ROOT = Path(tlnav_lib.__file__).resolve().parent

# The layers of tools/LAYOUT.md: a module may import its own stage and lower ranks only.
RANKS = {"errors": 0, "world": 1, "logic": 2, "vehicle": 2, "planning": 3, "tracking": 4, "check": 5,
         "pipeline": 6, "io": 7, "apps": 8, "__main__": 9}
# Imports the rank rule would allow but the layout forbids: the independent check must not use the
# planner's product search nor anything of the tracking stage.
FORBIDDEN = {"check": ("planning.product", "tracking")}
MAX_MODULE_LINES = 1000
MAX_FUNCTION_CODE_LINES = 100


@dataclass
class Module:
    """One module of the package: its dotted name, file, syntax tree and what it imports."""

    name: str
    path: Path
    tree: ast.Module
    is_package: bool
    # (imported module, imported name or None, line) for every import statement's target
    imports: list[tuple[str, str | None, int]] = field(default_factory=list)
    # (module, private attribute, line) for `mod._x` where `mod` names an imported module
    private_attributes: list[tuple[str, str, int]] = field(default_factory=list)


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _stage(module: str, stages: dict[str, str] | None = None) -> str:
    """``tlnav_lib.tracking.milp`` -> ``tracking``; ``tlnav_lib.errors`` -> ``errors``.

    ``stages`` may name the stage of modules outside the layout's folders (an older flat tree).
    """
    if stages and module in stages:
        return stages[module]
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _subpackage(module: str, packages: set[str], stages: dict[str, str] | None = None) -> str:
    """The subpackage a module belongs to; the top-level modules form the subpackage ``tlnav_lib``."""
    parts = module.split(".")
    if stages and module in stages:
        return parts[0] if stages[module] in ("errors", "pipeline") else stages[module]
    if len(parts) > 2 or (len(parts) == 2 and module in packages):
        return parts[1]
    return parts[0]


def _resolve(module: Module, level: int, target: str | None) -> str:
    """The absolute name of a (possibly relative) ``from`` import's module."""
    if level == 0:
        return target or ""
    base = module.name.split(".")
    if not module.is_package:
        base = base[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def _known(name: str, modules: dict[str, Module]) -> str | None:
    """``name`` or its nearest enclosing module of the package (None outside the package)."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def _dotted(node: ast.expr) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        head = _dotted(node.value)
        return f"{head}.{node.attr}" if head else None
    return None


def _collect_imports(module: Module, modules: dict[str, Module]) -> None:
    """Fill ``module.imports`` and ``module.private_attributes`` from its syntax tree."""
    aliases: dict[str, str] = {}  # local name -> module of the package it is bound to
    for node in ast.walk(module.tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = _known(alias.name, modules)
                if target is None:
                    continue
                module.imports.append((target, None, node.lineno))
                if alias.asname:
                    aliases[alias.asname] = target
                else:
                    head = alias.name.split(".")[0]
                    if head in modules:
                        aliases[head] = head
        elif isinstance(node, ast.ImportFrom):
            source = _resolve(module, node.level, node.module)
            for alias in node.names:
                submodule = f"{source}.{alias.name}"
                if submodule in modules:
                    module.imports.append((submodule, None, node.lineno))
                    aliases[alias.asname or alias.name] = submodule
                    continue
                target = _known(source, modules)
                if target is not None:
                    module.imports.append((target, alias.name, node.lineno))
    for node in ast.walk(module.tree):
        if isinstance(node, ast.Attribute) and _is_private(node.attr):
            dotted = _dotted(node.value)
            if dotted is None:
                continue
            head, _, rest = dotted.partition(".")
            if head not in aliases:
                continue
            owner = aliases[head] + (f".{rest}" if rest else "")
            if owner in modules:
                module.private_attributes.append((owner, node.attr, node.lineno))


@cache
def load_modules(root: Path) -> dict[str, Module]:
    """Every module under ``root`` (a package folder), keyed by its dotted name, imports collected."""
    root = Path(root)
    modules: dict[str, Module] = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[0] == "data" or "__pycache__" in rel.parts:
            continue
        parts = [root.name, *rel.with_suffix("").parts]
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        name = ".".join(parts)
        modules[name] = Module(name, path, ast.parse(path.read_text(encoding="utf-8"), str(path)), is_package)
    for module in modules.values():
        _collect_imports(module, modules)
    return modules


def _importers(root: Path):
    """The modules whose imports the rules judge: all but the lazy facade (the package itself)."""
    return [m for m in load_modules(root).values() if m.name != Path(root).name]


def import_graph(root: Path) -> nx.DiGraph:
    """The module import graph of the package under ``root`` (the facade has no outgoing edges)."""
    graph = nx.DiGraph()
    graph.add_nodes_from(load_modules(root))
    for module in _importers(root):
        for target, _, line in module.imports:
            if target != module.name:
                graph.add_edge(module.name, target, line=line)
    return graph


def cycles(root: Path) -> list[str]:
    """One message per strongly connected component of more than one module, with one cycle in it."""
    graph = import_graph(root)
    out = []
    for component in nx.strongly_connected_components(graph):
        if len(component) < 2:
            continue
        cycle = nx.find_cycle(graph.subgraph(component), source=min(component))
        path = " -> ".join(f"{a} (line {graph.edges[a, b]['line']})" for a, b in cycle) + f" -> {cycle[0][0]}"
        out.append(f"{len(component)} modules import each other: {', '.join(sorted(component))}; e.g. {path}")
    return sorted(out)


def private_imports(root: Path, stages: dict[str, str] | None = None) -> list[str]:
    """Private names (``_x``) taken from a module of another subpackage."""
    modules = load_modules(root)
    packages = {m.name for m in modules.values() if m.is_package}
    out = []
    for module in _importers(root):
        mine = _subpackage(module.name, packages, stages)
        uses = [(t, n, line, "imports") for t, n, line in module.imports
                if (n is not None and _is_private(n)) or any(_is_private(p) for p in t.split("."))]
        uses += [(t, n, line, "uses") for t, n, line in module.private_attributes]
        for target, name, line, how in uses:
            if _subpackage(target, packages, stages) != mine:
                what = f"{target}.{name}" if name and _is_private(name) else f"the private module {target}"
                out.append(f"{module.name} (line {line}) {how} {what}")
    return sorted(set(out))


def rank_violations(root: Path, stages: dict[str, str] | None = None) -> list[str]:
    """Imports against the stage ranks (own stage or lower only) and the layout's forbidden imports."""
    facade = Path(root).name
    out = []
    for module in _importers(root):
        stage = _stage(module.name, stages)
        if stage not in RANKS:
            out.append(f"{module.name} is in no stage of the layout ({sorted(RANKS)})")
            continue
        for target, name, line in module.imports:
            where = f"{module.name} (line {line})"
            if target == facade:
                if name is None or not (name.startswith("__") and name.endswith("__")):
                    out.append(f"{where} imports {name or 'the package'} from the facade {facade}")
                continue
            other = _stage(target, stages)
            if other not in RANKS:
                out.append(f"{where} imports {target}, which is in no stage of the layout")
            elif other != stage and RANKS[other] >= RANKS[stage]:
                out.append(f"{where} imports {target}: {stage} (rank {RANKS[stage]}) may not import "
                           f"{other} (rank {RANKS[other]})")
            for forbidden in FORBIDDEN.get(stage, ()):
                full = f"{facade}.{forbidden}"
                if target == full or target.startswith(full + "."):
                    out.append(f"{where} imports {target}: {stage} may not import {full}")
    return sorted(set(out))


def code_lines(source_lines: list[str], node: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    """The function's lines minus its docstring, blank lines and comment-only lines."""
    first, last = node.lineno, node.end_lineno or node.lineno  # from ``def`` (not the decorators) on
    skip: set[int] = set()
    body = node.body
    if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
            and isinstance(body[0].value.value, str):
        skip = set(range(body[0].lineno, (body[0].end_lineno or body[0].lineno) + 1))
    return sum(1 for i in range(first, last + 1)
               if i not in skip and source_lines[i - 1].strip() and not source_lines[i - 1].strip().startswith("#"))


def _functions(tree: ast.Module):
    """``(qualified name, node)`` of every function and method, nested ones included."""
    stack: list[tuple[str, ast.AST]] = [("", tree)]
    while stack:
        prefix, node = stack.pop()
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef):
                    yield name, child
                stack.append((name + ".", child))
            else:
                stack.append((prefix, child))


def size_violations(root: Path) -> list[str]:
    """Modules over ``MAX_MODULE_LINES`` lines and functions over ``MAX_FUNCTION_CODE_LINES`` code lines."""
    out = []
    for module in load_modules(root).values():
        lines = module.path.read_text(encoding="utf-8").splitlines()
        if len(lines) > MAX_MODULE_LINES:
            out.append(f"module {module.name}: {len(lines)} lines (at most {MAX_MODULE_LINES})")
        for qualname, node in _functions(module.tree):
            n = code_lines(lines, node)
            if n > MAX_FUNCTION_CODE_LINES:
                out.append(f"function {module.name}.{qualname} (line {node.lineno}): {n} lines of code "
                           f"(at most {MAX_FUNCTION_CODE_LINES})")
    return sorted(out)


def missing_docstrings(root: Path) -> list[str]:
    """Subpackages whose ``__init__.py`` has no docstring."""
    return sorted(f"{m.name}/__init__.py has no docstring" for m in load_modules(root).values()
                  if m.is_package and m.name != Path(root).name and not ast.get_docstring(m.tree))


CHECKS = {"cycles": cycles, "private imports": private_imports, "ranks": rank_violations,
          "sizes": size_violations, "docstrings": missing_docstrings}


def layout_violations(root: Path, stages: dict[str, str] | None = None) -> dict[str, list[str]]:
    """Every rule's violations in the package under ``root`` (empty lists where it holds).

    ``stages`` maps module names to their stage where the folders do not say it (an older, flat
    tree: ``{"tlnav_lib.ltl": "logic", ...}``).
    """
    root = Path(root)
    return {"cycles": cycles(root), "private imports": private_imports(root, stages),
            "ranks": rank_violations(root, stages), "sizes": size_violations(root),
            "docstrings": missing_docstrings(root)}


@pytest.mark.parametrize("rule", list(CHECKS))
def test_the_package_keeps_the_stage_layout(rule):
    found = CHECKS[rule](PACKAGE_ROOT)
    assert not found, f"{len(found)} {rule} violation(s):\n" + "\n".join(found)


# ---- the checker itself, on small packages written here ------------------------------------------
def _package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "tlnav_lib"
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    load_modules.cache_clear()
    return root


def test_the_checker_finds_a_cycle_through_a_function_level_and_a_type_checking_import(tmp_path):
    root = _package(tmp_path, {
        "__init__.py": "from .logic import ltl\n",
        "logic/__init__.py": '"""Logic."""\n',
        "logic/ltl.py": "def f():\n    from . import automata\n",
        "logic/automata.py": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .ltl import f\n",
        "logic/stl.py": "from tlnav_lib.logic import ltl\n",
    })
    (found,) = cycles(root)
    assert "tlnav_lib.logic.automata, tlnav_lib.logic.ltl" in found
    assert not private_imports(root) and not rank_violations(root) and not missing_docstrings(root)


def test_the_checker_finds_private_names_across_subpackages_only(tmp_path):
    root = _package(tmp_path, {
        "__init__.py": "",
        "errors.py": "",
        "pipeline.py": "from .tracking.milp import _simulate\nfrom tlnav_lib.tracking import highs\nhighs._s()\n"
                       "from .tracking._bnb import search\n",
        "tracking/_bnb.py": "from . import _b2\n",
        "tracking/_b2.py": "",
        "tracking/__init__.py": '"""Tracking."""\n',
        "tracking/highs.py": "def _s(): pass\n",
        "tracking/milp.py": "from .highs import _s\nfrom ..errors import __doc__\ndef _simulate(): pass\n",
        "tracking/stl_milp.py": "from . import milp\nmilp._simulate()\n",
    })
    assert private_imports(root) == [
        "tlnav_lib.pipeline (line 1) imports tlnav_lib.tracking.milp._simulate",
        "tlnav_lib.pipeline (line 3) uses tlnav_lib.tracking.highs._s",
        "tlnav_lib.pipeline (line 4) imports the private module tlnav_lib.tracking._bnb",
    ]


def test_the_checker_finds_rank_violations(tmp_path):
    root = _package(tmp_path, {
        "__init__.py": "",
        "errors.py": "",
        "world/__init__.py": "",
        "world/maps.py": "import tlnav_lib.logic.ltl\nfrom tlnav_lib import errors\n",
        "logic/__init__.py": '"""Logic."""\n',
        "logic/ltl.py": "from ..vehicle.dynamics import zoh\n",
        "vehicle/__init__.py": '"""Vehicle."""\n',
        "vehicle/dynamics.py": "from tlnav_lib.world.maps import Box\n",
        "check/__init__.py": '"""Check."""\n',
        "check/spec_check.py": "from tlnav_lib.planning.product import plan\nfrom tlnav_lib import plan_reference\n",
        "planning/__init__.py": '"""Planning."""\n',
        "planning/product.py": "",
        "extra/thing.py": "",
    })
    assert rank_violations(root) == [
        "tlnav_lib.check.spec_check (line 1) imports tlnav_lib.planning.product: check may not import "
        "tlnav_lib.planning.product",
        "tlnav_lib.check.spec_check (line 2) imports plan_reference from the facade tlnav_lib",
        "tlnav_lib.extra.thing is in no stage of the layout (['__main__', 'apps', 'check', 'errors', 'io', "
        "'logic', 'pipeline', 'planning', 'tracking', 'vehicle', 'world'])",
        "tlnav_lib.logic.ltl (line 1) imports tlnav_lib.vehicle.dynamics: logic (rank 2) may not import vehicle "
        "(rank 2)",
        "tlnav_lib.world.maps (line 1) imports tlnav_lib.logic.ltl: world (rank 1) may not import logic (rank 2)",
    ]
    assert missing_docstrings(root) == ["tlnav_lib.world/__init__.py has no docstring"]


def test_the_checker_counts_code_lines_without_docstring_blanks_and_comments(tmp_path):
    def body(n):
        return "".join(f"    x{i} = {i}\n" for i in range(n))

    root = _package(tmp_path, {
        "__init__.py": "",
        "errors.py": ('@decorated\ndef ok():\n    """Doc.\n\n    More.\n    """\n    # a comment\n\n' + body(99)
                      + "def long():\n" + body(100)),
        "big.py": "x = 1\n" * 1001,
        "world/maps.py": "class GridMap:\n    def inflate(self):\n        def grow():\n"
                         + "".join(f"            y{i} = {i}\n" for i in range(100)),
    })
    source = (root / "errors.py").read_text().splitlines()
    tree = ast.parse("\n".join(source))
    assert [code_lines(source, f) for f in tree.body] == [100, 101]
    assert size_violations(root) == [
        "function tlnav_lib.errors.long (line 108): 101 lines of code (at most 100)",
        "function tlnav_lib.world.maps.GridMap.inflate (line 2): 102 lines of code (at most 100)",
        "function tlnav_lib.world.maps.GridMap.inflate.grow (line 3): 101 lines of code (at most 100)",
        "module tlnav_lib.big: 1001 lines (at most 1000)",
    ]
