"""The package's import graph: every module-level and function-level import between its
modules, resolved to module names, has no cycle; every subcommand's module imports."""
import ast
import importlib
from pathlib import Path

import checkerpose_weights
from checkerpose_weights import __main__ as cli

ROOT = Path(checkerpose_weights.__file__).resolve().parent
PKG = "checkerpose_weights"


def _modules():
    out = {}
    for p in sorted(ROOT.rglob("*.py")):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join([PKG] + parts)] = (p, is_pkg)
    return out


def import_graph():
    """{module: {imported package modules}}, imports inside functions included. `from P import n`
    counts as importing P.n where that is a module, else P."""
    mods = _modules()
    graph = {}
    for name, (path, is_pkg) in mods.items():
        here = name if is_pkg else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                deps.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here.split(".")
                    base = base[:len(base) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module
                for a in node.names:
                    sub = "%s.%s" % (target, a.name)
                    deps.add(sub if sub in mods else target)
        graph[name] = {d for d in deps if d in mods and d != name}
    return graph


def cycles(graph):
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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
    return out


def test_no_import_cycles():
    g = import_graph()
    assert len(g) > 20 and "checkerpose_weights.convert.converter" in g
    assert "checkerpose_weights.format.writer" in g["checkerpose_weights.convert.converter"]  # a function-level one
    assert cycles(g) == []
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == [["a", "b", "c"]]


def test_the_format_subpackage_imports_no_other_concern():
    for name, deps in import_graph().items():
        if name.startswith(PKG + ".format"):
            assert not [d for d in deps if d.split(".")[1:2] in (["convert"], ["reference"], ["data"])], name


def test_every_subcommand_module_imports():
    for name, (module, add, run, _help) in cli._SUBCOMMANDS.items():
        if module is None:
            continue
        m = importlib.import_module("%s.%s" % (PKG, module))
        assert callable(getattr(m, add)) and callable(getattr(m, run)), name
