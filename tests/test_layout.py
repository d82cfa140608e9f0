"""The package's layout holds: the import graph has no cycle and follows the declared layer order,
the robot layer's rules hold, and the modules and functions stay small.

The import graph is read from the source with ``ast``, nothing is imported: every ``import`` and
``from ... import`` in every module of ``sherlearn/``, those inside functions included (a
function-level import is still a dependency, it only runs later). An import under
``if TYPE_CHECKING:`` counts for the layer order and the robot layer's rules (a lower layer may
not even name a higher one's types) but not for cycles (it never runs, so it cannot close one).
``from A import b`` depends on the module ``A.b`` when there is one, else on ``A``; an import
of a package module that does not exist fails too (a function-level import runs only later).
A string that names a package module (``"sherlearn.teleop.operators"``, ``"a.b:factory"``: a
plug-in table, an entry point, ``importlib.import_module``) is an import by name: it counts like
a TYPE_CHECKING one (layers and rules, not cycles).

The layer order (lower never imports higher; one layer may import itself, without cycles):

    0 base       errors, params, features, kinematics, stats
    1 safety     sherlearn.safety.*
    2 robot      sherlearn.robot.* (readings, backend, loop, runner), robot.sim, robot.ros
    3 env        sherlearn.env.*
    4 agents-in  sherlearn.teleop.*, sherlearn.policies.* (inference only)
    5 registry   sherlearn.agents (one registry of who drives)
    6 data+eval  sherlearn.record.*, importers.*, metrics, report.*, evaluate*, train.*,
                 results (eval outputs on disk)
    7 top        sherlearn.commands.*, cli, __main__, lerobot_plugins.*

The package itself (``sherlearn/__init__.py``) is base; it registers the gym id by importing
``sherlearn.env`` inside a function, the one declared exception (``ALLOWED``), which is also left
out of the cycle check. A module that belongs to no layer fails the test: add it to ``LAYERS``.
"""

from __future__ import annotations

import ast
from collections import defaultdict, deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from benchmarks.code_size import MODULE_LINES_MAX, functions, module_lines, percentile

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "sherlearn"

# (layer name, module patterns): "a.b" is a.b and everything under it, "a.b*" any name so begun;
# "sherlearn" alone is the package's __init__ only
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("sherlearn", "sherlearn.errors", "sherlearn.params", "sherlearn.features",
              "sherlearn.kinematics", "sherlearn.stats", "sherlearn.perception")),
    ("safety", ("sherlearn.safety",)),
    ("robot", ("sherlearn.robot",)),
    ("env", ("sherlearn.env",)),
    ("agents-in", ("sherlearn.teleop", "sherlearn.policies")),
    ("registry", ("sherlearn.agents",)),
    ("data+eval", ("sherlearn.record", "sherlearn.importers", "sherlearn.metrics",
                   "sherlearn.report", "sherlearn.evaluate*", "sherlearn.train",
                   "sherlearn.results", "sherlearn.calibration")),
    ("top", ("sherlearn.commands", "sherlearn.cli", "sherlearn.__main__",
             "sherlearn.lerobot_plugins")),
)

# (importer, imported): declared exceptions to the layer order, left out of the cycle check too
ALLOWED: frozenset[tuple[str, str]] = frozenset({
    ("sherlearn", "sherlearn.env"),  # gym registration, lazily (see sherlearn/__init__.py)
})

# (importer patterns, forbidden patterns, why): the robot layer's rules, beside the layer order
RULES: tuple[tuple[tuple[str, ...], tuple[str, ...], str], ...] = (
    (("sherlearn.safety",), ("sherlearn.env", "sherlearn.robot.sim"),
     "the safety layer imports neither the environment nor the simulator"),
    (("sherlearn.robot.backend",),
     ("sherlearn.robot.sim", "sherlearn.robot.ros", "mujoco", "rospy"),
     "the backend protocol imports no backend"),
    (("sherlearn.policies",), ("sherlearn.env", "sherlearn.record", "sherlearn.train"),
     "policies are inference only: they never import env, record or train"),
    (("sherlearn.record",), ("sherlearn.teleop", "sherlearn.agents"),
     "record gets its agent object from its caller: it never imports teleop or agents"),
    (("sherlearn.report",), ("sherlearn.evaluate*",),
     "report reads results, it never imports evaluate"),
)

FUNCTION_P90_MAX = 30
FUNCTION_LINES_MAX = 80  # the longest must be under this
MUTATORS = frozenset({"append", "extend", "insert", "add", "update", "setdefault", "pop",
                      "popitem", "clear", "remove", "discard", "__setitem__"})


