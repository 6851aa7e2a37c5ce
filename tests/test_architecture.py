"""The package's shape, checked: every module imports; the import graph among neuromap's modules
(read with ``ast``, function-level imports included) has no cycle; library code never imports the
command layer or the workflows; no private name is imported across packages; no module is over
400 lines unless its docstring's first lines say why (the words "400 lines" and the reason)."""
from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

import neuromap

ROOT = Path(neuromap.__file__).parent
MAX_LINES = 400
REASON_LINES = 15   # the reason must be in this many first lines of the module docstring

#: Modules over MAX_LINES without a stated reason, each owned by an open issue that is changing it
#: (to be split or given its reason there; the last test fails once an entry is back under the limit,
#: so the list only shrinks).
OVERSIZE_ALLOWED = {
    "neuromap.events.io": "issue 13 (events/io): registry, stream and validation in one __init__",
    "neuromap.frames.binning": "issue 13 (frames memory): bin_events + kernels + FrameStream",
    "neuromap.lava_net.runner": "issue 11 (Lava): supervised runs and deadlines",
    "neuromap.snn.lava_float": "issue 11 (Lava): backend + pooling + pipeline builders",
    "neuromap.events.synth.engine": "issue 10 (synthetic robots)",
    "neuromap.workflows.sweep": "the Dask sweep (eco): grid parsing, cells and the cluster in one module",
}

#: The top of the layering: only these may import neuromap.commands / neuromap.workflows.
TOP = ("neuromap.cli", "neuromap.__main__", "neuromap.commands", "neuromap.workflows")


def _modules() -> dict[str, Path]:
    out = {"neuromap": ROOT / "__init__.py"}
    for info in pkgutil.walk_packages([str(ROOT)], prefix="neuromap."):
        rel = info.name.split(".")[1:]
        p = ROOT.joinpath(*rel)
        out[info.name] = p / "__init__.py" if info.ispkg else p.with_suffix(".py")
    return out


MODULES = _modules()


def _is_pkg(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _imports(name: str) -> list[tuple[str, str | None, int]]:
    """(module imported, name imported from it or None, line) for every import in ``name``'s file,
    at any depth (function-level imports included); relative imports resolved."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    pkg = name if _is_pkg(name) else name.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                parts = parts[:len(parts) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                if sub in MODULES:                 # "from pkg import module"
                    out.append((sub, None, node.lineno))
                else:
                    out.append((base, a.name, node.lineno))
    return [(m, n, ln) for m, n, ln in out if m == "neuromap" or m.startswith("neuromap.")]


def _target(mod: str) -> str | None:
    """The neuromap module that ``import mod`` runs (the longest known prefix)."""
    while mod and mod not in MODULES:
        mod = mod.rpartition(".")[0]
    return mod or None


GRAPH = {name: sorted({t for m, _, _ in _imports(name) if (t := _target(m)) and t != name}) for name in MODULES}


@pytest.mark.parametrize("name", sorted(set(MODULES) - {"neuromap.__main__"}))  # __main__ runs the CLI
def test_every_module_imports(name):
    # Lava sets the 'fork' start method at import and raises if an earlier test already fixed the
    # context; neuromap imports Lava through import_lava, which allows it (as the CLI does).
    from neuromap.lava_net.runner import import_lava

    import_lava(preload=False)
    importlib.import_module(name)


def _cycles(graph: dict[str, list[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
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
    return out


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": ["b"], "b": ["c"], "c": ["a"], "d": ["a"]}) == [["a", "b", "c"]]
    assert _cycles({"a": ["b"], "b": []}) == []


def test_no_import_cycles():
    assert _cycles(GRAPH) == []


def _is_top(name: str) -> bool:
    return any(name == t or name.startswith(t + ".") for t in TOP)


def test_library_never_imports_commands_or_workflows():
    bad = [f"{name} imports {t}" for name, targets in GRAPH.items() if not _is_top(name)
           for t in targets if _is_top(t)]
    assert bad == []


def _package(name: str) -> str:
    """The stage package a module belongs to (``neuromap.events`` for ``neuromap.events.io.npz``);
    ``neuromap`` itself for the top-level modules."""
    parts = name.split(".")
    return ".".join(parts[:2]) if len(parts) > 2 or (len(parts) == 2 and _is_pkg(name)) else "neuromap"


def test_no_private_names_across_packages():
    bad = []
    for name in MODULES:
        for mod, imported, line in _imports(name):
            t = _target(mod)
            if imported and imported.startswith("_") and not imported.startswith("__") and t \
                    and _package(t) != _package(name):
                bad.append(f"{name}:{line} imports {imported} from {mod}")
    assert bad == []


def _docstring_head(path: Path) -> str:
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""
    return "\n".join(doc.splitlines()[:REASON_LINES])


def test_long_modules_say_why():
    over = {name: n for name, p in MODULES.items()
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    unexplained = sorted(f"{name} ({n} lines)" for name, n in over.items()
                         if "400 lines" not in _docstring_head(MODULES[name]) and name not in OVERSIZE_ALLOWED)
    assert unexplained == []
    # the allow-list holds only modules that really are over the limit (so it empties itself)
    assert sorted(set(OVERSIZE_ALLOWED) - set(over)) == []


def test_nothing_cites_a_file_outside_the_repository():
    repo = ROOT.parent
    files = [repo / "README.md", *(repo / "docs").glob("*.md"), *(repo / "energy").glob("*.toml"),
             *(repo / "models").glob("*.toml"), *ROOT.rglob("*.py")]
    bad = [f"{p.relative_to(repo)}: {needle}" for p in files for needle in ("DESIGN.md", "../shared", "/work/")
           if needle in p.read_text(encoding="utf-8")]
    assert (repo / "docs" / "design.md").is_file() and (repo / "docs" / "architecture.md").is_file()
    assert bad == []
