"""The workspace's import structure: no import cycles, one-way layering
gate_sim -> gate_policy -> gate_td3 (README "Layout"), and inside gate_sim the sub-packages
core <- envs <- ros <- tools (docs/layout.md); nothing imports a deprecated shim.

Walks the sources statically (every ``import`` statement, function-level ones included) in
``src/*/src``, the ``nodes/`` and ``scripts/`` entry points and ``benchmarks/``.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Layer of each workspace package; a module may import only its own layer or lower ones.
LAYERS = {"gate_sim": 0, "gate_policy": 1, "gate_td3": 2}
#: Top-level names that are workspace code (anything else is a third-party import).
WORKSPACE = tuple(LAYERS) + ("benchmarks",)


def is_python_script(path):
    with open(path, "rb") as f:
        first = f.readline()
    return first.startswith(b"#!") and b"python" in first


def module_files(root=ROOT):
    """``{module name: path}``: package modules by dotted name, scripts as ``pkg:nodes/name``."""
    out = {}
    for pkg_src in sorted((root / "src").glob("*/src")):
        for f in sorted(pkg_src.rglob("*.py")):
            rel = f.relative_to(pkg_src).with_suffix("")
            parts = list(rel.parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    for pattern in ("*/nodes/*", "*/scripts/*"):
        for f in sorted((root / "src").glob(pattern)):
            if f.is_file() and is_python_script(f):
                out["%s:%s/%s" % (f.parts[-3], f.parts[-2], f.name)] = f
    bench = root / "benchmarks"
    for f in sorted(bench.rglob("*.py")) if bench.is_dir() else ():
        parts = list(f.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def imports_of(name, path, known):
    """Workspace modules imported anywhere in the file (resolved to the deepest known module)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if ":" not in name else []
    found = set()

    def resolve(dotted):
        parts = dotted.split(".")
        while parts:
            cand = ".".join(parts)
            if cand in known:
                return cand
            parts.pop()
        return None

    for node in ast.walk(tree):
        targets = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here if is_pkg else here[:-1]
                base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [mod + "." + a.name for a in node.names] + [mod]
        for t in targets:
            if t.split(".")[0] in WORKSPACE:
                r = resolve(t)
                if r is not None and r != name:
                    found.add(r)
    return found


def import_graph(root=ROOT):
    files = module_files(root)
    known = set(files)
    return {name: imports_of(name, path, known) for name, path in files.items()}


def find_cycles(graph):
    """Strongly connected components with more than one module (Tarjan), sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def package_of(name):
    return name.split(":")[0].split(".")[0]


def back_edges(graph):
    """``(importer, imported)`` pairs that go against the layering, or from library code into
    ``benchmarks``."""
    bad = []
    for src, targets in graph.items():
        p = package_of(src)
        for dst in targets:
            q = package_of(dst)
            if q == "benchmarks" and p != "benchmarks":
                bad.append((src, dst))
            elif p in LAYERS and q in LAYERS and LAYERS[q] > LAYERS[p]:
                bad.append((src, dst))
    return sorted(bad)


GRAPH = import_graph()


#: gate_sim's sub-packages (issue 18) and the ones each may import: core <- envs <- ros, and
#: tools (a leaf) on top; the top-level modules (gate_sim/__init__, the deprecated shims) are free.
SUBPACKAGES = {"core": set(), "envs": {"core"}, "ros": {"core", "envs"},
               "tools": {"core", "envs", "ros"}}


def subpackage_of(name):
    parts = name.split(":")[0].split(".")
    ok = parts[0] == "gate_sim" and len(parts) > 1 and parts[1] in SUBPACKAGES
    return parts[1] if ok else None


def subpackage_back_edges(graph):
    """``(importer, imported)`` pairs in gate_sim against core <- envs <- ros <- tools."""
    bad = []
    for src, targets in graph.items():
        p = subpackage_of(src)
        if p not in SUBPACKAGES:
            continue
        for dst in targets:
            q = subpackage_of(dst)  # None: not gate_sim, gate_sim itself or a shim (see below)
            if q is not None and q != p and q not in SUBPACKAGES[p]:
                bad.append((src, dst))
    return sorted(bad)


def shim_modules(root=ROOT):
    """The deprecated old module paths: modules whose body calls ``moved(__name__, ...)``."""
    out = set()
    for name, path in module_files(root).items():
        if ":" in name:
            continue
        tree = ast.parse(path.read_text())
        if any(isinstance(n, ast.Expr) and isinstance(n.value, ast.Call)
               and getattr(n.value.func, "id", None) == "moved" for n in tree.body):
            out.add(name)
    return out


def test_graph_covers_the_workspace():
    assert {"gate_sim.envs.env", "gate_policy.flight", "gate_td3.td3"} <= set(GRAPH)
    assert any(":nodes/" in n for n in GRAPH), "no nodes/ scripts found"
    assert "gate_sim.core.spec" in GRAPH["gate_sim.envs.env"]


def test_gate_sim_subpackages_core_envs_ros_tools():
    """core imports nothing from envs / ros / tools, envs nothing from ros / tools, ros nothing
    from tools, and every gate_sim module but the package's __init__ and the shims is in one."""
    bad = subpackage_back_edges(GRAPH)
    assert not bad, ("imports against core <- envs <- ros <- tools:\n"
                     + "\n".join("%s imports %s" % e for e in bad))
    loose = {n for n in GRAPH if package_of(n) == "gate_sim" and ":" not in n
             and subpackage_of(n) is None} - shim_modules() - {"gate_sim", "gate_sim._moved"}
    assert not loose, "gate_sim modules outside core/envs/ros/tools: %s" % sorted(loose)