@dataclass(frozen=True)
class Import:
    """One imported name: ``src`` (a package module) depends on ``dst`` at ``line``."""

    src: str
    dst: str  # a package module (``A.b`` for ``from A import b`` if a module, else ``A``)
    line: int
    internal: bool
    typing_only: bool  # under ``if TYPE_CHECKING:``
    by_name: bool = False  # a string naming the module ("a.b" or "a.b:attr"): imported later

    def how(self) -> str:
        return (" [under TYPE_CHECKING]" if self.typing_only
                else " [by name, a string]" if self.by_name else "")

    def where(self) -> str:
        return f"{path_of(self.src)}:{self.line}"


def _module_names() -> dict[str, Path]:
    out: dict[str, Path] = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        if "__pycache__" in p.parts:
            continue
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = p
    return out


MODULES = _module_names()


def path_of(module: str) -> str:
    return MODULES[module].relative_to(ROOT).as_posix()


def _internal(name: str) -> bool:
    return name == "sherlearn" or name.startswith("sherlearn.")


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _targets(module: str, node: ast.Import | ast.ImportFrom) -> Iterator[str]:
    if isinstance(node, ast.Import):
        yield from (a.name for a in node.names)
        return
    base = node.module or ""
    if node.level:
        pkg = module if MODULES[module].name == "__init__.py" else module.rpartition(".")[0]
        for _ in range(node.level - 1):
            pkg = pkg.rpartition(".")[0]
        base = f"{pkg}.{base}" if base else pkg
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        yield sub if sub in MODULES else base


def _imports_in(module: str, node: ast.AST, typing_only: bool) -> Iterator[Import]:
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.Import | ast.ImportFrom):
            for name in _targets(module, child):
                yield Import(module, name, child.lineno, _internal(name), typing_only)
        elif isinstance(child, ast.If) and _is_type_checking(child.test):
            for stmt in child.body:
                yield from _imports_in(module, ast.Module([stmt], []), True)
            for stmt in child.orelse:
                yield from _imports_in(module, ast.Module([stmt], []), typing_only)
        else:
            yield from _imports_in(module, child, typing_only)


def _parse(module: str) -> ast.Module:
    return ast.parse(MODULES[module].read_text(encoding="utf-8"), filename=str(MODULES[module]))


def _named_in(module: str, tree: ast.Module) -> Iterator[Import]:
    """Strings, docstrings aside, that name another package module: ``"a.b"`` or ``"a.b:f"``
    (plug-in tables, entry points, ``importlib.import_module``); the bare package name is not
    one (``resources.files("sherlearn")``)."""
    docs = {id(n.body[0].value) for n in ast.walk(tree)
            if isinstance(n, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            and n.body and isinstance(n.body[0], ast.Expr)
            and isinstance(n.body[0].value, ast.Constant)}
    for n in ast.walk(tree):
        if isinstance(n, ast.Constant) and isinstance(n.value, str) and id(n) not in docs:
            name = n.value.partition(":")[0]
            if name in MODULES and name not in ("sherlearn", module):
                yield Import(module, name, n.lineno, True, False, by_name=True)


IMPORTS: list[Import] = sorted(set(  # one per (module, target, line, kind), by module and line
    imp for m in MODULES
    for imp in [*_imports_in(m, _parse(m), False), *_named_in(m, _parse(m))]
    if imp.dst != imp.src), key=lambda i: (i.src, i.line, i.dst, i.typing_only, i.by_name))


def _matches(module: str, pattern: str) -> bool:
    if pattern == "sherlearn":
        return module == pattern  # the package's __init__ alone
    if pattern.endswith("*"):
        return module.startswith(pattern[:-1])
    return module == pattern or module.startswith(pattern + ".")


def layer_of(module: str) -> int | None:
    best: tuple[int, int] | None = None  # (pattern length, layer): the most specific pattern
    for i, (_, patterns) in enumerate(LAYERS):
        for p in patterns:
            if _matches(module, p) and (best is None or len(p) > best[0]):
                best = (len(p), i)
    return None if best is None else best[1]


def _name(layer: int) -> str:
    return f"{layer} {LAYERS[layer][0]}"


# ---------------------------------------------------------------------------------- the graph


def test_the_checks_see_what_they_are_for() -> None:
    """The readers on a made-up module: TYPE_CHECKING and function-level imports, a cycle."""
    src = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from sherlearn.env import x\n"
           "else:\n    import numpy\ndef f():\n    from sherlearn.robot.sim import pair\n")
    got = [(i.dst, i.line, i.internal, i.typing_only)
           for i in _imports_in("sherlearn.safety.layer", ast.parse(src), False)]
    assert got == [("typing", 1, False, False), ("sherlearn.env", 3, True, True),
                   ("numpy", 5, False, False), ("sherlearn.robot.sim.pair", 7, True, False)]
    named = _named_in("sherlearn.record.session", ast.parse(
        '"""Not sherlearn.env."""\nX = ("sherlearn.teleop.operators", "sherlearn.env.factory:f", '
        '"sherlearn")\n'))
    assert [(i.dst, i.by_name) for i in named] == [("sherlearn.teleop.operators", True),
                                                   ("sherlearn.env.factory", True)]
    assert _cycles({"a": {"b": 1}, "b": {"c": 2, "d": 3}, "c": {"a": 4}, "d": {}}) == [
        ["a", "b", "c", "a"]]
    assert [layer_of(m) for m in ("sherlearn", "sherlearn.robot.sim.pair", "sherlearn.evaluate_x",
                                  "sherlearn.cli", "sherlearn.nowhere")] == [0, 2, 6, 7, None]


