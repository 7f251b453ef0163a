"""The architecture of docs/developer/index.md, enforced: every import points down the layers.

Each package sits on one layer; a module may import from its own package and
from lower layers only (imports inside functions count too).  A new module that
reaches around a layer fails here, naming the import.  Imports through strings
count as well: ``importlib.import_module("planner.tree")``, ``__import__(...)`` and
any string that names one of our modules (``"planner.tree"``, or an entry-point
string ``"planner.tree:register"``), which is how a registry reaches a module
without an import statement.
"""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Package → layer (docs/developer/index.md); lower layers never import higher ones.
LAYERS = {
    "estimation": 0,
    "planner.problem": 1,
    "planner.registry": 2,
    "planner.costs": 3,
    "planner.space": 3,
    "planner.evaluation": 3,
    "planner.tree": 4,
    "planner.ompl_baselines": 4,
    "planner.families": 4,
    "planner.refine": 4,
    "planner.pipeline": 5,
    "planner.trajopt": 5,
    "planner": 6,  # the public API in planner/__init__.py
    "planner.testing": 7,  # checks the public API, as the app uses it
    "planner.app": 7,
}


def _package(module: str) -> str:
    parts = module.split(".")
    if parts[0] == "estimation":
        return "estimation"
    return "planner" if len(parts) == 1 else f"planner.{parts[1]}"


def _modules() -> list[tuple[str, Path]]:
    out = []
    for top in ("estimation", "planner"):
        for path in sorted((ROOT / top).rglob("*.py")):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            out.append((name.removesuffix(".__init__"), path))
    return out


#: A dotted module path of ours, optionally ``:attribute`` (an entry-point string).
_MODULE_STRING = re.compile(r"^((?:estimation|planner)(?:\.\w+)+)(?::[\w.]+)?$")


def _module_named(text: str) -> str | None:
    """The module of ours a string names (``planner.tree``, ``planner.tree:x``), else None."""
    match = _MODULE_STRING.match(text)
    if match is None:
        return None
    sub = ROOT.joinpath(*match.group(1).split("."))
    return match.group(1) if sub.is_dir() or sub.with_suffix(".py").exists() else None


def _docstrings(tree: ast.AST) -> set[int]:
    """``id`` of every docstring node (they name modules in prose, not to import them)."""
    out = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            if isinstance(body[0].value, ast.Constant):
                out.add(id(body[0].value))
    return out


def _imports(path: Path) -> list[str]:
    return _imports_of(path.read_text())


def _imports_of(source: str) -> list[str]:
    found = []
    tree = ast.parse(source)
    docs = _docstrings(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
            named = _module_named(node.value)
            if named is not None:
                found.append(named)
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            # ``from planner import registry`` imports the module planner.registry
            for alias in node.names:
                full = f"{node.module}.{alias.name}"
                sub = ROOT.joinpath(*full.split("."))
                found.append(
                    full if sub.is_dir() or sub.with_suffix(".py").exists() else node.module
                )
        elif isinstance(node, ast.Import):
            found.extend(a.name for a in node.names)
    return [m for m in found if m.split(".")[0] in ("estimation", "planner")]


def test_string_imports_are_seen():
    source = (
        "import importlib\n"
        "importlib.import_module('planner.tree')\n"
        "__import__('planner.app.cli')\n"
        "MODULES = ('planner.families', 'estimation.plugins:discover')\n"
        "TEXT = 'planner.tree is a package'\n"
    )
    assert sorted(_imports_of(source)) == [
        "estimation.plugins", "planner.app.cli", "planner.families", "planner.tree"
    ]  # fmt: skip
    assert _imports_of('"""See planner.tree."""\n') == []


def test_every_package_has_a_layer():
    packages = {_package(name) for name, _ in _modules()}
    assert packages == set(LAYERS)


@pytest.mark.parametrize("module,path", _modules(), ids=[m for m, _ in _modules()])
def test_imports_point_down_the_layers(module, path):
    here = _package(module)
    wrong = [
        m for m in _imports(path) if _package(m) != here and LAYERS[_package(m)] >= LAYERS[here]
    ]
    assert wrong == [], f"{module} (layer {LAYERS[here]}) imports upward or sideways: {wrong}"


@pytest.mark.parametrize("path", sorted((ROOT / "examples").glob("*.py")), ids=lambda p: p.name)
def test_examples_use_no_cli_internals(path):
    # The examples show the public names: the library API and planner.app.scripts.
    assert "planner.app.cli" not in _imports(path)
