"""The layout of olap/ (docs/architecture.md): the layers, read from the doc's table, checked
against every import of the package's source (at module level and inside functions, relative
and absolute); no import cycle; no private name imported across modules; no module above
MAX_MODULE_LINES nor function above MAX_FUNCTION_LINES; no package binding a submodule's name
to something else (a module-class trick). All from the source (``ast``), nothing imported,
except the last test, which imports olap in a fresh interpreter.

Each check can fail: ``test_the_checks_catch_what_they_guard_against`` plants an upward
import, a cycle, a private import, a long function and a shadowed submodule in a copy of the
tree, once each, and sees each check fail on it."""
from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"
MAX_MODULE_LINES = 900
MAX_FUNCTION_LINES = 120

# ---------------------------------------------------------------------------- exceptions
# Each exception names what it allows and why; one that is no longer needed fails the test
# (``test_no_exception_is_stale``), so that the list only shrinks.

ALLOWED_CYCLES = {}  # frozenset of modules: why (none)
ALLOWED_UPWARD = {}  # (importer, imported): why (none)
ALLOWED_PRIVATE = {}  # (importer, imported module, name): why (none)
ALLOWED_LONG = {}  # "module:function": why (none: every function fits)


# ---------------------------------------------------------------------------- the source
@dataclass(frozen=True)
class Import:
    """One import of a module: the module it names (resolved, absolute), the name it takes
    from it (``from X import name``; None for ``import X``), the line, whether at module
    level."""

    target: str
    name: str | None
    line: int
    top: bool