def test_every_module_has_a_declared_layer() -> None:
    missing = [f"{path_of(m)} ({m})" for m in MODULES if layer_of(m) is None]
    assert not missing, ("modules in no declared layer (add them to LAYERS in "
                         "tests/test_layout.py):\n  " + "\n  ".join(missing))


def _cycles(edges: dict[str, dict[str, int]]) -> list[list[str]]:
    """One shortest cycle through each strongly connected component of more than one module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []

    def strong(v: str) -> None:  # Tarjan; the package's graph is shallow enough to recurse
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, {}):
            if w not in index:
                strong(w)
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
                comps.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            strong(v)
    out = []
    for comp in comps:
        start, inside = comp[0], set(comp)
        prev: dict[str, str] = {}
        queue = deque([start])
        while queue:  # breadth first inside the component, back to start
            v = queue.popleft()
            if start in edges[v]:
                path = [start]
                while v != start:
                    path.append(v)
                    v = prev[v]
                out.append([start, *reversed(path[1:]), start])
                break
            for w in sorted(edges[v]):
                if w in inside and w not in prev and w != start:
                    prev[w] = v
                    queue.append(w)
    return out


def test_every_import_names_a_module() -> None:
    bad = [f"{imp.where()}: {imp.src} imports {imp.dst}, which is no module of the package"
           for imp in IMPORTS if imp.internal and imp.dst not in MODULES]
    assert not bad, "imports of modules that do not exist:\n  " + "\n  ".join(bad)


def test_no_import_cycles() -> None:
    edges: dict[str, dict[str, int]] = defaultdict(dict)
    for imp in IMPORTS:
        if (imp.internal and not imp.typing_only and not imp.by_name
                and (imp.src, imp.dst) not in ALLOWED):
            if imp.dst not in MODULES:
                continue  # test_every_import_names_a_module reports it
            edges[imp.src].setdefault(imp.dst, imp.line)
            edges.setdefault(imp.dst, {})
    found = _cycles(edges)
    text = [" -> ".join(f"{a} ({path_of(a)}:{edges[a][b]})" for a, b in zip(c, c[1:], strict=False))
            + f" -> {c[-1]}" for c in found]
    assert not found, (f"{len(found)} import cycle(s) (line = where the next one is imported; "
                       "imports inside functions count):\n  " + "\n  ".join(text))


def test_imports_follow_the_layer_order() -> None:
    bad = []
    for imp in IMPORTS:
        if not imp.internal or (imp.src, imp.dst) in ALLOWED:
            continue
        lo, hi = layer_of(imp.src), layer_of(imp.dst)
        if lo is not None and hi is not None and hi > lo:
            bad.append(f"{imp.where()}: {imp.src} (layer {_name(lo)}) imports {imp.dst} "
                       f"(layer {_name(hi)}){imp.how()}")
    assert not bad, (f"{len(bad)} import(s) against the layer order (lower never imports "
                     "higher):\n  " + "\n  ".join(bad))


@pytest.mark.parametrize("importers, forbidden, why", RULES, ids=[r[2].split(":")[0][:40]
                                                                  for r in RULES])
def test_robot_layer_rules(importers: tuple[str, ...], forbidden: tuple[str, ...],
                           why: str) -> None:
    bad = [f"{imp.where()}: {imp.src} imports {imp.dst}{imp.how()}" for imp in IMPORTS
           if any(_matches(imp.src, p) for p in importers)
           and any(_matches(imp.dst, f) for f in forbidden)]
    assert not bad, f"{why}; broken by:\n  " + "\n  ".join(bad)


# ---------------------------------------------------------------------------------- sizes


def test_no_module_over_400_lines() -> None:
    big = {m: n for m, n in module_lines(PACKAGE).items() if n > MODULE_LINES_MAX}
    assert not big, (f"modules over {MODULE_LINES_MAX} lines:\n  "
                     + "\n  ".join(f"{m}: {n}" for m, n in sorted(big.items(),
                                                                 key=lambda kv: -kv[1])))


def test_function_lengths() -> None:
    funcs = functions(PACKAGE)
    p90 = percentile([f.lines for f in funcs], 90)
    long = sorted((f for f in funcs if f.lines >= FUNCTION_LINES_MAX), key=lambda f: -f.lines)
    msgs = []
    if p90 > FUNCTION_P90_MAX:
        msgs.append(f"function length p90 is {p90:.1f} lines (at most {FUNCTION_P90_MAX})")
    if long:
        msgs.append(f"functions of {FUNCTION_LINES_MAX} lines or more (each must be under "
                    f"{FUNCTION_LINES_MAX}):\n  " + "\n  ".join(
                        f"{f.path}:{f.lineno} {f.qualname}: {f.lines}" for f in long))
    assert not msgs, "\n".join(msgs) + "\n(benchmarks/code_size.py prints every figure)"


# ---------------------------------------------------------------------------------- registries


def test_no_global_statements() -> None:
    found = [f"{path_of(m)}:{n.lineno}: global {', '.join(n.names)}" for m in MODULES
             for n in ast.walk(_parse(m)) if isinstance(n, ast.Global)]
    assert not found, ("`global` statements (module-level state filled at run time; keep "
                       "registries and caches in objects):\n  " + "\n  ".join(found))


def _module_containers(tree: ast.Module) -> set[str]:
    """Names a module binds, at its top level, to a dict, list or set (literal or call)."""
    names: set[str] = set()
    for node in tree.body:
        value = node.value if isinstance(node, ast.Assign | ast.AnnAssign) else None
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) else [])
        mutable = isinstance(value, ast.Dict | ast.List | ast.Set | ast.DictComp | ast.ListComp
                             | ast.SetComp) or (
            isinstance(value, ast.Call) and isinstance(value.func, ast.Name | ast.Attribute)
            and (value.func.id if isinstance(value.func, ast.Name) else value.func.attr)
            in {"dict", "list", "set", "defaultdict", "OrderedDict", "WeakValueDictionary",
                "WeakKeyDictionary"})
        if mutable:
            names.update(t.id for t in targets if isinstance(t, ast.Name))
    return names


def _mutations(fn: ast.AST, names: set[str]) -> Iterator[tuple[str, int]]:
    for n in ast.walk(fn):
        if (isinstance(n, ast.Subscript) and isinstance(n.ctx, ast.Store | ast.Del)
                and isinstance(n.value, ast.Name) and n.value.id in names):
            yield n.value.id, n.lineno
        elif (isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)
              and n.func.attr in MUTATORS and isinstance(n.func.value, ast.Name)
              and n.func.value.id in names):
            yield n.func.value.id, n.lineno


def test_no_module_level_registries_filled_at_run_time() -> None:
    found = []
    for m in MODULES:
        tree = _parse(m)
        names = _module_containers(tree)
        for fn in ast.walk(tree):
            if names and isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
                local = {a.arg for a in fn.args.args + fn.args.kwonlyargs + fn.args.posonlyargs}
                found += [f"{path_of(m)}:{line}: {name} (a module-level container) is filled "
                          f"in {fn.name}" for name, line in _mutations(fn, names - local)]
    assert not found, ("module-level mutable registries/caches filled at run time:\n  "
                       + "\n  ".join(sorted(set(found))))


def test_one_make_env() -> None:
    found = [f"{f.path}:{f.lineno} {f.qualname}" for f in functions(PACKAGE)
             if f.qualname.rpartition(".")[2] == "make_env"]
    assert len(found) <= 1, ("more than one function called make_env (the one factory is "
                             "sherlearn.env.factory.make_env; name the others for what they "
                             "build):\n  " + "\n  ".join(found))
