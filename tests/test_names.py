"""Names between modules (issue 28, "one contract per concept").

A name that starts with an underscore is its module's own: another module that needs it needs a
public name, with a docstring that says what it promises. And a parameter that takes one of our
own classes says which (``Any`` hides the contract from mypy and from the reader). Both are read
from the code with ``ast``, so the tests fail on the line that breaks the rule.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

APP = Path(__file__).resolve().parent.parent / "app"

#: Parameters by these names take one of our own classes (a learner, the store, a service, a
#: live session, a spec, a session's record); annotated ``Any``, they say nothing of which.
OUR_CLASSES = frozenset({"learner", "store", "service", "live", "session", "spec", "info"})


def module_name(path: Path, root: Path = APP) -> str:
    parts = path.relative_to(root.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def sources(root: Path = APP) -> dict[str, tuple[Path, ast.Module]]:
    """Every module under ``root``, by its dotted name."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        out[module_name(path, root)] = (path, ast.parse(path.read_text(), filename=str(path)))
    return out


def ours(module: str) -> bool:
    return module == "app" or module.startswith("app.")


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def absolute(module: str, node: ast.ImportFrom, is_package: bool) -> str:
    """The module a ``from ... import`` names, relative imports resolved."""
    if node.level == 0:
        return node.module or ""
    base = module.split(".")
    base = base if is_package else base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def private_imports(root: Path = APP) -> Iterator[str]:
    """``path:line: what`` for each use of another module's private name: ``from app.x import _y``,
    ``import app.x._y`` or ``app.x._y`` (``x._y`` with ``x`` a module of app imported by name)."""
    found = sources(root)
    for module, (path, tree) in found.items():
        where = path.relative_to(root.parent)
        is_package = path.name == "__init__.py"
        modules: dict[str, str] = {}  # local name -> module of app it stands for
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if not ours(a.name):
                        continue
                    if any(private(part) for part in a.name.split(".")):
                        yield f"{where}:{node.lineno}: import {a.name}"
                    if a.asname:
                        modules[a.asname] = a.name
                    else:
                        modules[a.name.split(".")[0]] = a.name.split(".")[0]
            elif isinstance(node, ast.ImportFrom):
                source = absolute(module, node, is_package)
                if not ours(source) or source == module:
                    continue
                for a in node.names:
                    if private(a.name) or any(private(part) for part in source.split(".")):
                        yield f"{where}:{node.lineno}: from {source} import {a.name}"
                    if f"{source}.{a.name}" in found:
                        modules[a.asname or a.name] = f"{source}.{a.name}"
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and private(node.attr):
                dotted = _dotted(node.value, modules)
                if dotted is not None and dotted != module and dotted in found:
                    yield f"{where}:{node.lineno}: {dotted}.{node.attr}"


def _dotted(node: ast.expr, modules: dict[str, str]) -> str | None:
    """The module of app an expression such as ``app.web.api`` or ``api`` stands for, if any."""
    if isinstance(node, ast.Name):
        return modules.get(node.id)
    if isinstance(node, ast.Attribute):
        head = _dotted(node.value, modules)
        return None if head is None else f"{head}.{node.attr}"
    return None


def any_typed_parameters(root: Path = APP) -> Iterator[str]:
    """``path:line: function(name: Any)`` for each parameter named as one of our classes
    (:data:`OUR_CLASSES`) and annotated ``Any`` (or ``typing.Any``)."""
    for _module, (path, tree) in sources(root).items():
        where = path.relative_to(root.parent)
        for node in ast.walk(tree):
            if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda):
                continue
            args = node.args
            for arg in (*args.posonlyargs, *args.args, *args.kwonlyargs):
                if arg.arg.lower() in OUR_CLASSES and _is_any(arg.annotation):
                    name = getattr(node, "name", "lambda")
                    yield f"{where}:{arg.lineno}: {name}({arg.arg}: Any)"


def _is_any(annotation: ast.expr | None) -> bool:
    if annotation is None:
        return False
    if isinstance(annotation, ast.Constant) and isinstance(annotation.value, str):
        return annotation.value.strip() in {"Any", "typing.Any"}
    return (isinstance(annotation, ast.Name) and annotation.id == "Any") or (
        isinstance(annotation, ast.Attribute) and annotation.attr == "Any"
    )


def test_no_module_uses_another_modules_private_name() -> None:
    uses = list(private_imports())
    assert not uses, "private names used across modules (give them a public name):\n" + "\n".join(uses)


def test_no_parameter_for_one_of_our_classes_is_typed_any() -> None:
    found = list(any_typed_parameters())
    assert not found, "parameters for our own classes typed Any (say which class):\n" + "\n".join(found)


def test_the_checks_find_what_they_look_for(tmp_path: Path) -> None:
    # A made-up app with each kind of breach once, and the uses that are allowed.
    app = tmp_path / "app"
    (app / "web").mkdir(parents=True)
    (app / "learner").mkdir()
    for init in (app / "__init__.py", app / "web" / "__init__.py", app / "learner" / "__init__.py"):
        init.write_text("")
    (app / "web" / "api.py").write_text("_ERRORS = {}\nERRORS = _ERRORS\n\ndef _own() -> None:\n    _own()\n")
    (app / "web" / "pages.py").write_text(
        "from typing import Any\n"
        "import app.web.api\n"
        "from app.web import api\n"
        "from app.web.api import _ERRORS, ERRORS\n"
        "from .api import _ERRORS as again\n"
        "x = app.web.api._ERRORS\n"
        "y = api._own\n"
        "z = api.ERRORS.__class__\n"
        "def route(store: Any, spec: 'Any', other: Any, live: object) -> None: ...\n"
    )
    (app / "learner" / "sparc.py").write_text("from typing import Any\ndef make(learner: Any) -> None: ...\n")
    assert sorted(private_imports(app)) == sorted(
        [
            "app/web/pages.py:4: from app.web.api import _ERRORS",
            "app/web/pages.py:5: from app.web.api import _ERRORS",
            "app/web/pages.py:6: app.web.api._ERRORS",
            "app/web/pages.py:7: app.web.api._own",
        ]
    )
    assert sorted(any_typed_parameters(app)) == [
        "app/learner/sparc.py:2: make(learner: Any)",  # the learner's own modules too
        "app/web/pages.py:9: route(spec: Any)",
        "app/web/pages.py:9: route(store: Any)",
    ]