def modules(root: Path) -> dict:
    """{dotted module name: its file} of the package ``root / "olap"``."""
    out = {}
    for f in sorted((root / "olap").rglob("*.py")):
        parts = list(f.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _top_level_lines(tree) -> set:
    """The line numbers of the module-level statements (an import among them is top level)."""
    return {n.lineno for n in tree.body}


def imports_of(name: str, path: Path, mods: dict) -> list:
    """The imports of module ``name`` (file ``path``) of olap's modules ``mods``, every one
    (also inside functions and under ``if``/``try``), each resolved to the module it names:
    ``from .a import b`` is module ``...a.b`` when that is a module, else ``...a`` with name
    b."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    top = _top_level_lines(tree)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "olap":
                    out.append(Import(alias.name, None, node.lineno, node.lineno in top))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                where = ".".join(base + ([node.module] if node.module else []))
            else:
                where = node.module or ""
            if where.split(".")[0] != "olap":
                continue
            for alias in node.names:
                sub = f"{where}.{alias.name}"
                if sub in mods:
                    out.append(Import(sub, None, node.lineno, node.lineno in top))
                else:
                    out.append(Import(where, alias.name, node.lineno, node.lineno in top))
    return out


def graph(root: Path):
    """(modules, {module: [Import]}, {(a, b)}: the edges between olap's modules)."""
    mods = modules(root)
    imps = {name: imports_of(name, path, mods) for name, path in mods.items()}
    edges = set()
    for a, items in imps.items():
        for imp in items:
            b = imp.target
            while b not in mods and "." in b:  # a name of a module, e.g. olap.track.Track
                b = b.rpartition(".")[0]
            if b in mods and b != a:
                edges.add((a, b))
    return mods, imps, edges


def layer_table(doc: Path = DOC) -> dict:
    """{module prefix: (layer number, layer name)} from the table of docs/architecture.md (the
    rows ``| n | name | `olap.x`, `olap.y` | what |``)."""
    table = {}
    for line in doc.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\|\s*(\d+)\s*\|\s*([^|]+?)\s*\|\s*([^|]+?)\s*\|", line)
        if m:
            for mod in re.findall(r"`(olap(?:\.[\w.]+)?)`", m.group(3)):
                table[mod] = (int(m.group(1)), m.group(2))
    return table


def layer_of(module: str, table: dict):
    """(layer, name) of ``module``: its longest prefix in ``table`` (None: in no layer); the
    package ``olap`` itself (its ``__init__``) is no prefix of its modules."""
    best = None
    for prefix in table:
        if module == prefix or (module.startswith(prefix + ".") and "." in prefix):
            if best is None or len(prefix) > len(best):
                best = prefix
    return None if best is None else table[best]


def cycles(nodes, edges) -> list:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    succ = defaultdict(list)
    for a, b in edges:
        succ[a].append(b)
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(succ[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))
    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


# ---------------------------------------------------------------------------- the checks
def upward_imports(root: Path, table: dict) -> list:
    """(importer, its layer, imported, its layer, line) of every import of a higher layer."""
    mods, imps, _ = graph(root)
    out = []
    for a, items in imps.items():
        la = layer_of(a, table)
        for imp in items:
            b = imp.target
            while b not in mods and "." in b:
                b = b.rpartition(".")[0]
            lb = layer_of(b, table)
            if b != a and la is not None and lb is not None and lb[0] > la[0]:
                out.append((a, la, b, lb, imp.line))
    return out


def unlayered(root: Path, table: dict) -> list:
    """The modules of olap/ in no layer of the table."""
    return [m for m in modules(root) if layer_of(m, table) is None]


def private_imports(root: Path) -> list:
    """(importer, module, name, line) of every private name (``_x``, not a dunder) imported
    from another module of olap: ``from olap.m import _x``, or a private module itself."""
    mods, imps, _ = graph(root)
    out = []
    for a, items in imps.items():
        for imp in items:
            name = imp.name if imp.name is not None else imp.target.rpartition(".")[2]
            if name.startswith("_") and not name.startswith("__") and imp.target != a:
                out.append((a, imp.target if imp.name is not None
                            else imp.target.rpartition(".")[0], name, imp.line))
    return out


def long_modules(root: Path) -> list:
    """(module, lines) of the modules above MAX_MODULE_LINES."""
    out = []
    for name, path in modules(root).items():
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > MAX_MODULE_LINES:
            out.append((name, n))
    return out


def long_functions(root: Path) -> list:
    """("module:function", lines) of the functions and methods above MAX_FUNCTION_LINES
    (their whole text, docstring included)."""
    out = []
    for name, path in modules(root).items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([node.lineno] + [d.lineno for d in node.decorator_list])
                n = node.end_lineno - start + 1
                if n > MAX_FUNCTION_LINES:
                    out.append((f"{name}:{node.name}", n))
    return out


def shadowed_submodules(root: Path) -> list:
    """(package, name, line) where a package's ``__init__`` binds the name of one of its own
    submodules to something else (``from .stint import stint`` in a package with a module
    ``stint``: after ``import pkg.stint`` the name is the function or the module depending on
    the order of imports), or where a module swaps its own class (``sys.modules[...]
    .__class__ = ...``: a module that is also callable)."""
    mods = modules(root)
    out = []
    for name, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Assign):
                for target in node.targets:
                    if isinstance(target, ast.Attribute) and target.attr == "__class__":
                        out.append((name, "__class__", node.lineno))
        if path.name != "__init__.py":
            continue
        subs = {m.rpartition(".")[2] for m in mods if m.rpartition(".")[0] == name}
        for node in tree.body:
            bound = []
            if isinstance(node, ast.ImportFrom):
                bound = [(a.asname or a.name, a.name, node.module) for a in node.names]
                bound = [b for b, orig, module in bound
                         if not (node.level == 1 and module is None and orig == b)]
            elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
                bound = [node.name]
            elif isinstance(node, ast.Assign):
                bound = [t.id for t in node.targets if isinstance(t, ast.Name)]
            for b in bound:
                if b in subs:
                    out.append((name, b, node.lineno))
    return out


# ---------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def table():
    t = layer_table()
    assert t, f"{DOC}: no layer table found"
    return t


def test_every_module_has_a_layer(table):
    missing = unlayered(ROOT, table)
    assert not missing, (f"modules in no layer of {DOC.name}'s table: {', '.join(missing)}; "
                         f"add them to a layer")


def test_imports_go_downward(table):
    bad = [f"{a} (layer {la[0]} {la[1]}) imports {b} (layer {lb[0]} {lb[1]}) at line {n}"
           for a, la, b, lb, n in upward_imports(ROOT, table) if (a, b) not in ALLOWED_UPWARD]
    assert not bad, "upward imports:\n" + "\n".join(bad)


def test_no_import_cycle():
    mods, _, edges = graph(ROOT)
    bad = [sorted(c) for c in cycles(mods, edges) if c not in ALLOWED_CYCLES]
    assert not bad, "import cycles:\n" + "\n".join(" <-> ".join(c) for c in bad)


def test_no_private_name_is_imported_across_modules():
    bad = [f"{a} imports {name} from {b} (line {n})" for a, b, name, n in private_imports(ROOT)
           if (a, b, name) not in ALLOWED_PRIVATE]
    assert not bad, ("private names imported across modules (make them public, with a "
                     "docstring, or move them where they are used):\n" + "\n".join(bad))


def test_modules_and_functions_are_short():
    assert not long_modules(ROOT), f"modules above {MAX_MODULE_LINES} lines: {long_modules(ROOT)}"
    bad = [(f, n) for f, n in long_functions(ROOT) if f not in ALLOWED_LONG]
    assert not bad, f"functions above {MAX_FUNCTION_LINES} lines: {bad}"


def test_no_package_shadows_its_submodules():
    bad = shadowed_submodules(ROOT)
    assert not bad, ("a package binding a submodule's name to something else, or a module "
                     f"swapping its class (module-class tricks): {bad}")


def test_no_exception_is_stale(table):
    """The allow-lists only shrink: an exception the code no longer needs is an error."""
    mods, _, edges = graph(ROOT)
    found = set(cycles(mods, edges))
    stale = [f"cycle {sorted(c)}" for c in ALLOWED_CYCLES if c not in found]
    up = {(a, b) for a, _, b, _, _ in upward_imports(ROOT, table)}
    stale += [f"upward {e}" for e in ALLOWED_UPWARD if e not in up]
    priv = {(a, b, name) for a, b, name, _ in private_imports(ROOT)}
    stale += [f"private {e}" for e in ALLOWED_PRIVATE if e not in priv]
    longs = {f for f, _ in long_functions(ROOT)}
    stale += [f"long {f}" for f in ALLOWED_LONG if f not in longs]
    assert not stale, ("exceptions no longer needed (delete them from "
                       "tests/test_architecture.py):\n" + "\n".join(stale))


def test_the_doc_table_is_the_one_read():
    """The table parsed is the doc's: each layer once, numbered from 0 up, the package's
    layers in order (a row lost to a formatting slip would leave modules in no layer)."""
    t = layer_table()
    layers = sorted({v for v in t.values()})
    assert [n for n, _ in layers] == list(range(len(layers)))
    assert t["olap.errors"][0] == 0 and t["olap.cli"][0] == max(n for n, _ in layers)
    assert layer_of("olap.planning.stint.planner", t)[1] == "analyses"
    assert layer_of("olap", t)[1] == "base" and layer_of("olapx", t) is None


def _planted(tmp_path, rel, text, mode="append"):
    """A copy of olap/ (and the doc) with ``text`` added to (or replacing) the file ``rel``."""
    root = tmp_path / "tree"
    shutil.copytree(ROOT / "olap", root / "olap",
                    ignore=shutil.ignore_patterns("__pycache__", "_bundled"))
    (root / "docs").mkdir()
    shutil.copy(DOC, root / "docs" / DOC.name)
    f = root / rel
    f.parent.mkdir(parents=True, exist_ok=True)
    old = f.read_text(encoding="utf-8") if f.exists() and mode == "append" else ""
    f.write_text(old + text, encoding="utf-8")
    return root


def test_the_checks_catch_what_they_guard_against(tmp_path):
    """Each bug planted once in a copy of the tree, and the check that guards against it
    finds it (and only then: the unplanted tree passes them, by the tests above)."""
    table = layer_table()
    # an upward import, inside a function: the track (layer 1) asking for the OCP (layer 4)
    root = _planted(tmp_path / "up", "olap/track/shape.py",
                    "\n\ndef _planted():\n    from ..ocp import LapOCP\n    return LapOCP\n")
    assert any(a == "olap.track.shape" and b == "olap.ocp"
               for a, _, b, _, _ in upward_imports(root, table))
    # a cycle between two analyses of one layer, closed inside a function
    root = _planted(tmp_path / "cycle", "olap/sweeps.py",
                    "\n\ndef _planted():\n    from .calibration import fit\n    return fit\n")
    root2 = root / "olap" / "calibration" / "fitting.py"
    root2.write_text(root2.read_text() + "\n\ndef _planted():\n    from .. import sweeps\n"
                     "    return sweeps\n")
    mods, _, edges = graph(root)
    assert any({"olap.sweeps", "olap.calibration.fitting"} <= c for c in cycles(mods, edges))
    # a private name across modules
    root = _planted(tmp_path / "private", "olap/report.py",
                    "\n\nfrom .plots.laps import _same  # noqa\n")
    assert ("olap.report", "olap.plots.laps", "_same") in \
        {(a, b, n) for a, b, n, _ in private_imports(root)}
    # a function above the limit, and a module above its own
    body = "".join(f"    x{k} = {k}\n" for k in range(MAX_FUNCTION_LINES))
    root = _planted(tmp_path / "long", "olap/mesh.py", f"\n\ndef _planted():\n{body}")
    assert any(f == "olap.mesh:_planted" for f, _ in long_functions(root))
    assert not any(m == "olap.mesh" for m, _ in long_modules(root))
    root = _planted(tmp_path / "longer", "olap/mesh.py",
                    "".join(f"\nX{k} = {k}" for k in range(MAX_MODULE_LINES)))
    assert any(m == "olap.mesh" for m, _ in long_modules(root))
    # a package binding a submodule's name: olap.planning.stint's function as its own name
    root = _planted(tmp_path / "shadow", "olap/planning/__init__.py",
                    "\nfrom .stint import stint  # noqa\n")
    assert ("olap.planning", "stint") in {(p, n) for p, n, _ in shadowed_submodules(root)}
    root = _planted(tmp_path / "class", "olap/sweeps.py",
                    "\nimport sys as _sys\n_sys.modules[__name__].__class__ = type(_sys)\n")
    assert ("olap.sweeps", "__class__") in {(m, n) for m, n, _ in shadowed_submodules(root)}
    # a module in no layer
    root = _planted(tmp_path / "new", "olap/newthing.py", '"""A module the table lacks."""\n',
                    mode="replace")
    assert unlayered(root, table) == ["olap.newthing"]


def test_import_olap_is_light():
    """``import olap`` loads the package's face and its errors only (everything else on first
    use), so no module of olap is imported through another while it is half imported."""
    code = ("import sys, olap; print(sorted(m for m in sys.modules if m.split('.')[0] == "
            "'olap')); [getattr(olap, n) for n in olap.__all__]")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout
    assert out.splitlines()[0] == "['olap', 'olap.errors']"
