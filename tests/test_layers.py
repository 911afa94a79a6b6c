"""The layout rules of docs/development.md, checked on the source: imports point down the floors, no import
cycles, only the report draws, and no function is longer than 80 lines.

Every module of ``fipp_cli`` is parsed with ``ast`` (nothing is imported). An import counts wherever it is: at
module level, under ``if TYPE_CHECKING:`` or inside a function (a function-level import is still a dependency;
it only delays it). Cycles are looked for among the imports that run when a module is imported (module level,
``TYPE_CHECKING`` aside), including the package ``__init__`` each import runs.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "fipp_cli"

#: each top-level module or package of fipp_cli -> its floor; a module may import its own floor and those below
FLOORS: dict[str, int] = {
    "cli": 4,
    "pipeline": 3,
    # the stages: flow, validate, plan, report, ingest, detect, experiment (and sim, the simulator they run on)
    **dict.fromkeys(("flow", "validate", "plan", "report", "ingest", "detect", "experiment", "sim"), 2),
    # what every stage stands on
    **dict.fromkeys(("stages", "session", "schema", "layout", "config", "recordings", "notices", "tracks", "grid"),
                    1),
    "errors": 0,
    "": 0,  # fipp_cli/__init__.py: the version, imports nothing
}

#: (importing module, imported module) -> why this upward import stays. Empty: every one was fixed.
ALLOWED_UPWARD: dict[tuple[str, str], str] = {}

#: cycles (sorted modules) through function-level imports that stay for now, and why
ALLOWED_CYCLES: dict[tuple[str, ...], str] = {}

#: who may import the report's figures: a library module does not draw; a stage draws its figures (docs/development.md)
DRAWERS = ("fipp_cli.report",)

#: who may import matplotlib: the report's figures, and the experiment's own report
MATPLOTLIB = ("fipp_cli.report.figures", "fipp_cli.experiment.report")

MAX_LINES = 80

#: functions over MAX_LINES lines that stay as they are, and why
LONG_FUNCTIONS: dict[str, str] = {
    "plan/astar.py::astar_kernel": "a numba kernel: the hot search loop with its neighbour expansion and edge cost "
                                   "inline (the heap operations are already its inline helpers); a further split "
                                   "passes its arrays to a call per edge, a change of speed shown only by benchmarks",
    "plan/lao.py::hexp_kernel": "a numba kernel (LAO*'s heuristic: an expected-cost lower bound settled like "
                                "Dijkstra), as astar_kernel",
    "plan/lao.py::lao_kernel": "a numba kernel (improved LAO*: traversal, expansion and backups in one loop), "
                               "as astar_kernel",
    "flow/models.py::reference_loop": "the models' equations one cell at a time in plain Python, literal on "
                                      "purpose: the ground truth the tests compare the vectorised models against "
                                      "and the baseline of benchmarks/bench_extract.py",
}


@dataclass(frozen=True)
class Import:
    source: str  # the importing module (dotted)
    target: str  # the imported module (dotted)
    line: int
    runtime: bool  # runs when ``source`` is imported (module level, not under TYPE_CHECKING)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _targets(module: str, is_package: bool, node: ast.Import | ast.ImportFrom) -> list[str]:
    """The fipp_cli modules an import statement names (``from pkg import name``: the submodule when there is one)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == "fipp_cli"]
    if node.level:
        base = module.split(".") if is_package else module.split(".")[:-1]
        base = base[: len(base) - (node.level - 1)]
        parent = ".".join([*base, *([node.module] if node.module else [])])
    else:
        parent = node.module or ""
    if parent.split(".")[0] != "fipp_cli":
        return []
    return [f"{parent}.{a.name}" if f"{parent}.{a.name}" in MODULES else parent for a in node.names]


def _walk(node: ast.AST, runtime: bool) -> list[tuple[ast.Import | ast.ImportFrom, bool]]:
    out: list[tuple[ast.Import | ast.ImportFrom, bool]] = []
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            out.append((child, runtime))
        elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            out += _walk(child, False)
        elif isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
            for stmt in child.body:
                out += _walk(ast.Module(body=[stmt], type_ignores=[]), False)
            for stmt in child.orelse:
                out += _walk(ast.Module(body=[stmt], type_ignores=[]), runtime)
        else:
            out += _walk(child, runtime)
    return out


def _imports() -> list[Import]:
    out = []
    for module, path in MODULES.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node, runtime in _walk(tree, True):
            out += [Import(module, t, node.lineno, runtime) for t in _targets(module, path.name == "__init__.py", node)]
    return out


IMPORTS = _imports()


