"""cadp_client's modules import one another in one direction only: no import cycle.

Every module of clients/python/cadp_client (the generated _gen/ left out) is parsed with `ast`,
and every import statement counts wherever it stands: inside a function, a method, a `try` or an
`if TYPE_CHECKING:`. A function-local import does not remove a cycle, it only defers it to the
first call (client.py and runs.py imported each other that way before cadp_client/types.py).
Imports by name at run time (importlib.import_module) are not seen.

An edge goes to the module an import names: `from cadp_client.types import Batch` -> types,
`from cadp_client import plot` -> plot (a submodule), `from cadp_client import Client` ->
cadp_client itself (__init__.py), so a submodule that imports from the package's __init__, which
imports that submodule, is a cycle. The parent package that Python loads first for any submodule
import is not an edge (every submodule would otherwise form a cycle with __init__.py).
"""
import ast
import collections
import os
from typing import Dict, List, Optional, Tuple

import pytest

from conftest import ROOT

PACKAGE_DIR = os.path.join(ROOT, "clients", "python", "cadp_client")
GENERATED = "_gen"

# {importing module: {imported module: "file:line (in function)" of its first import}}
Graph = Dict[str, Dict[str, str]]


def package_modules(package_dir: str) -> Dict[str, str]:
    """{dotted module name: path} for the package's .py files, _gen/ left out. The package's name
    is its folder's; __init__.py is the package itself."""
    package = os.path.basename(os.path.normpath(package_dir))
    modules = {}
    for folder, subfolders, files in os.walk(package_dir):
        subfolders[:] = sorted(d for d in subfolders if d != GENERATED and d != "__pycache__")
        parts = [package] + os.path.relpath(folder, package_dir).split(os.sep)
        parts = [p for p in parts if p != "."]
        for name in sorted(files):
            if name.endswith(".py"):
                stem = name[:-3]
                dotted = ".".join(parts if stem == "__init__" else parts + [stem])
                modules[dotted] = os.path.join(folder, name)
    return modules


