"""The direction of dependency, read from the source (nothing is imported).

- the library (``evgym/``) never imports the agents layer (``evgym.agents``, the
  repository's ``agents/`` folder), except the command-line layer (``evgym/cli.py``,
  ``evgym/commands/``) that drives it;
- no import circle among the modules of ``evgym/`` and ``agents/``;
- every module imports only its own layer or the layers below it
  (:data:`LAYERS`, as docs/design.md lists them).

Every ``import`` statement counts, also those inside functions (a lazy import is
still a dependency: it only hides the circle until the function runs).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# folder -> the package name it is installed as (pyproject.toml, package-dir)
PACKAGES = {"evgym": "evgym", "agents": "evgym.agents"}
AGENTS_NAMES = ("agents", "evgym.agents")  # the agents layer, under either name
CLI_LAYER = ("evgym.cli", "evgym.commands")
# bottom to top (docs/design.md, Layers); the package face `evgym` registers the envs
LAYERS = (
    ("evgym.errors", "evgym.config", "evgym.stats"),
    ("evgym.cycles",),
    ("evgym.physics",),
    ("evgym.vehicles",),
    ("evgym.controllers",),
    ("evgym.simulate",),
    ("evgym.envs", "evgym"),
    # the one SB3 VecEnv adapter (stable-baselines3 is optional: the `rl` extra)
    ("evgym.sb3_vec",),
    ("evgym.multiagent",),
    ("evgym.report", "evgym.tables", "evgym.testing", "evgym.discrepancy",
     "evgym.distributed", "evgym.calibration"),
    ("evgym.agents",),
    CLI_LAYER,
    # the docs generator describes the envs, the platoon and the CLI's parsers
    ("evgym.docgen",),
)


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    parts[0] = PACKAGES[parts[0]]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    mods = {}
    for folder in PACKAGES:
        for path in sorted((ROOT / folder).rglob("*.py")):
            mods[_module_name(path)] = path
    return mods


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, int]]:
    """(absolute module name, line) of every import in the file, at any depth."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base[:len(base) - node.level + (1 if is_pkg else 0)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            # `from pkg import sub` imports the module pkg.sub where there is one
            subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in MODULES]
            out += [(s, node.lineno) for s in subs] or [(mod, node.lineno)]
    return out


def _is_under(mod: str, packages) -> bool:
    return any(mod == p or mod.startswith(p + ".") for p in packages)


def _library_to_agents() -> list[str]:
    bad = []
    for name, path in MODULES.items():
        if not name.startswith("evgym.") or _is_under(name, AGENTS_NAMES + CLI_LAYER):
            continue
        for mod, line in _imports(name, path):
            if _is_under(mod, AGENTS_NAMES):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
    return bad


def _graph() -> dict[str, set[str]]:
    return {name: {m for m, _ in _imports(name, path) if m in MODULES and m != name}
            for name, path in MODULES.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One circle (a path back to its start) per strongly connected component of
    more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, comps = {}, {}, set(), [], []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = counter
                    counter += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph[child]))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == node:
                        break
                if len(comp) > 1:
                    comps.append(set(comp))
    return [_circle_in(graph, comp) for comp in comps]


def _circle_in(graph, comp: set[str]) -> list[str]:
    """A shortest path from the component's first module back to itself."""
    start = min(comp)
    prev, frontier = {start: None}, [start]
    while frontier:
        nxt = []
        for node in frontier:
            for child in sorted(graph[node] & comp):
                if child == start:
                    path = [node]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    return [start] + path[::-1][1:] + [start]
                if child not in prev:
                    prev[child] = node
                    nxt.append(child)
        frontier = nxt
    raise AssertionError(f"no circle in component {sorted(comp)}")


def _layer(mod: str) -> int:
    """Index in LAYERS of the longest package prefix of ``mod``."""
    best, best_len = None, -1
    for i, names in enumerate(LAYERS):
        for p in names:
            if (mod == p or mod.startswith(p + ".")) and len(p) > best_len:
                best, best_len = i, len(p)
    if best is None:
        raise AssertionError(f"module {mod} is in no layer of LAYERS")
    return best


def test_the_modules_are_found():
    # the checks below see the whole tree, not an empty one
    assert "evgym.envs.volt_env" in MODULES and "evgym.cli" in MODULES
    assert any(_is_under(m, AGENTS_NAMES) and m.endswith(".harness") for m in MODULES)


def test_library_does_not_import_the_agents():
    bad = _library_to_agents()
    assert not bad, ("the library imports the agents layer (only evgym/cli.py and "
                     "evgym/commands/ may):\n" + "\n".join(bad))


def test_nothing_imports_a_top_level_agents():
    # agents/ is installed as evgym.agents; a top-level `agents` exists only in a
    # checkout's working directory, so an import of it would break once installed
    bad = []
    for folder in ("evgym", "agents", "tests", "benchmarks", "examples"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            name = _module_name(path) if folder in PACKAGES else path.stem
            bad += [f"{path.relative_to(ROOT)}:{line} imports {mod}"
                    for mod, line in _imports(name, path) if _is_under(mod, ("agents",))]
    assert not bad, "imports of a top-level agents package:\n" + "\n".join(bad)


def test_no_import_circle():
    circles = _cycles(_graph())
    assert not circles, "import circles:\n" + "\n".join(" -> ".join(c) for c in circles)


def test_imports_point_down_the_layers():
    up = [f"{a} (layer {_layer(a)}) imports {b} (layer {_layer(b)})"
          for a, targets in sorted(_graph().items()) for b in sorted(targets)
          if _layer(b) > _layer(a)]
    assert not up, "imports that point up the layers:\n" + "\n".join(up)


@pytest.mark.parametrize("graph, expected", [
    ({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}, [["a", "b", "c", "a"]]),
    ({"a": {"b"}, "b": set(), "c": {"b"}}, []),
    ({"a": {"b"}, "b": {"a"}, "c": {"d"}, "d": {"c"}}, [["a", "b", "a"], ["c", "d", "c"]]),
])
def test_cycle_finder(graph, expected):
    assert sorted(_cycles(graph)) == expected


def test_lazy_and_relative_imports_are_read(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("def f():\n    from agents.protocol import Agent\n"
                   "from . import cli\nfrom .envs import core\n")
    found = sorted(m for m, _ in _imports("evgym.m", src))
    assert found == ["agents.protocol", "evgym.cli", "evgym.envs.core"]


def test_moved_names_keep_working():
    # the built-in controllers and vehicle_kind moved into the library; the agents
    # layer and the CLI re-export the same objects
    import evgym.agents.bev_rules as bev_rules
    import evgym.agents.rule_agents as rule_agents
    import evgym.agents.volt_rules as volt_rules
    import evgym.cli as cli
    from evgym import controllers, tables
    from evgym.vehicles.kind import vehicle_kind

    assert volt_rules.volt_supervisor is controllers.volt_supervisor
    assert volt_rules.VoltSupervisorParams is controllers.VoltSupervisorParams
    assert bev_rules.CONTROLLERS is controllers.CONTROLLERS
    assert rule_agents.vehicle_kind is vehicle_kind
    assert cli.text_table is tables.text_table
