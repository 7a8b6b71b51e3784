"""The package's shape: an acyclic import graph between subpackages, the layers in order, light imports."""

from __future__ import annotations

import ast
import pathlib
import re
import subprocess
import sys
from collections import defaultdict

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / "src" / "hybridnav"

#: lower layers never import higher ones (a package may import any package of a lower layer)
LAYERS = [
    {"errors"},
    {"geometry", "latency", "extras", "procs"},
    {"types", "config", "io", "threads"},
    {"conditions", "distributed"},
    {"robot", "world"},
    {"sim"},
    {"planning", "policy", "slam"},
    {"envs"},
    {"perception"},
    {"navigation"},
    {"closed_loop"},
    {"viz"},
    {"explore"},
    {"learning"},
    {"eval"},
    {"experiments", "bench"},
    {"demo", "node"},
    {"ros1"},
    {"ros2"},
    {"cli"},
]


def import_graph() -> dict[str, dict[str, list[str]]]:
    """Subpackage -> subpackages it imports (anywhere in its modules, inside functions too) -> where."""
    graph: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for f in SRC.rglob("*.py"):
        rel = f.relative_to(SRC)
        src = rel.parts[0].removesuffix(".py") if rel.parts[0] != "__init__.py" else "__init__"
        for node in ast.walk(ast.parse(f.read_text())):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            for name in names:
                parts = name.split(".")
                if parts[0] == "hybridnav" and len(parts) > 1 and parts[1] != src:
                    graph[src][parts[1]].append(f"{rel}:{node.lineno}")
    return graph


def module_graph() -> dict[str, dict[str, list[str]]]:
    """Module -> modules of the same subpackage it imports (anywhere, inside functions too) -> where."""
    graph: dict[str, dict[str, list[str]]] = defaultdict(lambda: defaultdict(list))
    for f in SRC.rglob("*.py"):
        rel = f.relative_to(SRC)
        if len(rel.parts) < 2:
            continue
        mod = ".".join(("hybridnav", *rel.with_suffix("").parts)).removesuffix(".__init__")
        package = "hybridnav." + rel.parts[0]
        for node in ast.walk(ast.parse(f.read_text())):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            for name in names:
                target = name if (SRC.parent / (name.replace(".", "/") + ".py")).exists() else None
                if target and target.startswith(package + ".") and target != mod:
                    graph[mod][target].append(f"{rel}:{node.lineno}")
    return graph


def _find_cycle(graph: dict[str, dict[str, list[str]]]) -> None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(n: str) -> None:
        state[n] = 1
        stack.append(n)
        for m in graph.get(n, {}):
            if state.get(m) == 1:
                cycle = [*stack[stack.index(m) :], m]
                where = {f"{a}->{b}": graph[a][b][:2] for a, b in zip(cycle, cycle[1:], strict=False)}
                pytest.fail(f"import cycle {' -> '.join(cycle)}: {where}")
            if m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def test_the_package_import_graph_has_no_cycles() -> None:
    _find_cycle(import_graph())


def test_no_import_circle_between_the_modules_of_a_package() -> None:
    graph = module_graph()
    assert graph["hybridnav.learning.train"], "the module graph sees imports inside functions"
    _find_cycle(graph)


def test_every_import_goes_down_the_layers() -> None:
    level = {p: k for k, layer in enumerate(LAYERS) for p in layer}
    packages = {
        p.name.removesuffix(".py")
        for p in SRC.iterdir()
        if p.name != "__init__.py"
        and not p.name.startswith((".", "_"))
        and (p.suffix == ".py" or (p / "__init__.py").exists())  # code, not data folders (profiles/)
    }
    assert packages <= set(level), f"place the new package(s) {sorted(packages - set(level))} in LAYERS"
    bad = [
        f"{a} -> {b} ({where[0]})"
        for a, deps in import_graph().items()
        if a != "__init__"
        for b, where in deps.items()
        if level[b] >= level[a]
    ]
    assert not bad, "imports that go up or sideways: " + "; ".join(bad)


def _loaded_after(statement: str) -> set[str]:
    code = f"import sys; {statement}; print('\\n'.join(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return set(out.split())


def test_the_planners_and_the_ros_node_load_no_simulator_env() -> None:
    statements = ("import hybridnav.navigation.classical", "import hybridnav.navigation.factory", "import hybridnav")
    for statement in statements:
        mods = _loaded_after(statement)
        assert "gymnasium" not in mods and "hybridnav.envs" not in mods, statement
        assert "hybridnav.sim.engine" not in mods, statement
    mods = _loaded_after("import hybridnav.node.node")
    assert not any(m.startswith("hybridnav.envs") for m in mods) and "gymnasium" not in mods


def test_importing_the_envs_registers_the_gymnasium_ids() -> None:
    mods = _loaded_after("import hybridnav.envs, gymnasium as g; assert 'hybridnav/Map2-v0' in g.registry")
    assert "hybridnav.envs.nav" in mods


def test_the_tests_mirror_the_package() -> None:
    """Each package has its folder of tests, named after it (tests of the top-level modules stay on top), and each
    folder of tests is a package's."""
    tests = pathlib.Path(__file__).resolve().parent
    folders = {p.name for p in tests.iterdir() if p.is_dir() and p.name not in ("data", "peers", "__pycache__")}
    packages = {p.name for p in SRC.iterdir() if (p / "__init__.py").exists()}
    assert folders == packages, f"packages without tests: {sorted(packages - folders)}; folders of no package: " + str(
        sorted(folders - packages)
    )
    for folder in folders:
        assert list((tests / folder).glob("test_*.py")), folder


def test_the_architecture_page_names_every_package_on_its_layer() -> None:
    """docs/architecture.md's table has one row per package and top-level module, on the row of its layer here."""
    page = (SRC.parents[1] / "docs" / "architecture.md").read_text()
    rows = re.findall(r"^\| (\d+) \| `(\w+)` \|", page, flags=re.M)
    documented = {name: int(layer) for layer, name in rows}
    expected = {p: k for k, layer in enumerate(LAYERS) for p in layer}
    assert len(rows) == len(documented), "a package is named twice in the table"
    assert documented == expected, {
        "missing": sorted(set(expected) - set(documented)),
        "not a package": sorted(set(documented) - set(expected)),
        "on another layer": sorted(n for n in set(documented) & set(expected) if documented[n] != expected[n]),
    }


def test_rooms_a_person_can_hold() -> None:
    """No module over 500 lines, no class over 300, no function over 80: a compiled kernel may take 150, and the
    plain-Python references the kernels are checked against (``reference.py``) are exempt."""
    too_long = []
    for f in sorted(SRC.rglob("*.py")):
        rel = f.relative_to(SRC)
        text = f.read_text()
        if len(text.splitlines()) > 500:
            too_long.append(f"{rel}: {len(text.splitlines())} lines")
        if f.name == "reference.py":
            continue
        for node in ast.walk(ast.parse(text)):
            size = (node.end_lineno or node.lineno) - node.lineno + 1 if hasattr(node, "lineno") else 0
            if isinstance(node, ast.ClassDef) and size > 300:
                too_long.append(f"{rel}: class {node.name} {size} lines")
            elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                kernel = any("jit" in ast.unparse(d) for d in node.decorator_list)
                if size > (150 if kernel else 80):
                    too_long.append(f"{rel}: {node.name} {size} lines")
    assert not too_long, too_long