class _ImportVisitor(ast.NodeVisitor):
    """Collects (imported module, line, enclosing function) for every import in a module."""

    def __init__(self, module: str, is_package: bool, modules: Dict[str, str]):
        self.module = module
        self.is_package = is_package
        self.modules = modules
        self.scope: List[str] = []
        self.found: List[Tuple[str, int, str]] = []

    def _known(self, dotted: str) -> Optional[str]:
        """`dotted` if it is one of the package's modules, else its longest such prefix."""
        parts = dotted.split(".")
        for n in range(len(parts), 0, -1):
            candidate = ".".join(parts[:n])
            if candidate in self.modules:
                return candidate
        return None

    def _add(self, target: Optional[str], node: ast.AST) -> None:
        if target is not None and target != self.module:
            self.found.append((target, node.lineno, ".".join(self.scope)))

    def _scoped(self, node) -> None:
        self.scope.append(node.name)
        self.generic_visit(node)
        self.scope.pop()

    visit_FunctionDef = visit_AsyncFunctionDef = visit_ClassDef = _scoped

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self._add(self._known(alias.name), node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:  # relative: from the module's own package, one level up per extra dot
            base = self.module.split(".") if self.is_package else self.module.split(".")[:-1]
            base = base[:len(base) - (node.level - 1)]
            source = ".".join(base + ([node.module] if node.module else []))
        else:
            source = node.module
        for alias in node.names:
            submodule = "%s.%s" % (source, alias.name)
            self._add(submodule if submodule in self.modules else self._known(source), node)


def import_graph(package_dir: str) -> Graph:
    """The imports between the package's modules (see the module docstring for what counts)."""
    modules = package_modules(package_dir)
    graph: Graph = {m: {} for m in modules}
    for module, path in modules.items():
        with open(path) as f:
            tree = ast.parse(f.read(), filename=path)
        visitor = _ImportVisitor(module, os.path.basename(path) == "__init__.py", modules)
        visitor.visit(tree)
        where = os.path.relpath(path, os.path.dirname(os.path.normpath(package_dir)))
        for target, line, scope in visitor.found:
            graph[module].setdefault(
                target, "%s:%d%s" % (where, line, " (in %s)" % scope if scope else ""))
    return graph


def find_cycles(graph: Graph) -> List[List[str]]:
    """One cycle [a, b, ..., a] per group of modules that reach one another (Tarjan's strongly
    connected components), each starting at the group's first module by name."""
    index, low, on_stack, stack, groups = {}, {}, set(), [], []

    def connect(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                groups.append(group)

    for v in sorted(graph):
        if v not in index:
            connect(v)
    cycles = []
    for group in sorted(groups, key=min):
        # Breadth-first inside the group: the shortest way from `start` back to itself.
        start = min(group)
        previous, queue, last = {start: None}, collections.deque([start]), None
        while last is None:
            v = queue.popleft()
            for w in sorted(graph[v]):
                if w == start:
                    last = v
                    break
                if w in group and w not in previous:
                    previous[w] = v
                    queue.append(w)
        cycle = [start]  # back from the module that imports `start`, to `start`
        while last is not None:
            cycle.append(last)
            last = previous[last]
        cycles.append(cycle[::-1])
    return cycles


def check_no_import_cycle(package_dir: str) -> None:
    """Fails with each cycle and the import statement behind each of its arrows."""
    graph = import_graph(package_dir)
    cycles = find_cycles(graph)
    if cycles:
        lines = []
        for cycle in cycles:
            lines.append("  " + " -> ".join(cycle))
            lines += ["      %s -> %s: %s" % (a, b, graph[a][b]) for a, b in zip(cycle, cycle[1:])]
        raise AssertionError("import cycle in %s:\n%s" % (package_dir, "\n".join(lines)))


def test_cadp_client_has_no_import_cycle():
    graph = import_graph(PACKAGE_DIR)
    # The walk saw the package (and not the generated stubs).
    assert {"cadp_client", "cadp_client.__main__", "cadp_client.client",
            "cadp_client.runs"} <= set(graph)
    assert not any(GENERATED in m.split(".") for m in graph)
    check_no_import_cycle(PACKAGE_DIR)


def _write_package(root, files: Dict[str, str]) -> str:
    package_dir = os.path.join(str(root), "cadp_client")
    for name, text in files.items():
        path = os.path.join(package_dir, name)
        os.makedirs(os.path.dirname(path), exist_ok=True)
        with open(path, "w") as f:
            f.write(text)
    return package_dir


# The shape of the package before types.py: client.py and runs.py import each other, each inside
# a function, which hid the cycle from Python but not from this test.
BEFORE_TYPES = {
    "__init__.py": "from cadp_client.client import Client\nfrom cadp_client.runs import Run\n",
    "client.py": ("from cadp_client.tensors import to_numpy\n"
                  "class Client:\n"
                  "    def run(self, run_id):\n"
                  "        from cadp_client.runs import Run\n"
                  "        return Run(self, run_id)\n"),
    "runs.py": ("from cadp_client.tensors import to_numpy\n"
                "class Run:\n"
                "    def spec(self):\n"
                "        from cadp_client.client import EnvSpec\n"),
    "tensors.py": "import numpy as np\n",
    "_gen/cadp/v1/x_pb2.py": "from cadp_client import client\n",  # generated: not parsed
}


@pytest.mark.parametrize("files, cycle", [
    (BEFORE_TYPES, "cadp_client.client -> cadp_client.runs -> cadp_client.client"),
    # Relative imports, three modules round.
    ({"__init__.py": "", "a.py": "from . import b\n", "b.py": "from .c import f\n",
      "c.py": "def f():\n    from .a import g\n"},
     "cadp_client.a -> cadp_client.b -> cadp_client.c -> cadp_client.a"),
    # A submodule importing a name from the package's __init__, which imports the submodule.
    ({"__init__.py": "from cadp_client.client import Client\n",
      "client.py": "import typing\nif typing.TYPE_CHECKING:\n    from cadp_client import Run\n"},
     "cadp_client -> cadp_client.client -> cadp_client"),
])
def test_a_cycle_is_found_and_named(tmp_path, files, cycle):
    package_dir = _write_package(tmp_path, files)
    with pytest.raises(AssertionError) as failure:
        check_no_import_cycle(package_dir)
    message = str(failure.value)
    assert cycle in message
    if files is BEFORE_TYPES:  # each arrow names its import and the function it hides in
        assert "cadp_client/client.py:4 (in Client.run)" in message
        assert "cadp_client/runs.py:4 (in Run.spec)" in message


def test_one_way_imports_pass(tmp_path):
    package_dir = _write_package(tmp_path, {
        "__init__.py": "from cadp_client.client import Client\nfrom cadp_client import plot\n",
        "client.py": "from cadp_client.runs import Run\nfrom cadp_client import types\n",
        "runs.py": "from cadp_client.types import Batch\ndef f():\n    import cadp_client.types\n",
        "types.py": "import numpy\n", "plot.py": "def g():\n    import matplotlib\n"})
    assert import_graph(package_dir)["cadp_client.client"].keys() == {
        "cadp_client.runs", "cadp_client.types"}
    check_no_import_cycle(package_dir)
