"""The import graph of src/rapm, read with ``ast`` (every import, function-local ones too):

* the mechanism is the one gate to the kernels: no module outside model/, kinematics/,
  dynamics/ and mechanism/ imports :mod:`rapm.kinematics` or :mod:`rapm.dynamics`
  (a consumer calls the mechanism's methods, or the kernel contract
  :mod:`rapm.mechanism.kernels`) -- issue 21's "a consumer never reaches around it";
* no import runs up the layers of :data:`LAYERS` (a package imports its own layer and
  the layers below it only), and every package has its place there;
* no import circle between modules (issue 27's "0 circles").

What the layers are is data here (:data:`LAYERS`), from the architecture: model ->
kinematics/dynamics -> mechanism -> control -> simulation -> experiments ->
studies/results -> CLI; a new package must be placed in it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import rapm

SRC = Path(rapm.__file__).resolve().parent.parent

#: The layers, bottom first: a unit (a subpackage of rapm, or a top-level module) may
#: import units of its own layer and of the layers below, never above. Within a layer,
#: imports are free but circles are not (see test_no_import_circles).
LAYERS: tuple[tuple[str, frozenset[str]], ...] = tuple(
    (name, frozenset(units))
    for name, units in (
        ("base", {"rapm.errors", "rapm._cache", "rapm._interrupts", "rapm._jit", "rapm.files"}),
        ("model", {"rapm.model"}),
        ("kernels", {"rapm.kinematics", "rapm.dynamics"}),
        ("mechanism", {"rapm.mechanism"}),
        ("trajectories", {"rapm.trajectories"}),
        ("control", {"rapm.control"}),
        ("faults", {"rapm.faults"}),
        ("simulation", {"rapm.simulation"}),
        ("machines", {"rapm.hardware", "rapm.mujoco", "rapm.check"}),
        ("front", {"rapm"}),  # rapm/__init__.py: the errors, the lazy public names
        ("plots", {"rapm.plots"}),
        ("experiments", {"rapm.experiments", "rapm.identify"}),
        ("results", {"rapm.results"}),
        ("studies", {"rapm.studies"}),
        ("applications", {"rapm.calibration", "rapm._warm"}),
        ("cli", {"rapm.cli"}),
    )
)

#: The packages allowed to import the kernels: the gate and what it is built on.
GATE = ("rapm.model", "rapm.kinematics", "rapm.dynamics", "rapm.mechanism")
KERNELS = ("rapm.kinematics", "rapm.dynamics")


def _modules(src: Path = SRC) -> dict[str, Path]:
    out = {}
    for f in sorted((src / "rapm").rglob("*.py")):
        parts = list(f.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _imports(mods: dict[str, Path]) -> list[tuple[str, str, int]]:
    """``(importer, imported, line)`` for every import of a rapm module, resolved to a
    module where it names one (``from .. import _interrupts`` -> ``rapm._interrupts``)."""
    out = []
    for mod, f in mods.items():
        pkg = mod if f.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                names = [
                    f"{target}.{a.name}" if f"{target}.{a.name}" in mods else target
                    for a in node.names
                ]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for t in names:
                if t == "rapm" or t.startswith("rapm."):
                    out.append((mod, t, node.lineno))
    return out


def _unit(mod: str) -> str:
    return ".".join(mod.split(".")[:2])


def _under(mod: str, roots) -> bool:
    return any(mod == r or mod.startswith(r + ".") for r in roots)


MODULES = _modules()
IMPORTS = _imports(MODULES)


def test_the_graph_is_read():
    """The reader sees the imports it must (a broken reader would pass everything)."""
    assert len(MODULES) > 100 and len(IMPORTS) > 300
    pairs = {(a, b) for a, b, _ in IMPORTS}
    assert ("rapm.mechanism.point", "rapm.kinematics.chain") in pairs
    assert ("rapm.control.law", "rapm.control.observer") in pairs
    assert ("rapm.results.resultset", "rapm._interrupts") in pairs  # from .. import _interrupts


def test_no_consumer_imports_a_kernel():
    """Outside the gate, kinematics and dynamics come through rapm.mechanism only."""
    bad = sorted(
        {
            f"{MODULES[a].relative_to(SRC)}:{line}: imports {b}"
            for a, b, line in IMPORTS
            if not _under(a, GATE) and _under(b, KERNELS)
        }
    )
    assert not bad, (
        "these reach around the mechanism to a kernel (import it from "
        "rapm.mechanism.kernels.point/.platform/.actuators, or call the mechanism's "
        "method; /work/wt/iface_rewrite.py rewrites them):\n" + "\n".join(bad)
    )


def test_every_unit_has_a_layer():
    placed = set().union(*(units for _, units in LAYERS))
    missing = sorted({_unit(m) for m in MODULES} - placed)
    assert not missing, f"place these in tests/test_layers.py LAYERS: {missing}"
    assert sum(len(u) for _, u in LAYERS) == len(placed), "a unit is in two layers"


def test_no_import_runs_up_the_layers():
    level = {u: i for i, (_, units) in enumerate(LAYERS) for u in units}
    name = [n for n, _ in LAYERS]
    up = []
    for a, b, line in IMPORTS:
        ua, ub = _unit(a), _unit(b)
        if ua in level and ub in level and level[ub] > level[ua]:
            up.append(
                f"{MODULES[a].relative_to(SRC)}:{line}: {ua} ({name[level[ua]]}) imports "
                f"{b} ({name[level[ub]]}, above it)"
            )
    assert not up, "imports running up the layers:\n" + "\n".join(up)


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan, iterative)."""
    index, low, on, stack, out = {}, {}, set(), [], []
    counter = 0
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_cycle_finder_finds_cycles():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circles():
    """No module imports, however indirectly, a module that imports it back (a package's
    ``__init__`` importing its own submodules is the package, not an arrow back)."""
    edges: dict[str, set[str]] = {}
    for a, b, _ in IMPORTS:
        if b not in MODULES or a == b:
            continue
        if MODULES[b].name == "__init__.py" and a.startswith(b + "."):
            continue  # a submodule importing names from its own package's __init__
        edges.setdefault(a, set()).add(b)
    circles = _cycles(edges)
    assert not circles, "import circles:\n" + "\n".join(" <-> ".join(c) for c in circles)
