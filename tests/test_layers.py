"""The package's layers (issue 26.2): every import of surfanim, at module level or inside a
function, goes down the layers or stays within one, and import cycles stay at the one that is
for type checking only. An import that breaks this fails here, naming itself."""

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

#: Bottom to top. A module's layer is its first package below surfanim (or its own name).
LAYERS = [
    {"errors", "tolerances", "wording", "_lazy", "lru", "processes", "cpu", "progress", "memory", "files", "verify",
     "jsonfile"},
    {"data"},
    {"io", "shape"},
    {"blend", "graph", "solvers", "registration"},
    {"synthesis", "parametric", "appearance", "render"},
    {"studio"},
    {"api", "outputs", "app", "viewer", "demo", "warm"},
    {"cli", "__main__"},
]  # fmt: skip

#: Upward imports still to go (none: the runners are the application layer's, surfanim.app).
KNOWN_UPWARD: set[tuple[str, str]] = set()

#: The one cycle allowed: validate names MeshSequence in its annotations only.
TYPE_CHECKING_CYCLE = {"surfanim.data.sequence", "surfanim.data.validate"}


def import_graph() -> dict[str, set[str]]:
    """Module -> the surfanim modules it imports anywhere in its source."""
    modules = {}
    for f in (SRC / "surfanim").rglob("*.py"):
        name = ".".join(f.relative_to(SRC).with_suffix("").parts).removesuffix(".__init__")
        modules[name] = f
    graph = {}
    for name, f in modules.items():
        found = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if (
                isinstance(node, ast.ImportFrom)
                and node.module
                and node.module.startswith("surfanim")
                and not node.level
            ):
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    found.add(sub if sub in modules else node.module)
            elif isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name.startswith("surfanim")}
        # A package's own __init__ is imported by its submodules implicitly: not an edge.
        graph[name] = {m for m in found if m in modules and m != name and not name.startswith(m + ".")}
    return graph


def layer(module: str) -> int:
    parts = module.split(".")
    if len(parts) == 1:
        return len(LAYERS)  # the package's front door sits on top
    return next(i for i, names in enumerate(LAYERS) if parts[1] in names)


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected groups of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = set()
            while True:
                w = stack.pop()
                on.discard(w)
                group.add(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(group)

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_every_module_has_a_layer():
    unknown = sorted({m.split(".")[1] for m in import_graph() if "." in m} - set().union(*LAYERS))
    assert not unknown, f"give these a layer in tests/test_layers.py: {unknown}"


def test_imports_go_down_the_layers():
    graph = import_graph()
    upward = {(a, b) for a, bs in graph.items() for b in bs if layer(b) > layer(a)}
    assert upward <= KNOWN_UPWARD, f"imports up the layers: {sorted(upward - KNOWN_UPWARD)}"
    # 9 when issue 26 was filed; one gone from the list: take it out of KNOWN_UPWARD.
    assert upward == KNOWN_UPWARD, f"no longer imported, drop from KNOWN_UPWARD: {sorted(KNOWN_UPWARD - upward)}"


def test_one_import_cycle_for_type_checking_only():
    found = cycles(import_graph())
    assert found == [TYPE_CHECKING_CYCLE] or found == [], found
    validate = (SRC / "surfanim/data/validate.py").read_text()
    assert "if TYPE_CHECKING:\n    from surfanim.data.sequence import MeshSequence" in validate


def test_the_cycle_finder_finds_cycles():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(graph) == [{"a", "b", "c"}]


#: The most lines a function may span (issue 26.1), numba kernels and their factories apart:
#: a compiled loop reads best whole, and its factory only declares kernels.
MAX_FUNCTION_LINES = 80


def _is_kernel(node: ast.AST) -> bool:
    return any("jit" in ast.unparse(d) for d in getattr(node, "decorator_list", []))


def _declares_kernels(node: ast.AST) -> bool:
    return any(_is_kernel(n) for n in ast.walk(node) if n is not node and isinstance(n, ast.FunctionDef))


def test_no_function_is_over_80_lines():
    long = []
    for f in sorted((SRC / "surfanim").rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                lines = node.end_lineno - node.lineno + 1  # type: ignore[operator]
                if lines > MAX_FUNCTION_LINES and not (_is_kernel(node) or _declares_kernels(node)):
                    long.append(f"{f.relative_to(SRC)}:{node.lineno} {node.name} ({lines} lines)")
    assert not long, "\n".join(long)
