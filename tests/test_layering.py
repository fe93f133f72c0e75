"""The workspace's import structure: no import cycles, and one-way layering
gate_sim -> gate_policy -> gate_td3 (README "Layout").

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


def test_graph_covers_the_workspace():
    assert {"gate_sim.env", "gate_policy.flight", "gate_td3.td3"} <= set(GRAPH)
    assert any(":nodes/" in n for n in GRAPH), "no nodes/ scripts found"
    assert "gate_sim.spec" in GRAPH["gate_sim.env"]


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
    assert ["gate_sim.c", "gate_td3.t"] in cycles
    assert ("gate_sim.c", "gate_td3.t") in back_edges(graph)
