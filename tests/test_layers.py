"""The package's layers import downward only, and no two modules import each other in a ring.

Each module of ``python/previs`` belongs to a layer; it may import its own layer and those below,
never one above. Every import counts: at the top of a file, inside a function (a lazy import) and
under ``if TYPE_CHECKING:``. The package's ``__init__`` (the names ``import previs`` gives) is
above every layer.

Run ``python tests/test_layers.py [PACKAGE_DIR]`` to print the graph, layer by layer.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "python" / "previs"

# Bottom to top. A module's layer is that of the longest name here that is it or its package.
LAYERS: list[tuple[str, ...]] = [
    ("errors", "_core", "trust", "units"),  # trust: the rule for a scene's code; units: pint
    ("model", "geometry"),  # geometry: meshes and primitives filled with atoms
    # matter: fluids' fills; bonds: bond rules and value checks; shapes: where a component's atoms are
    ("simulation", "trajectory", "measure", "workloads", "matter", "bonds", "shapes"),
    ("scene",),
    ("control", "fluids", "urdf"),  # controllers and sensors; robots, fluids built as scenes
    ("scenefile", "filekeys"),  # reads [[controller]] through control.scenetable; filekeys: its keys
    ("cli", "cli_run", "cli_view", "cli_geometry", "cli_sweep", "sweep", "view", "render"),
]
TOP = len(LAYERS)  # previs/__init__.py


def modules(root: Path) -> dict[str, Path]:
    """Dotted name (``previs.control.sensors``) -> file, for every module under ``root``."""
    out = {}
    for f in sorted(root.rglob("*.py")):
        parts = f.relative_to(root.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The modules of the package that ``name`` (at ``path``) imports, anywhere in its code:
    ``from .x import y`` counts ``x.y`` where that is a module, else ``x``."""

    def resolve(target: str) -> str | None:  # the longest known module it is or lies in
        parts = target.split(".")
        for n in range(len(parts), 0, -1):
            if ".".join(parts[:n]) in known:
                return ".".join(parts[:n])
        return None

    here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found: set[str | None] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found.update(resolve(a.name) for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            up = here[: len(here) - node.level + 1] if node.level else []
            base = ".".join(up + ([node.module] if node.module else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                found.add(sub if sub in known else resolve(base))
    return {m for m in found if m is not None and m != name}


def layer(name: str) -> int:
    parts = name.split(".")[1:]
    if not parts:
        return TOP
    best, best_len = None, 0
    for i, names in enumerate(LAYERS):
        for n in names:
            k = n.split(".")
            if parts[: len(k)] == k and len(k) > best_len:
                best, best_len = i, len(k)
    if best is None:
        raise AssertionError(f"module {name} is in no layer: add it to LAYERS in {Path(__file__).name}")
    return best


def graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    mods = modules(root)
    known = set(mods) | {"previs._core"}  # the compiled extension
    return {m: imports(m, p, known) for m, p in mods.items()}


def upward(g: dict[str, set[str]]) -> list[str]:
    return [
        f"{m} (layer {layer(m)}) imports {t} (layer {layer(t)})"
        for m, ts in sorted(g.items())
        for t in sorted(ts)
        if layer(t) > layer(m)
    ]


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected group of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_every_import_goes_down_or_stays_in_its_layer():
    assert upward(graph()) == []


def test_no_modules_import_each_other_in_a_ring():
    assert cycles(graph()) == []


def test_an_upward_import_and_a_ring_are_found(tmp_path):
    pkg = tmp_path / "previs"
    (pkg / "control").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from .model import Model\n")
    (pkg / "model.py").write_text("def f():\n    from .scene import Scene\n")
    (pkg / "scene.py").write_text("import typing\nif typing.TYPE_CHECKING:\n    from . import model\n")
    (pkg / "control" / "__init__.py").write_text("from .a import x\n")
    (pkg / "control" / "a.py").write_text("from .. import scene\nfrom . import b\n")
    (pkg / "control" / "b.py").write_text("from .a import y\n")
    g = graph(pkg)
    assert g["previs.control.a"] == {"previs.scene", "previs.control.b"}
    assert upward(g) == ["previs.model (layer 1) imports previs.scene (layer 3)"]
    assert sorted(cycles(g)) == [["previs.control.a", "previs.control.b"], ["previs.model", "previs.scene"]]


def main(root: Path) -> None:
    g = graph(root)
    for i in range(TOP, -1, -1):
        names = ", ".join(LAYERS[i]) if i < TOP else "previs/__init__"
        print(f"layer {i}: {names}")
        for m in sorted(x for x in g if layer(x) == i):
            to = ", ".join(sorted(t.removeprefix("previs.") for t in g[m])) or "-"
            print(f"  {m.removeprefix('previs.')} -> {to}")
    for line in upward(g):
        print(f"UPWARD: {line}")
    for ring in cycles(g):
        print(f"RING: {' <-> '.join(r.removeprefix('previs.') for r in ring)}")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else PACKAGE)
