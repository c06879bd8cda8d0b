"""Imports point one way: no cycles, io below physics and models, and no library module imports an
entry point (`python -m dpi.<name>`)."""

import ast

from tests.helpers import ROOT

PACKAGES = ("dpi", "datamodules", "tasks")


def module_name(path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_imports() -> dict[str, set[str]]:
    """Module -> the project modules it imports (function-level imports included)."""
    files = {module_name(p): p for package in PACKAGES for p in (ROOT / package).rglob("*.py")}
    graph = {}
    for name, path in files.items():
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets.add(node.module)
                targets.update(f"{node.module}.{alias.name}" for alias in node.names)
        graph[name] = {t for t in targets if t in files and t != name}
    return graph


def entry_points() -> set[str]:
    return {
        name
        for name, path in ((module_name(p), p) for package in PACKAGES for p in (ROOT / package).rglob("*.py"))
        if '__name__ == "__main__"' in path.read_text()
    }


def test_the_import_graph_has_no_cycle():
    graph = project_imports()
    done, path = set(), []

    def visit(module):
        if module in path:
            raise AssertionError("import cycle: " + " -> ".join(path[path.index(module) :] + [module]))
        if module in done:
            return
        path.append(module)
        for target in sorted(graph[module]):
            visit(target)
        path.pop()
        done.add(module)

    for module in sorted(graph):
        visit(module)


def test_io_knows_files_not_physics_models_or_entry_points():
    graph, entries = project_imports(), entry_points()
    for module, targets in graph.items():
        if module == "dpi.io" or module.startswith("dpi.io."):
            banned = {
                t
                for t in targets
                if t.startswith(("dpi.sim", "dpi.model", "tasks")) or (t in entries and not t.startswith("dpi.io"))
            }
            assert not banned, f"{module} imports {sorted(banned)}"


def test_no_library_module_imports_an_entry_point():
    graph, entries = project_imports(), entry_points()
    assert {"dpi.train", "dpi.evaluate", "dpi.generate", "dpi.import_flex"} <= entries
    for module, targets in graph.items():
        if module not in entries:
            assert not targets & entries, f"{module} imports the entry points {sorted(targets & entries)}"


def calls_of(path, name: str) -> int:
    """How often a module calls a function or method called `name`."""
    tree = ast.parse(path.read_text())
    called = [n.func for n in ast.walk(tree) if isinstance(n, ast.Call)]
    return sum(1 for f in called if getattr(f, "id", None) == name or getattr(f, "attr", None) == name)


def test_graphs_are_built_and_states_advanced_by_the_learned_simulator_only():
    builders = {"dpi.graph.builder", "dpi.graph.batched"}
    for module, targets in project_imports().items():
        if targets & builders and not module.startswith("dpi.graph"):
            assert module in {"dpi.simulator", "datamodules.rollouts"}, f"{module} imports a graph builder"
    files = {module_name(p): p for package in PACKAGES for p in (ROOT / package).rglob("*.py")}
    advancing = {module for module, path in files.items() if calls_of(path, "advance")}
    assert advancing == {"dpi.simulator"}, f"states advanced outside the simulator's step loop: {advancing}"


def test_benchmarks_are_thin_command_lines_over_the_library():
    scripts = sorted((ROOT / "benchmarks").glob("*.py"))
    names = {p.stem for p in scripts}
    for path in scripts:
        assert len(path.read_text().splitlines()) < 80, f"{path.name}: a benchmark's measure goes in dpi/bench"
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                imported = [node.module or ""] + [alias.name for alias in node.names]
            elif isinstance(node, ast.Import):
                imported = [alias.name for alias in node.names]
            else:
                continue
            assert not {i.split(".")[0] for i in imported} & names, f"{path.name} imports a sibling script"
            private = [i for i in imported if i.split(".")[-1].startswith("_") and i != "__future__"]
            assert not private, f"{path.name} imports internals: {private}"


def test_the_package_list_names_every_package_and_installs_the_configs():
    import tomllib

    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {
        module_name(p.parent / "__init__.py") for package in PACKAGES for p in (ROOT / package).rglob("__init__.py")
    }
    assert set(setuptools["packages"]) == found | {"dpi.conf"}
    assert setuptools["package-dir"] == {"dpi.conf": "conf"}
