"""The layer rules of docs/architecture.md, checked on the source (every import, including those
hidden inside functions):

contract (rg_common) -> services (each imports only rg_common) -> lab (rg_lab) -> stack (rg_stack)

* a service imports no other ``rg_*`` package, and rg_common imports none at all;
* the pure cores (``rg_controller.core``, ``rg_planner.core``) import no zenoh, mujoco, torch,
  no wall clock and no global RNG;
* every package's pyproject declares each third-party or workspace package it imports;
* no import circles inside a package.
"""

from __future__ import annotations

import ast
import importlib.metadata
import re
import sys
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SERVICES = ("rg_sim", "rg_controller", "rg_planner", "rg_tracker", "rg_recorder", "rg_hand_io")
ALLOWED_RG = {
    "rg_common": set(),
    **{s: {"rg_common"} for s in SERVICES},
    "rg_lab": {"rg_common", *SERVICES},
    "rg_stack": {"rg_common", "rg_lab"},
}
CORES = ("rg_controller.core", "rg_planner.core", "rg_tracker.core")
CORE_FORBIDDEN_MODULES = {"zenoh", "mujoco", "torch", "random", "datetime", "rerun"}
SEEDED_RNG = {"default_rng", "SeedSequence", "Generator", "PCG64"}
"""np.random names a pure core may use: generators built from a seed it was given."""


def _impurities(path: Path) -> list[str]:
    """Wall-clock reads (``time.*``/``datetime.*`` outside a parameter default, where a clock is
    injected) and global or unseeded RNG (``np.random.<fn>`` other than seeded generators)."""
    tree = ast.parse(path.read_text())
    defaults = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for d in node.args.defaults + [d for d in node.args.kw_defaults if d is not None]:
                defaults |= {id(n) for n in ast.walk(d)}
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and id(node) not in defaults:
            owner = ast.unparse(node.value)
            if owner in ("time", "datetime"):
                bad.append(f"{node.lineno}: {owner}.{node.attr}")
            if owner in ("np.random", "numpy.random") and node.attr not in SEEDED_RNG:
                bad.append(f"{node.lineno}: {owner}.{node.attr} (global RNG)")
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "default_rng"
                and not node.args and not node.keywords):
            bad.append(f"{node.lineno}: unseeded default_rng()")
    return bad


@dataclass(frozen=True)
class Package:
    name: str  # import name
    root: Path  # the folder holding pyproject.toml
    src: Path  # the import package's folder

    def modules(self) -> dict[str, Path]:
        out = {}
        for f in sorted(self.src.rglob("*.py")):
            rel = f.relative_to(self.src.parent).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
        return out


def _packages() -> list[Package]:
    roots = [ROOT / "shared", ROOT / "stack", ROOT / "lab", *sorted((ROOT / "services").iterdir())]
    pkgs = []
    for r in roots:
        if not (r / "pyproject.toml").is_file():
            continue
        (src,) = [p for p in (r / "src").iterdir() if p.is_dir() and (p / "__init__.py").is_file()]
        pkgs.append(Package(src.name, r, src))
    return pkgs


PACKAGES = _packages()