def test_no_workspace_module_imports_a_shim():
    shims = shim_modules()
    assert len(shims) >= 28, sorted(shims)
    users = sorted((s, d) for s, ds in GRAPH.items() for d in ds if d in shims and s not in shims)
    assert not users, "imports of deprecated module paths:\n" + "\n".join(
        "%s imports %s" % e for e in users)


def test_no_two_modules_share_a_name():
    """Module file names are unique across the workspace's packages (shims and __init__ aside)."""
    shims = shim_modules()
    seen = {}
    for name, path in module_files().items():
        if ":" in name or name in shims or path.name in ("__init__.py", "setup.py"):
            continue
        if package_of(name) == "benchmarks":
            continue
        seen.setdefault(path.name, []).append(name)
    assert not {k: v for k, v in seen.items() if len(v) > 1}


def test_no_import_cycles():
    cycles = find_cycles(GRAPH)
    assert not cycles, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in cycles)


def test_layering_gate_sim_policy_td3():
    bad = back_edges(GRAPH)
    assert not bad, ("imports against the layering gate_sim -> gate_policy -> gate_td3 (or into "
                     "benchmarks):\n" + "\n".join("%s imports %s" % e for e in bad))


@pytest.mark.parametrize("pkg", sorted(LAYERS))
def test_package_xml_declares_workspace_dependencies(pkg):
    """A package that imports another workspace package declares it in its package.xml."""
    xml = (ROOT / "src" / pkg / "package.xml").read_text()
    used = {package_of(d) for s, ds in GRAPH.items() if package_of(s) == pkg for d in ds}
    for dep in sorted(used & set(LAYERS) - {pkg}):
        assert "<depend>%s</depend>" % dep in xml or "<exec_depend>%s</exec_depend>" % dep in xml, (
            "%s imports %s but its package.xml does not declare it" % (pkg, dep))


def test_checker_finds_a_cycle_and_a_back_edge(tmp_path):
    """The checks above can fail: a fake workspace with a cycle and a back-edge."""
    src = tmp_path / "src"
    for pkg, files in {
        "gate_sim": {"a.py": "from . import b\n", "b.py": "def f():\n    from .a import x\n",
                     "c.py": "def g():\n    import gate_td3.t\n"},
        "gate_td3": {"t.py": "from gate_sim import c\n"},
    }.items():
        d = src / pkg / "src" / pkg
        d.mkdir(parents=True)
        (d / "__init__.py").write_text("")
        for name, text in files.items():
            (d / name).write_text(text)
    graph = import_graph(tmp_path)
    cycles = find_cycles(graph)
    assert ["gate_sim.a", "gate_sim.b"] in cycles
    assert not subpackage_back_edges(graph)
    assert ["gate_sim.c", "gate_td3.t"] in cycles
    assert ("gate_sim.c", "gate_td3.t") in back_edges(graph)


def test_subpackage_check_finds_a_back_edge(tmp_path):
    """The sub-package check can fail: core importing envs (relative and absolute), envs
    importing ros, ros importing tools."""
    d = tmp_path / "src" / "gate_sim" / "src" / "gate_sim"
    files = {"__init__.py": "", "core/__init__.py": "", "envs/__init__.py": "",
             "ros/__init__.py": "", "tools/__init__.py": "",
             "core/spec.py": "def f():\n    from ..envs import env\n",
             "core/frames.py": "from gate_sim.envs.env import E\nfrom . import spec\n",
             "envs/env.py": "from ..core import spec\nfrom ..ros import node\n",
             "ros/node.py": "from ..envs.env import E\nfrom gate_sim.tools import fit\n",
             "tools/fit.py": "from ..ros import node\nfrom ..core.spec import f\n"}
    for name, text in files.items():
        (d / name).parent.mkdir(parents=True, exist_ok=True)
        (d / name).write_text(text)
    bad = subpackage_back_edges(import_graph(tmp_path))
    assert {(subpackage_of(a), subpackage_of(b)) for a, b in bad} == {
        ("core", "envs"), ("envs", "ros"), ("ros", "tools")}
    assert {a for a, _ in bad} == {"gate_sim.core.spec", "gate_sim.core.frames",
                                   "gate_sim.envs.env", "gate_sim.ros.node"}
