"""The package's layers: imports go only downwards, and no module imports itself in a circle."""
import ast
from pathlib import Path

import wcr

PACKAGE = Path(wcr.__file__).resolve().parent

#: layer of each top-level module or subpackage; a module may import only from a lower layer or
#: its own subpackage
LAYER = {"_version": 0, "stack_defects": 0, "physics": 1, "solver": 2, "control": 2, "fmi": 3,
         "cosim": 4, "studies": 4, "cli": 5, "__init__": 6}


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE).with_suffix("").parts
        yield parts, path


def _imports(parts, path):
    """The wcr modules (as part tuples) that module ``parts`` imports, lazily or not."""
    package = parts[:-1] if parts[-1] != "__init__" else parts[:-1]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level >= 1:
            base = package[:len(package) - (node.level - 1)]
            target = base + tuple(node.module.split(".")) if node.module else base
            for alias in node.names:
                sub = target + (alias.name,)
                if (PACKAGE.joinpath(*sub).with_suffix(".py")).exists() or PACKAGE.joinpath(*sub).is_dir():
                    found.add(sub)
                elif target:
                    found.add(target)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            assert not any(n == "wcr" or n.startswith("wcr.") for n in names), \
                f"{path}: absolute import of wcr (an FMU renames the package: use relative imports)"
    return found


def test_every_import_goes_to_a_lower_layer_or_within_its_subpackage():
    wrong = []
    for parts, path in _modules():
        for target in _imports(parts, path):
            same_package = len(parts) > 1 and target[0] == parts[0]
            if not same_package and LAYER[target[0]] >= LAYER[parts[0]]:
                wrong.append(f"{'.'.join(parts)} imports {'.'.join(target)}")
    assert wrong == []


def test_the_physics_imports_nothing_of_wcr():
    for parts, path in _modules():
        if parts[0] == "physics":
            assert all(t[0] == "physics" for t in _imports(parts, path)), parts


def test_no_import_circles():
    graph = {}
    for parts, path in _modules():
        key = parts[:-1] if parts[-1] == "__init__" else parts
        graph[key] = {t for t in _imports(parts, path) if t != key}
    state = {}

    def visit(node, trail):
        if state.get(node) == "done":
            return
        assert state.get(node) != "open", "import circle: " + " -> ".join(".".join(p) for p in trail + [node])
        state[node] = "open"
        for nxt in graph.get(node, ()):
            visit(nxt, trail + [node])
        state[node] = "done"

    for node in graph:
        visit(node, [])


def test_the_top_of_the_package_holds_at_most_six_modules():
    modules = sorted(p.name for p in PACKAGE.glob("*.py"))
    assert len(modules) <= 6, modules


def test_every_subpackage_says_what_lives_there_and_what_it_may_import():
    for init in PACKAGE.glob("*/__init__.py"):
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and "import" in doc.lower(), init