def _imports(module: str, path: Path) -> list[tuple[str, int]]:
    """Absolute names of every module imported anywhere in the file (relative imports resolved)."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[: len(base) - node.level + 1]
                mod = ".".join(anchor + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((mod, node.lineno))
            # `from pkg import sub` may import a submodule
            out += [(f"{mod}.{a.name}", node.lineno) for a in node.names]
    return out


def _all_imports(pkg: Package) -> dict[str, list[tuple[str, int]]]:
    return {m: _imports(m, p) for m, p in pkg.modules().items()}


@cache
def _distributions() -> dict[str, set[str]]:
    return {k: {_norm(d) for d in v} for k, v in importlib.metadata.packages_distributions().items()}


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _declared(pkg: Package) -> set[str]:
    project = tomllib.loads((pkg.root / "pyproject.toml").read_text())["project"]
    reqs = list(project.get("dependencies", []))
    for extra in project.get("optional-dependencies", {}).values():
        reqs += extra
    return {_norm(re.match(r"[A-Za-z0-9_.\-]+", r).group(0)) for r in reqs}


def _top(name: str) -> str:
    return name.split(".")[0]


@pytest.mark.parametrize("pkg", PACKAGES, ids=lambda p: p.name)
def test_packages_import_only_the_layers_below(pkg):
    allowed = ALLOWED_RG[pkg.name] | {pkg.name}
    bad = [f"{m}:{line} imports {name}" for m, imps in _all_imports(pkg).items() for name, line in imps
           if _top(name).startswith("rg_") and _top(name) not in allowed]
    assert not bad, f"{pkg.name} may import only {sorted(allowed)}:\n" + "\n".join(bad)


@pytest.mark.parametrize("pkg", PACKAGES, ids=lambda p: p.name)
def test_pyproject_declares_every_import(pkg):
    declared = _declared(pkg)
    dists = _distributions()
    missing = []
    for m, imps in _all_imports(pkg).items():
        for name, line in imps:
            top = _top(name)
            if top in sys.stdlib_module_names or top == pkg.name or top == "__future__":
                continue
            if top.startswith("rg_"):
                need = {_norm(top)}
            elif top in dists:
                need = dists[top]
            else:
                continue  # a submodule-style name of `from x import y` where y is not a module
            if not need & declared:
                missing.append(f"{m}:{line} imports {top} ({'/'.join(sorted(need))})")
    assert not missing, f"{pkg.root.relative_to(ROOT)}/pyproject.toml does not declare:\n" + "\n".join(sorted(set(missing)))


@pytest.mark.parametrize("core", CORES)
def test_cores_are_pure(core):
    pkg = next(p for p in PACKAGES if p.name == _top(core))
    bad = []
    for m, path in pkg.modules().items():
        if not (m == core or m.startswith(core + ".")):
            continue
        for name, line in _imports(m, path):
            if _top(name) in CORE_FORBIDDEN_MODULES:
                bad.append(f"{m}:{line} imports {name}")
        bad += [f"{m}:{b}" for b in _impurities(path)]
    assert not bad, f"{core} must be pure (no I/O, wall clock or global RNG):\n" + "\n".join(bad)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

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
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


@pytest.mark.parametrize("pkg", PACKAGES, ids=lambda p: p.name)
def test_no_import_circles(pkg):
    mods = pkg.modules()
    graph = {m: set() for m in mods}
    for m, imps in _all_imports(pkg).items():
        for name, _ in imps:
            # a module depends on the module it names; package __init__s re-export, so an
            # import of `pkg.sub` counts as an edge to `pkg.sub` only (not to `pkg`)
            if name in mods and name != m and not m.startswith(name + "."):
                graph[m].add(name)
    assert not _cycles(graph), f"import circles in {pkg.name}: {_cycles(graph)}"


def test_the_purity_rule_catches_a_clock_and_global_rng(tmp_path):
    f = tmp_path / "core.py"
    f.write_text("import time\nimport numpy as np\n"
                 "def ok(clock=time.monotonic, seed=0):\n    return np.random.default_rng(seed).random(), clock()\n"
                 "def bad():\n    return time.time(), np.random.rand(), np.random.default_rng()\n")
    found = _impurities(f)
    assert sorted(found) == ["6: np.random.rand (global RNG)", "6: time.time", "6: unseeded default_rng()"], found


def test_the_rules_catch_a_violation(tmp_path):
    """The checks above can fail: a planner module importing the sim, and a two-module circle."""
    bad = tmp_path / "rg_planner"
    bad.mkdir()
    (bad / "__init__.py").write_text("")
    (bad / "a.py").write_text("def f():\n    from rg_sim.sim import HandSim\n    from . import b\n")
    (bad / "b.py").write_text("from rg_planner import a\n")
    pkg = Package("rg_planner", tmp_path, bad)
    imps = _all_imports(pkg)
    assert ("rg_sim.sim", 2) in imps["rg_planner.a"]
    assert [n for n, _ in imps["rg_planner.a"] if _top(n) not in ALLOWED_RG["rg_planner"] | {"rg_planner"}]
    graph = {m: {n for n, _ in i if n in imps and n != m} for m, i in imps.items()}
    assert _cycles(graph) == [["rg_planner.a", "rg_planner.b"]]
