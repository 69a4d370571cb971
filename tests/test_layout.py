"""The package's import graph follows the data flow: no package imports one above it, so no cycles."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "fdtde"

#: the flow, lowest first; a package may import only itself and those before it
LAYERS = ["_util", "model", "io", "estimation", "control", "sim", "detect", "report",
          "analysis", "paper", "ops", "api", "cli"]


def _package_of(module: str) -> str | None:
    parts = module.split(".")
    if parts[0] != "fdtde":
        return None
    return parts[1] if len(parts) > 1 else "<top>"


def _imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip: set[int] = set()
    for node in ast.walk(tree):          # imports under `if TYPE_CHECKING:` are for annotations only
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for sub in ast.walk(node):
                skip.add(id(sub))
    out = []
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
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
    bad = [why for src, dst, why in _edges()
           if src != "<top>" and dst != "<top>" and LAYERS.index(dst) > LAYERS.index(src)]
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
