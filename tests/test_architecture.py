"""The shape of the house (docs/architecture.md): each layer imports only the layers below it.

These tests read the code's own imports, so a new import that runs the wrong way or work done at
import time fails here first. How long a file or a function is, is not checked: a file is as long as
its one idea needs, and ``make lint`` prints the longest ones (``tests/sizes.py``) for a reader to look at.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

APP = Path(__file__).resolve().parent.parent / "app"

#: Bottom to top. A module may import a module of a lower layer, or one of its own package.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("app.domain",),
    ("app.config", "app.sim", "app.learner", "app.supervisor", "app.robot"),
    ("app.engine",),
    ("app.store",),
    ("app.sessions", "app.experiment", "app.accounts"),
    ("app.live", "app.figures"),
    ("app.studies",),
    ("app.web", "app.client"),
    ("app.main",),
    ("app.server",),
    ("app.cli",),
    ("app.__main__", "app"),
)
#: Of these, none may import another (the child, the learners and the supervisors are apart).
APART = ("app.sim", "app.learner", "app.supervisor")
#: Only the web layer (and its entry points) may use the web framework.
WEB_PACKAGES = ("fastapi", "starlette", "uvicorn", "jinja2")
WEB_LAYER = ("app.web", "app.main", "app.server", "app.cli.serve")


def module_name(path: Path) -> str:
    parts = path.relative_to(APP.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, ast.Module]:
    return {module_name(p): ast.parse(p.read_text()) for p in sorted(APP.rglob("*.py"))}


def imports(tree: ast.Module) -> set[str]:
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names)
    return found


def owner(name: str, choices: tuple[str, ...]) -> str | None:
    """The longest of ``choices`` that ``name`` is or lies in."""
    hits = [c for c in choices if name == c or name.startswith(c + ".")]
    return max(hits, key=len) if hits else None


ALL = tuple(p for layer in LAYERS for p in layer)


def layer_of(name: str) -> int:
    package = owner(name, ALL)
    assert package is not None, f"{name} is in no layer of docs/architecture.md"
    return next(i for i, layer in enumerate(LAYERS) if package in layer)


def test_every_module_has_a_layer() -> None:
    for name in modules():
        layer_of(name)


def test_each_layer_imports_only_the_layers_below() -> None:
    wrong = []
    for name, tree in modules().items():
        mine = owner(name, ALL)
        for imported in imports(tree):
            if not imported.startswith("app.") or imported == "app":
                continue
            theirs = owner(imported, ALL)
            if theirs is None or theirs == mine or (mine == "app" and theirs != "app"):
                continue
            if layer_of(imported) >= layer_of(name) and not imported.startswith(f"{mine}."):
                wrong.append(f"{name} imports {imported}")
    assert wrong == [], "imports that run up or across the layers:\n" + "\n".join(sorted(set(wrong)))


def test_the_child_the_learners_and_the_supervisors_know_nothing_of_each_other() -> None:
    for name, tree in modules().items():
        mine = owner(name, APART)
        if mine is None:
            continue
        others = {owner(i, APART) for i in imports(tree)} - {None, mine}
        assert others == set(), f"{name} imports {others}"


def test_storage_is_sql_only() -> None:
    # The store keeps what the layers above hand it (the expert's choice included: the sessions
    # layer computes it); it applies no rule of the child's, the learners' or the supervisors'.
    for name, tree in modules().items():
        if owner(name, ("app.store",)) is None:
            continue
        used = {owner(i, ALL) for i in imports(tree) if i.startswith("app.")} - {None}
        assert used <= {"app.domain", "app.engine", "app.store"}, f"{name} imports {used}"


def test_only_the_web_layer_uses_the_web_framework() -> None:
    for name, tree in modules().items():
        if owner(name, WEB_LAYER):
            continue
        used = {i.split(".")[0] for i in imports(tree)} & set(WEB_PACKAGES)
        assert used == set(), f"{name} imports {used}"


DOC = APP.parent / "docs" / "architecture.md"


def test_the_architecture_page_names_every_module_and_only_modules_that_exist() -> None:
    """Every ``app/<package>/<module>.py`` (``__init__.py`` aside) is named in docs/architecture.md,
    and every ``app/….py`` the page names is a file: the page cannot fall behind the code."""
    text = DOC.read_text()
    named = set(re.findall(r"\bapp/(?:[a-z_]+/)*[a-z_]+\.py\b", text))
    ours = {p.relative_to(APP.parent).as_posix() for p in APP.glob("*/**/*.py") if p.name != "__init__.py"}
    assert sorted(ours - named) == [], "modules docs/architecture.md does not name"
    assert sorted(p for p in named if not (APP.parent / p).is_file()) == [], (
        "modules docs/architecture.md names that do not exist"
    )


def test_the_size_report_names_the_longest_files_and_functions() -> None:
    from tests.sizes import lengths, report

    files, functions = lengths()
    text = report(3)
    assert files[0][1] in text and functions[0][1] in text
    assert [n for n, _ in files] == sorted((n for n, _ in files), reverse=True)


def _python(code: str) -> str:
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    return done.stdout.strip()


def test_storage_loads_no_torch() -> None:
    assert _python("import app.store, sys; print('torch' in sys.modules)") == "False"


def test_importing_does_no_work() -> None:
    code = (
        "import torch; before = torch.get_num_threads(); "
        "import app.learner.sparc, app.learner.paper, app.main, app.cli.main; "
        "print(torch.get_num_threads() == before, hasattr(app.main, 'app'))"
    )
    assert _python(code) == "True False"  # no threads set, no app built at import


@pytest.mark.parametrize("calls", [2])
def test_the_command_line_registers_its_commands_once(calls: int, capsys: pytest.CaptureFixture[str]) -> None:
    from app.cli.main import cli, main

    before = len(cli.registered_commands) + len(cli.registered_groups)
    for _ in range(calls):
        assert main(["--help"]) == 0
    assert len(cli.registered_commands) + len(cli.registered_groups) == before == 9  # + study
    assert "simulate" in capsys.readouterr().out
