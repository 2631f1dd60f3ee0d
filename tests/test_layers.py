"""The package's layers: every import in ``src/store_rig`` (lazy ones and those for type
checking included) goes from a layer to one before it in the README's table, or stays in
its own package, and no module imports itself back through others (no import cycle).

Read from the source with :mod:`ast`, so a new module or import that breaks the order fails
here with the offending import named."""
from __future__ import annotations

import ast
from pathlib import Path

from conftest import REPO

SRC = REPO / "src"
#: the README's table, top to bottom; a package imports only from lower ranks (and itself)
RANK = {"errors": 0, "util": 0, "bag": 1, "ros": 1, "model": 2, "monitor": 3, "stability": 4, "ident": 5,
        "mismatch": 6, "offline": 7, "nodes": 7, "suite": 8, "commands": 9, "cli": 10}


def _modules() -> dict[str, tuple[Path, bool]]:
    out = {}
    for p in (SRC / "store_rig").rglob("*.py"):
        parts = list(p.relative_to(SRC).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        out[".".join(parts[:-1] if is_pkg else parts)] = (p, is_pkg)
    return out


def _imports(mods: dict) -> dict[str, set[str]]:
    """module -> the store_rig modules it imports (a name imported from a package counts as
    its submodule when it is one)."""
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, (p, is_pkg) in mods.items():
        pkg = m.split(".") if is_pkg else m.split(".")[:-1]
        for n in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(n, ast.ImportFrom):
                base = pkg[:len(pkg) - (n.level - 1)] if n.level else []
                mod = ".".join(base + ([n.module] if n.module else [])) if n.level else (n.module or "")
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in mods else mod for a in n.names]
            elif isinstance(n, ast.Import):
                targets = [a.name for a in n.names]
            else:
                continue
            graph[m].update(t for t in targets if t in mods and t != m and not m.startswith(t + "."))
    return graph


def _layer(module: str) -> str:
    part = module.split(".")[1] if "." in module else ""
    return part.removesuffix(".py") if part else ""


def test_every_import_goes_down_the_layers():
    mods = _modules()
    assert {_layer(m) for m in mods if "." in m} <= set(RANK) | {"__init__"}, sorted({_layer(m) for m in mods})
    against = []
    for m, targets in _imports(mods).items():
        for t in targets:
            a, b = _layer(m), _layer(t)
            if a != b and a in RANK and b in RANK and RANK[b] >= RANK[a]:
                against.append(f"{m} imports {t} ({a} -> {b})")
    assert not against, "imports against the layer order:\n" + "\n".join(sorted(against))


def test_no_import_cycle():
    graph = _imports(_modules())
    state: dict[str, int] = {}
    cycles = []

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for t in sorted(graph[m]):
            if state.get(t) == 1:
                cycles.append(" -> ".join(path[path.index(t):] + [t]))
            elif t not in state:
                visit(t, path + [t])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles:\n" + "\n".join(cycles)
