"""Module and function sizes of a package: the figures the layout is held to.

    .venv/bin/python benchmarks/code_size.py [PACKAGE_DIR] [--top 15]

Prints the number of modules and their lines, every module over 400 lines, and the length of
every function (``def`` and ``async def``, methods and nested functions included, each counted
on its own): count, p50, p90, max, how many are over 50 lines, and the longest ones.

A function's length is ``end_lineno - lineno + 1`` of its ``def`` node: from the ``def`` line
(decorators not counted) to its last line, docstring, comments and blank lines inside it
included. A module's length is its number of lines. Percentiles interpolate linearly between
the two nearest ranks (numpy's default). ``tests/test_layout.py`` holds the package to these
figures with the same definitions (this module's functions).

Used for issue 13's note: the output for the layout before the refactor (6557527) is kept in
the note beside the one after it.
"""

from __future__ import annotations

import argparse
import ast
import sys
from dataclasses import dataclass
from pathlib import Path

MODULE_LINES_MAX = 400
FUNCTION_LINES_WARN = 50


@dataclass(frozen=True)
class Function:
    """One ``def``: where it is and how long it is."""

    path: str  # relative to the package's parent, e.g. sherlearn/evaluate.py
    qualname: str  # Class.method, outer.inner
    lineno: int
    lines: int


def modules(package: Path) -> list[Path]:
    """Every ``.py`` file under ``package``, sorted."""
    return sorted(p for p in package.rglob("*.py") if "__pycache__" not in p.parts)


def _rel(path: Path, package: Path) -> str:
    return path.relative_to(package.parent).as_posix()


def module_lines(package: Path) -> dict[str, int]:
    """Lines per module, keyed by the path relative to the package's parent."""
    return {_rel(p, package): len(p.read_text(encoding="utf-8").splitlines())
            for p in modules(package)}


def _walk(node: ast.AST, prefix: str, path: str, out: list[Function]) -> None:
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
            name = f"{prefix}{child.name}"
            end = child.end_lineno if child.end_lineno is not None else child.lineno
            out.append(Function(path, name, child.lineno, end - child.lineno + 1))
            _walk(child, f"{name}.", path, out)
        elif isinstance(child, ast.ClassDef):
            _walk(child, f"{prefix}{child.name}.", path, out)
        else:
            _walk(child, prefix, path, out)


def functions(package: Path) -> list[Function]:
    """Every function of the package, nested ones and methods included."""
    out: list[Function] = []
    for p in modules(package):
        _walk(ast.parse(p.read_text(encoding="utf-8"), filename=str(p)), "", _rel(p, package),
              out)
    return out


def percentile(values: list[int] | list[float], q: float) -> float:
    """The q-th percentile (0-100), linear between the nearest ranks, as numpy's default."""
    if not values:
        return 0.0
    xs = sorted(values)
    pos = (len(xs) - 1) * q / 100.0
    lo = int(pos)
    hi = min(lo + 1, len(xs) - 1)
    return float(xs[lo] + (xs[hi] - xs[lo]) * (pos - lo))


def report(package: Path, top: int = 15) -> str:
    """The figures as text."""
    mods = module_lines(package)
    funcs = functions(package)
    lengths = [f.lines for f in funcs]
    big = sorted(((n, m) for m, n in mods.items() if n > MODULE_LINES_MAX), reverse=True)
    lines = [
        f"package: {package}",
        f"modules: {len(mods)}, {sum(mods.values())} lines, largest {max(mods.values())} lines",
        f"modules over {MODULE_LINES_MAX} lines: {len(big)}",
        *(f"  {n:5d}  {m}" for n, m in big),
        f"functions: {len(funcs)} (def and async def, methods and nested ones included)",
        f"function lines: p50 {percentile(lengths, 50):.1f}, p90 {percentile(lengths, 90):.1f}, "
        f"max {max(lengths)}; over {FUNCTION_LINES_WARN}: "
        f"{sum(n > FUNCTION_LINES_WARN for n in lengths)}, 80 or more: "
        f"{sum(n >= 80 for n in lengths)}",
        f"the {top} longest functions:",
        *(f"  {f.lines:5d}  {f.path}:{f.lineno}  {f.qualname}"
          for f in sorted(funcs, key=lambda f: (-f.lines, f.path, f.lineno))[:top]),
    ]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("package", nargs="?", default=str(Path(__file__).resolve().parents[1]
                                                      / "sherlearn"),
                    help="the package directory (default: this checkout's sherlearn/)")
    ap.add_argument("--top", type=int, default=15, help="how many of the longest to list")
    args = ap.parse_args(argv)
    package = Path(args.package).resolve()
    if not package.is_dir():
        print(f"error: {package} is not a directory", file=sys.stderr)
        return 2
    print(report(package, args.top))
    return 0


if __name__ == "__main__":
    sys.exit(main())
