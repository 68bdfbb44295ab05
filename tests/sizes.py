"""``make lint``'s report: the ten longest files and functions of ``app/``.

A report, not a limit: a file is as long as its one idea needs. The list is there so that a reader
sees where the code is long and can ask whether each of those places is still one idea.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

APP = Path(__file__).resolve().parent.parent / "app"


def lengths(root: Path = APP) -> tuple[list[tuple[int, str]], list[tuple[int, str]]]:
    """Every file's lines and every function's lines under ``root``, longest first."""
    files: list[tuple[int, str]] = []
    functions: list[tuple[int, str]] = []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text()
        where = str(path.relative_to(root.parent))
        files.append((text.count("\n"), where))
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = (node.end_lineno or node.lineno) - node.lineno + 1
                functions.append((length, f"{where}:{node.lineno} {node.name}"))
    return sorted(files, reverse=True), sorted(functions, reverse=True)


def report(most: int = 10) -> str:
    """The longest ``most`` files and functions, as text."""
    files, functions = lengths()
    lines = [f"The {most} longest files of app/ (lines):"]
    lines += [f"  {n:5d}  {where}" for n, where in files[:most]]
    lines += [f"The {most} longest functions of app/ (lines):"]
    lines += [f"  {n:5d}  {where}" for n, where in functions[:most]]
    return "\n".join(lines)


if __name__ == "__main__":
    most = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    print(report(most))
