"""No import cycles in robobs: the module-level imports of its modules form an acyclic graph.

An import inside a function runs when the function does, so only the statements a module runs
when it is imported count: its top level, and the bodies of top-level ``if``/``try``/``with``
statements and classes, but not an ``if TYPE_CHECKING:`` block (type hints only).
"""

import ast

from conftest import ROOT

PACKAGE = ROOT / "robobs"


def _module(path, root=ROOT) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _runs_at_import(body):
    """The statements of ``body`` Python runs on import, nested ones included."""
    for node in body:
        if isinstance(node, ast.If):
            test = node.test
            hints_only = (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
                isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")
            if not hints_only:
                yield from _runs_at_import(node.body)
            yield from _runs_at_import(node.orelse)
        elif isinstance(node, (ast.Try, ast.With, ast.ClassDef)):
            yield from _runs_at_import(node.body)
            for extra in (getattr(node, "handlers", []), getattr(node, "orelse", []),
                          getattr(node, "finalbody", [])):
                for item in extra:
                    yield from _runs_at_import(item.body if isinstance(item, ast.ExceptHandler)
                                               else [item])
        else:
            yield node


def _edges(path, modules: set[str], root=ROOT) -> set[str]:
    """The ``modules`` that the module at ``path`` (under ``root``) imports when it is
    imported."""
    name = _module(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in _runs_at_import(ast.parse(path.read_text()).body):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            out.add(target)
            out |= {f"{target}.{a.name}" for a in node.names}     # from . import reference
    found = set()
    for target in out:            # a module's parent packages are imported with it
        parts = target.split(".")
        found |= {".".join(parts[:k]) for k in range(1, len(parts) + 1)}
    return {m for m in found & modules if m != name}


def _graph() -> dict[str, set[str]]:
    paths = sorted(PACKAGE.rglob("*.py"))
    modules = {_module(p) for p in paths}
    return {_module(p): _edges(p, modules) for p in paths}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` (its modules in import order, the first repeated at the end), or
    None if there is none."""
    state: dict[str, int] = {}               # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return path[path.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_the_package_has_no_module_level_import_cycle():
    graph = _graph()
    assert "robobs.scenario" in graph and "robobs.schema" in graph["robobs.scenario"]
    cycle = _cycle(graph)
    assert cycle is None, f"module-level import cycle: {' -> '.join(cycle)}"


def test_the_cycle_finder_finds_a_cycle_and_skips_hints_and_functions(tmp_path):
    """On a made-up graph, and on source with each kind of import that does or does not run
    on import (the graph of the package is only as good as the edges it is given)."""
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b", "c"}, "b": {"c"}, "c": set(), "d": {"d"}}) == ["d", "d"]
    assert _cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None
    pkg = tmp_path / "robobs"
    (pkg / "sub").mkdir(parents=True)
    for name in ("__init__", "a", "b", "c", "d", "e", "sub/__init__", "sub/f"):
        (pkg / f"{name}.py").write_text("")
    (pkg / "a.py").write_text(
        "from typing import TYPE_CHECKING\nimport robobs.b\nif TYPE_CHECKING:\n"
        "    from .c import X\nelse:\n    from . import d\ntry:\n    from .sub.f import y\n"
        "except ImportError:\n    pass\ndef later():\n    from .e import z\n")
    (pkg / "sub" / "f.py").write_text("from ..c import X\n")
    modules = {_module(p, tmp_path) for p in pkg.rglob("*.py")}
    assert _edges(pkg / "a.py", modules, tmp_path) == {"robobs", "robobs.b", "robobs.d",
                                                       "robobs.sub", "robobs.sub.f"}
    assert _edges(pkg / "sub" / "f.py", modules, tmp_path) == {"robobs", "robobs.c"}



def test_the_cli_loads_rerun_only_when_it_records_or_reads():
    """``robobs.lazy``: the Rerun SDK (about half a second to import) is not loaded by the CLI
    module, the sweep or the runner, and is by what records; a user's own ``import
    rerun.blueprint`` meanwhile leaves it whole."""
    import subprocess
    import sys

    def probe(code: str) -> str:
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              check=True, cwd=ROOT).stdout.strip()

    assert probe("import sys, robobs.cli, robobs.sweep, robobs.runner; "
                 "print('rerun' in sys.modules)") == "False"
    assert probe("import sys, robobs.recording, robobs.blueprint as b, rerun.blueprint; "
                 "b.default_blueprint(('a', 'b')); print('rerun' in sys.modules)") == "True"


def test_numba_is_loaded_by_a_model_from_mujoco_only():
    """``robobs.lazy.kernels``: numba (about half a second to import) is not loaded by a run
    of the closed form of (38), and is by the first controller model from MuJoCo."""
    import subprocess
    import sys

    def probe(code: str) -> str:
        return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              check=True, cwd=ROOT).stdout.strip()

    run = ("import sys, robobs; robobs.run(robobs.load_scenario('scenarios/{}.yaml', "
           "{{'duration': 0.05}})); print('numba' in sys.modules)")
    assert probe(run.format("paper")) == "False"
    assert probe(run.format("planar_3link")) == "True"
