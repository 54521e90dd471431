"""The import graph of ``jaxloco`` follows its layers: no import runs upward between the layers
named below, and no two modules import each other (no cycle at all).

Read from the source with ``ast`` (nothing is imported): every ``import`` of a ``jaxloco`` module,
at module level or inside a function (a lazy import is a dependency all the same), under
``TYPE_CHECKING`` too. ``docs/architecture.md`` draws the same layers.
"""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jaxloco"

# The layers, bottom first: a module may import its own layer and those below it. A name is the
# first part after ``jaxloco.`` (a package such as ``config`` covers its modules).
LAYERS: dict[str, tuple[str, ...]] = {
    "primitives": ("", "_validate", "_static", "_moved", "_quiet_mjx", "_logs", "_extras", "frames",
                   "kinematics",
                   "footmap", "stability", "commands", "curriculum", "distributions",
                   "normalization", "observation", "rewards", "randomization", "terrain",
                   "_terrain_generators", "_terrain_grid", "_terrain_sampling",
                   "_terrain_mujoco"),
    "configs": ("config", "deployment"),
    "learning": ("networks", "ppo", "_ppo_math", "learner"),
    "environment": ("robots", "robot", "env"),
    "interop": ("interop",),
    "running": ("cli", "rundir", "checkpoint", "training", "policy", "_policy_restore"),
    "deploy": ("export", "play"),
    "evaluation": ("evaluation",),
    "scripts": ("scripts",),
}
LAYER = {name: layer for layer, names in LAYERS.items() for name in names}


def _module_name(path: pathlib.Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, pathlib.Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _resolve(name: str, modules: dict[str, pathlib.Path]) -> str | None:
    """The jaxloco module ``name`` is, or the longest prefix of it that is one (``from
    jaxloco.config import EnvConfig`` imports ``jaxloco.config``)."""
    while name:
        if name in modules:
            return name
        name = name.rpartition(".")[0]
    return None


def imports(path: pathlib.Path, modules: dict[str, pathlib.Path]) -> list[tuple[int, str]]:
    """``(line, module)`` of every jaxloco module the file imports, anywhere in it."""
    me = _module_name(path)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from . import x / from .x import y
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            names = [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            target = _resolve(name, modules) if name.startswith("jaxloco") else None
            if target is not None and target != me:
                out.append((node.lineno, target))
    return out


def layer_of(module: str) -> str:
    """The layer of a module by its first part after ``jaxloco.``."""
    head = module.split(".")[1] if "." in module else ""
    if head not in LAYER:
        raise AssertionError(f"{module} is in no layer: name it in LAYERS (tests/"
                             f"test_architecture.py) and in docs/architecture.md")
    return LAYER[head]


def upward(edges: dict[str, list[tuple[int, str]]]) -> list[str]:
    """Every edge from a module to one of a higher layer, as ``"a:line imports b (x -> y)"``."""
    order = list(LAYERS)
    bad = []
    for src, targets in edges.items():
        for line, dst in targets:
            have, want = layer_of(src), layer_of(dst)
            if order.index(want) > order.index(have):
                bad.append(f"{src}:{line} imports {dst} ({have} -> {want})")
    return bad


def cycles(edges: dict[str, list[tuple[int, str]]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    graph = {src: sorted({dst for _, dst in targets}) for src, targets in edges.items()}
    index, low, on_stack, stack, found = {}, {}, set(), [], []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


@pytest.fixture(scope="module")
def edges() -> dict[str, list[tuple[int, str]]]:
    modules = _modules()
    return {name: imports(path, modules) for name, path in modules.items()}


def test_every_module_is_in_a_layer(edges):
    for module in edges:
        layer_of(module)


def test_no_import_runs_upward(edges):
    bad = upward(edges)
    assert not bad, "imports that run upward:\n  " + "\n  ".join(bad)


def test_no_two_modules_import_each_other(edges):
    found = cycles(edges)
    assert not found, f"import cycles: {found}"


def test_the_graph_is_read(edges):
    # the reader sees what is there: lazy imports, packages and their rooms
    assert (ROOT / "jaxloco" / "env.py").exists()
    assert "jaxloco.config" in {dst for _, dst in edges["jaxloco.env"]}
    assert "jaxloco.export" in {dst for _, dst in edges["jaxloco.play._world"]}  # a lazy one
    assert "jaxloco._policy_restore" in {dst for _, dst in edges["jaxloco.policy"]}  # lazy too
    assert "jaxloco.evaluation._setup" in {dst for _, dst in edges["jaxloco.evaluation"]}


def test_the_checks_fail_on_an_upward_import_and_on_a_cycle():
    toy = {"jaxloco.frames": [(3, "jaxloco.training")],  # a primitive reaching up
           "jaxloco.export": [(5, "jaxloco.play")], "jaxloco.play": [(7, "jaxloco.export")],
           "jaxloco.training": []}
    assert upward(toy) == [
        "jaxloco.frames:3 imports jaxloco.training (primitives -> running)"]
    assert cycles(toy) == [["jaxloco.export", "jaxloco.play"]]
    assert cycles({"a": [(1, "b")], "b": [(1, "c")], "c": [(1, "a")]}) == [["a", "b", "c"]]
    with pytest.raises(AssertionError, match="in no layer"):
        layer_of("jaxloco.nowhere")
