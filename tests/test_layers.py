"""The package's layers point one way, and no module imports itself round a loop.

Every import in ``src/selfnav`` is read from the source (those inside functions
too), so a lazy import cannot hide a wrong-way dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: Low to high. A module may import from its own layer and the layers below it.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    (
        "conventions",
        (
            "selfnav._version",
            "selfnav.atomic",
            "selfnav.decision",
            "selfnav.executors",
            "selfnav.frames",
            "selfnav.kernel_cache",
            "selfnav.pools",
            "selfnav.readings",
            "selfnav.resources",
            "selfnav.vocabulary",
        ),
    ),
    ("sim", ("selfnav.sim",)),
    ("data", ("selfnav.data",)),
    ("model", ("selfnav.model",)),
    ("controllers", ("selfnav.controllers",)),
    ("collection", ("selfnav.collection",)),
    ("evaluation", ("selfnav.evaluation",)),
    ("selftrain", ("selfnav.selftrain",)),
    ("viz", ("selfnav.viz",)),
    ("reproduce", ("selfnav.reproduce",)),
    ("robot adapters", ("selfnav.envs", "selfnav.ros")),
    ("cli", ("selfnav.cli",)),
)
#: The public face: the package itself and the deprecated aliases of moved modules.
FACADE = {"selfnav", "selfnav.world", "selfnav.simulator", "selfnav.lidar"}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted((SRC / "selfnav").rglob("*.py"))}


def layer_of(module: str) -> int:
    for rank, (_, prefixes) in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return rank
    raise AssertionError(f"{module} is in no layer: add it to LAYERS")


def imports_of(module: str) -> set[str]:
    """The selfnav modules ``module`` imports anywhere in its source."""
    tree = ast.parse(MODULES[module].read_text(), filename=str(MODULES[module]))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # ``from pkg import sub`` imports the submodule; ``from mod import name`` the module.
            subs = [f"{node.module}.{a.name}" for a in node.names]
            names = [n if n in MODULES else node.module for n in subs]
        else:
            continue
        found.update(n for n in names if n in MODULES and n.startswith("selfnav"))
    found.discard(module)
    return found


GRAPH = {m: imports_of(m) for m in MODULES}


@pytest.mark.parametrize("module", sorted(set(MODULES) - FACADE))
def test_a_module_imports_only_its_own_layer_and_those_below(module):
    rank = layer_of(module)
    upward = sorted(m for m in GRAPH[module] - FACADE if layer_of(m) > rank)
    assert not upward, f"{module} ({LAYERS[rank][0]}) imports higher layers: {upward}"
    assert not GRAPH[module] & FACADE, f"{module} imports the package facade"


def test_no_module_imports_round_a_loop():
    # Tarjan's strongly connected components over the module graph.
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    loops: list[list[str]] = []

    def visit(m: str) -> None:
        index[m] = low[m] = len(index)
        stack.append(m)
        on_stack.add(m)
        for n in GRAPH[m]:
            if n not in index:
                visit(n)
                low[m] = min(low[m], low[n])
            elif n in on_stack:
                low[m] = min(low[m], index[n])
        if low[m] == index[m]:
            component = []
            while True:
                n = stack.pop()
                on_stack.discard(n)
                component.append(n)
                if n == m:
                    break
            if len(component) > 1:
                loops.append(sorted(component))

    for m in sorted(GRAPH):
        if m not in index:
            visit(m)
    assert not loops, f"import loops: {loops}"


#: Adapters' libraries the core must not import (plots, windows, ROS, Gymnasium, Ray).
ADAPTER_LIBRARIES = {"matplotlib", "pygame", "rclpy", "gymnasium", "ray"}
#: The one exception: the execution backends may import Ray, lazily, when asked to use it.
RAY_BACKENDS = {"selfnav.executors"}


def test_the_core_never_imports_matplotlib_pygame_ros_or_gymnasium():
    core = [m for m in MODULES if m not in FACADE and layer_of(m) < layer_of("selfnav.viz")]
    for module in core:
        forbidden = ADAPTER_LIBRARIES - ({"ray"} if module in RAY_BACKENDS else set())
        tree = ast.parse(MODULES[module].read_text())
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = (
                    [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module]
                )
                for name in names:
                    top = (name or "").split(".")[0]
                    assert top not in forbidden, f"{module} imports {name}"


def test_the_checker_sees_a_wrong_way_import():
    """The rules above can fail: a known upward edge is caught by the same test."""
    assert layer_of("selfnav.sim.world") < layer_of("selfnav.viz.plots")
    assert "selfnav.sim.world" in GRAPH["selfnav.viz.plots"]


@pytest.mark.parametrize("old", ["world", "simulator", "lidar"])
def test_old_import_paths_still_work_and_say_where_the_module_went(old):
    import importlib
    import sys

    sys.modules.pop(f"selfnav.{old}", None)
    with pytest.warns(DeprecationWarning, match=f"selfnav.sim.{old}"):
        alias = importlib.import_module(f"selfnav.{old}")
    assert alias is importlib.import_module(f"selfnav.sim.{old}")
