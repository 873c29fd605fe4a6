"""The package's layers: each module imports only from its own layer or the ones below,
so data flows one way (config -> model -> numerics -> nlp -> study -> output) and the
API and CLI sit on top. Read from the source (AST), so it costs no import."""

import ast
from pathlib import Path

from conftest import REPO

PACKAGE = REPO / "halfcar_opt"
#: The layers, lowest first: a module of a layer may import its own layer and those below.
LAYERS = (
    ("_version", "errors", "interrupt", "names"),
    ("config",),
    ("model",),
    ("numerics",),
    ("nlp",),
    ("study",),
    ("output",),
    ("api",),
    ("commands",),
    ("cli",),
)
RANK = {name: i for i, layer in enumerate(LAYERS) for name in layer}
#: Most lines a module may have (the house rule: about 400).
MAX_LINES = 420


def _unit(path: Path) -> str:
    """The layer unit of a module: its sub-package, or the top-level module's name."""
    return path.relative_to(PACKAGE).parts[0].removesuffix(".py")


def _imports(path: Path) -> set[str]:
    """The halfcar_opt units a module imports (absolute imports: the house style)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            raise AssertionError(f"{path}: relative import; use halfcar_opt.<layer>...")
        names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                 else [node.module] if isinstance(node, ast.ImportFrom) else [])
        for n in names:
            parts = n.split(".")
            if parts[0] == "halfcar_opt" and len(parts) > 1:
                out.add(parts[1])
            elif parts[0] == "halfcar_opt" and isinstance(node, ast.ImportFrom):
                out.update(a.name for a in node.names if a.name in RANK)
    return out


def modules():
    return [p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE]


def test_every_module_belongs_to_a_layer():
    assert {_unit(p) for p in modules()} <= set(RANK)


def test_imports_run_only_downward():
    upward = []
    for p in modules():
        here = RANK[_unit(p)]
        for u in _imports(p):
            if RANK[u] > here:
                upward.append(f"{p.relative_to(REPO)} imports halfcar_opt.{u}")
    assert not upward, upward


def test_no_import_circle_between_modules():
    # within a layer too: module -> the modules it imports, searched for a cycle
    graph = {}
    for p in modules():
        mod = ".".join(p.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")
        deps = set()
        for node in ast.walk(ast.parse(p.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and \
                    node.module.startswith("halfcar_opt."):
                deps.add(node.module)
                deps.update(f"{node.module}.{a.name}" for a in node.names)
        graph[mod] = deps
    graph = {m: {d for d in ds if d in graph and d != m} for m, ds in graph.items()}
    state: dict[str, int] = {}

    def visit(m, path):
        state[m] = 1
        for d in graph[m]:
            assert state.get(d) != 1, " -> ".join([*path, m, d])
            if d not in state:
                visit(d, [*path, m])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [])


def test_modules_are_small():
    big = {p.relative_to(REPO).as_posix(): n for p in modules()
           if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert not big, big


def test_the_command_line_loads_no_casadi_before_it_parses():
    import subprocess
    import sys

    code = "import sys, halfcar_opt.cli; assert 'casadi' not in sys.modules, 'casadi loaded'"
    subprocess.run([sys.executable, "-c", code], check=True)
