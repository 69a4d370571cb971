"""The package's import graph follows the data flow: no package imports one above it, so no cycles."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "fdtde"

#: the flow, lowest first; a package may import only itself and those before it
LAYERS = [
    "_util",
    "model",
    "io",
    "sensors",
    "estimation",
    "control",
    "sim",
    "detect",
    "diagnosis",
    "calibration",
    "report",
    "identification",
    "experiments",
    "replays",
    "sweeps",
    "paper",
    "ops",
    "api",
    "cli",
]


def _package_of(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "fdtde":
        return None
    return parts[1] if len(parts) > 1 else "<top>"


def _imports(path: Path) -> list[tuple[int, str]]:
    """Every import of ``path``: at the top, inside functions and under ``if TYPE_CHECKING:`` alike."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "fdtde":
                out += [(node.lineno, f"fdtde.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, node.module))
    return out


def _edges() -> list[tuple[str, str, str]]:
    edges = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        src = rel.parts[0].removesuffix(".py") if len(rel.parts) > 1 or rel.name != "__init__.py" else "<top>"
        for line, mod in _imports(path):
            dst = _package_of(mod)
            if dst is None or dst == src:
                continue
            edges.append((src, dst, f"{rel}:{line} imports {mod}"))
    return edges


def test_every_package_is_in_a_layer():
    found = {p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    found |= {p.stem for p in ROOT.glob("*.py") if p.name != "__init__.py"}
    assert found <= set(LAYERS), f"not placed in the flow: {sorted(found - set(LAYERS))}"


def test_no_package_imports_one_above_it():
    bad = [
        why for src, dst, why in _edges() if src != "<top>" and dst != "<top>" and LAYERS.index(dst) > LAYERS.index(src)
    ]
    assert not bad, "imports against the flow:\n" + "\n".join(bad)


def test_nothing_imports_the_top_package():
    bad = [why for src, dst, why in _edges() if dst == "<top>"]
    assert not bad, "\n".join(bad)


def test_util_imports_nothing_of_fdtde():
    bad = [why for src, dst, why in _edges() if src == "_util"]
    assert not bad, "\n".join(bad)


def test_no_cycles_between_packages():
    graph: dict[str, set[str]] = {}
    for src, dst, _ in _edges():
        graph.setdefault(src, set()).add(dst)
    seen: dict[str, int] = {}

    def visit(n: str, stack: list[str]) -> None:
        if seen.get(n) == 1:
            pytest.fail("import cycle: " + " -> ".join(stack + [n]))
        if seen.get(n) == 2:
            return
        seen[n] = 1
        for m in sorted(graph.get(n, ())):
            visit(m, stack + [n])
        seen[n] = 2

    for node in sorted(graph):
        visit(node, [])


def test_isinstance_on_detectors_stays_inside_detect():
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        if rel.parts[0] == "detect":
            continue
        text = path.read_text(encoding="utf-8")
        for name in ("LeakageDetector", "CusumDetector", "ThresholdDetector"):
            if "isinstance(" in text and f", {name})" in text:
                bad.append(f"{rel}: isinstance(..., {name})")
    assert not bad, "\n".join(bad)


def _module_of(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    return ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)


def _module_graph() -> dict[str, set[str]]:
    """Module -> the fdtde modules it imports (``from pkg import name`` of a submodule counts as that module)."""
    modules = {_module_of(p): p for p in ROOT.rglob("*.py")}

    def resolve(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for mod, path in modules.items():
        out = graph.setdefault(mod, set())
        for _, target in _imports(path):
            got = resolve(target)
            if got and got != mod:
                out.add(got)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):  # `from fdtde.io import chunks`: the submodule itself
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for a in node.names:
                    if f"{node.module}.{a.name}" in modules:
                        out.add(f"{node.module}.{a.name}")
    return graph


def test_no_cycles_between_modules():
    """No import cycle anywhere in the tree, inside a package and through type-checking imports included."""
    graph = _module_graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def strong(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_the_mcap_format_is_written_once():
    """The magic and the opcodes live in fdtde/io/mcap/format.py; nobody compares a bare opcode."""
    import re

    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        text = path.read_text(encoding="utf-8")
        if str(rel) != "io/mcap/format.py" and "MCAP0" in text:
            bad.append(f"{rel}: defines the MCAP magic")
        for m in re.finditer(r"\bop\s*(==|!=)\s*(0x[0-9a-fA-F]+|\d+)\b", text):
            bad.append(f"{rel}: compares a bare opcode ({m.group(0)})")
    assert not bad, "\n".join(bad)


def test_no_private_name_crosses_modules():
    """``from fdtde.x import _name`` is a sign that a piece lives in the wrong module."""
    bad = []
    for path in sorted(ROOT.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("fdtde"):
                bad += [
                    f"{path.relative_to(ROOT)}: {node.module}.{a.name}"
                    for a in node.names
                    if a.name.startswith("_") and not a.name.startswith("__")
                ]
    assert not bad, "\n".join(bad)


def test_the_estimation_record_carries_no_detection_state():
    """Operating conditions are the detection layer's (ConditionedResidual), not a field of Residual."""
    from dataclasses import fields

    from fdtde.detect.conditions import ConditionedResidual
    from fdtde.estimation.residual import Residual

    assert "cond" not in {f.name for f in fields(Residual)}
    assert issubclass(ConditionedResidual, Residual)


def test_every_public_parameter_has_a_type_hint():
    """Public functions and methods hint every parameter; Numba kernels are exempt (Numba types them
    from the arrays it is called with, and their numpydoc docstrings give the shapes)."""
    missing = []
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        if any(p.startswith("_") and p != "__init__.py" for p in rel.parts):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        defs = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
        defs += [
            m
            for c in tree.body
            if isinstance(c, ast.ClassDef) and not c.name.startswith("_")
            for m in c.body
            if isinstance(m, ast.FunctionDef)
        ]
        for node in defs:
            if node.name.startswith("_") or any("njit" in ast.unparse(d) for d in node.decorator_list):
                continue
            a = node.args
            for x in a.posonlyargs + a.args + a.kwonlyargs + [v for v in (a.vararg, a.kwarg) if v]:
                if x.arg not in ("self", "cls") and x.annotation is None:
                    missing.append(f"{rel}:{node.lineno} {node.name}({x.arg})")
    assert not missing, f"{len(missing)} public parameter(s) without a hint:\n" + "\n".join(missing)


def test_the_library_imports_no_study():
    # the studies live in pipelines/<study>/ and use fdtde; fdtde never imports them, nor finds data from __file__
    bad = [
        f"{path.relative_to(ROOT)}:{line} imports {mod}"
        for path in sorted(ROOT.rglob("*.py"))
        for line, mod in _imports(path)
        if mod.split(".")[0] == "pipelines"
    ]
    assert bad == []
    assert not (ROOT / "analysis").exists()  # a package named for an activity held the studies once
    assert not [p for p in ROOT.rglob("*.py") if "shared\" / \"data" in p.read_text(encoding="utf-8")]


def test_the_source_carries_no_dates_or_issue_numbers():
    # what the code does and why, not when or under which ticket (history is in git and CHANGELOG.md)
    import re

    pattern = re.compile(r"\b20\d\d-\d\d-\d\d\b|(?<!numba )\bissue \d+", re.IGNORECASE)
    found = [
        f"{path.relative_to(ROOT)}:{i}"
        for path in sorted(ROOT.rglob("*.py"))
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        if pattern.search(line)
    ]
    assert found == []


#: modules allowed over MODULE_LINES, each with the reason it stays whole (none today)
LONG_MODULES: dict[str, str] = {}
MODULE_LINES = 500
FUNCTION_LINES = 100


def test_no_module_is_over_500_lines():
    long = {
        str(p.relative_to(ROOT)): n
        for p in sorted(ROOT.rglob("*.py"))
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MODULE_LINES
    }
    assert set(long) <= set(LONG_MODULES), f"modules over {MODULE_LINES} lines without a reason: {long}"


def _code_lines(node: ast.FunctionDef) -> int:
    """A function's lines without its docstring (documentation is not length of logic)."""
    n = node.end_lineno - node.lineno + 1  # type: ignore[operator]
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        n -= first.end_lineno - first.lineno + 1  # type: ignore[operator]
    return n


def test_no_function_is_over_100_lines_of_code():
    long = [
        f"{p.relative_to(ROOT)}:{node.lineno} {node.name} ({_code_lines(node)} lines)"
        for p in sorted(ROOT.rglob("*.py"))
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _code_lines(node) > FUNCTION_LINES
    ]
    assert long == [], "split these (a compiled kernel's one loop would be named here with its reason):\n" + "\n".join(
        long
    )


def test_the_api_is_a_facade_of_one_list_of_names():
    import fdtde
    import fdtde.api as api

    src = (ROOT / "api.py").read_text(encoding="utf-8")
    assert len(src.splitlines()) < 300
    tree = ast.parse(src)
    defined = [n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
    assert defined == ["__getattr__"], f"api.py defines {defined}: the work belongs to its owner modules"
    # one list: the top level's names are api.__all__ (plus its own few), none written out twice
    assert "_API" not in vars(fdtde) and set(fdtde.__all__) == set(fdtde._OWN) | set(api.__all__)
    for name in api.__all__:
        obj = getattr(api, name)
        owner = getattr(obj, "__module__", "") or ""
        assert owner.startswith("fdtde.") and owner != "fdtde.api", f"{name} is defined in the facade"