def _floor_key(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _where(module: str) -> str:
    return str(MODULES[module].relative_to(PACKAGE.parent))


def test_the_scan_sees_the_package() -> None:
    """The parser finds the imports it must judge (a broken walk would make every check below pass)."""
    assert len(MODULES) > 100
    pairs = {(i.source, i.target, i.runtime) for i in IMPORTS}
    assert ("fipp_cli.cli.main", "fipp_cli.errors", True) in pairs
    # a function-level import, and a relative import of a sibling package's module
    assert ("fipp_cli.plan.stage", "fipp_cli.report.figures.plan", False) in pairs
    assert any(i.source == "fipp_cli.pipeline" and i.target == "fipp_cli.flow.field" and not i.runtime for i in IMPORTS)


def test_every_module_has_a_floor() -> None:
    unknown = sorted({_floor_key(m) for m in MODULES} - set(FLOORS))
    assert not unknown, f"place {unknown} on a floor of FLOORS (and in docs/development.md's layout)"


def test_imports_point_down() -> None:
    """cli -> pipeline -> stages -> stages.py / session / schema / layout / config / recordings / ... -> errors."""
    up = []
    for i in IMPORTS:
        a, b = FLOORS.get(_floor_key(i.source), 0), FLOORS.get(_floor_key(i.target), 0)
        if b > a and (i.source, i.target) not in ALLOWED_UPWARD:
            up.append(f"{_where(i.source)}:{i.line} imports {i.target} (floor {b} above its floor {a})")
    assert not up, "\n".join(up)


def test_the_allow_list_is_needed() -> None:
    """An allowed upward import that no longer exists leaves the list."""
    pairs = {(i.source, i.target) for i in IMPORTS}
    assert not [k for k in ALLOWED_UPWARD if k not in pairs]


def test_only_the_report_and_the_stages_draw() -> None:
    """The report's figures are imported by the report and by a stage (``<package>/stage.py``), never by a library
    module (the planner takes its figure as a callback from plan/stage.py); matplotlib only by the figures."""
    bad = [f"{_where(i.source)}:{i.line} imports {i.target}" for i in IMPORTS
           if i.target.startswith("fipp_cli.report.figures")
           and not i.source.startswith(DRAWERS) and not i.source.endswith(".stage")]
    for module, path in MODULES.items():
        if module.startswith(MATPLOTLIB):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            bad += [f"{_where(module)}:{node.lineno} imports {n}" for n in names if n.split(".")[0] == "matplotlib"]
    assert not bad, "\n".join(bad)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def _runtime_edges() -> dict[str, set[str]]:
    """Module -> the modules importing it runs: each target and the packages above it (their ``__init__``),
    the importer's own packages aside (they are already being imported)."""
    edges: dict[str, set[str]] = {m: set() for m in MODULES}
    for i in IMPORTS:
        if not i.runtime:
            continue
        own = {".".join(i.source.split(".")[:k]) for k in range(1, i.source.count(".") + 2)}
        parts = i.target.split(".")
        for k in range(1, len(parts) + 1):
            name = ".".join(parts[:k])
            if name in MODULES and name not in own:
                edges[i.source].add(name)
    return edges


def test_cycle_finder_finds_a_cycle() -> None:
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles() -> None:
    cycles = _cycles(_runtime_edges())
    assert not cycles, "import cycles (module level): " + "; ".join(" <-> ".join(c) for c in cycles)


def test_no_cycles_through_function_level_imports() -> None:
    """Nor through imports inside functions, which only hide a cycle (as ``flow/field.py`` <-> ``flow/store.py``
    and ``plan/planner.py`` <-> ``report/figures/plan.py`` did, issue 21): each direct import counts."""
    edges: dict[str, set[str]] = {m: set() for m in MODULES}
    for i in IMPORTS:
        if i.target in MODULES and i.target != i.source:
            edges[i.source].add(i.target)
    cycles = [c for c in _cycles(edges) if tuple(c) not in ALLOWED_CYCLES]
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)
    assert not [c for c in ALLOWED_CYCLES if list(c) not in _cycles(edges)], "an allowed cycle is gone: unlist it"


def _functions() -> dict[str, int]:
    """``path::name`` (path under fipp_cli/) -> lines of every function and method (def line to last line)."""
    out = {}
    for path in MODULES.values():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                key = f"{path.relative_to(PACKAGE).as_posix()}::{node.name}"
                out[key] = max(out.get(key, 0), (node.end_lineno or node.lineno) - node.lineno + 1)
    return out


FUNCTIONS = _functions()


def test_functions_are_short() -> None:
    """A function over 80 lines is split into named steps, unless LONG_FUNCTIONS says why not."""
    long = sorted(f"{k} ({n} lines)" for k, n in FUNCTIONS.items() if n > MAX_LINES and k not in LONG_FUNCTIONS)
    assert not long, "over 80 lines: " + ", ".join(long)


@pytest.mark.parametrize("key", sorted(LONG_FUNCTIONS))
def test_long_function_exceptions_are_still_long(key: str) -> None:
    """An exception that no longer exists or was shortened leaves the list."""
    assert FUNCTIONS.get(key, 0) > MAX_LINES
