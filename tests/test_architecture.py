"""The package's layout is the pipeline: imports run down the stages, never up or sideways
into a later stage, and the benchmark core never imports the baselines or (for scoring and
file I/O) torch. Read from the source with ``ast``, so nothing is imported to check it."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "grasp_bench"

#: The stages in pipeline order; a module may import its own stage and the ones before it.
#: The foundations (modules at the package root) come first, then the stages, the declared
#: public API (``grasp_bench/api.py``, which imports from every stage) and the command line.
STAGES = ("", "objects", "simulation", "pictures", "sensing", "labelling", "data", "publishing",
          "scoring", "loop", "api", "cli")

#: Root modules that are a stage of their own rather than a foundation.
ROOT_STAGES = ("api",)

#: Modules that must never import torch (the scorer, the schema and file I/O).
NO_TORCH = ("grasp_bench.scoring", "grasp_bench.data.schema", "grasp_bench.data.h5io")


def _stage(module: str) -> str:
    """The stage of a dotted module name inside grasp_bench ("" for the foundations)."""
    parts = module.split(".")
    if parts[:1] != ["grasp_bench"]:
        raise ValueError(module)
    if len(parts) == 1:
        return ""
    if parts[1] == "cli":
        return "cli"
    if parts[1] in ROOT_STAGES:
        return parts[1]
    if (PACKAGE / parts[1]).is_dir():
        return parts[1]
    return ""


def _modules() -> list[tuple[str, Path]]:
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((".".join(parts), path))
    return out


def _imports(module: str, path: Path) -> list[tuple[str, int]]:
    """Every module ``module`` imports (absolute dotted names), with the line number."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            found.append((name, node.lineno))
            # "from grasp_bench import world" imports the subpackage itself.
            found += [(f"{name}.{a.name}", node.lineno) for a in node.names
                      if (PACKAGE.parent / name.replace(".", "/") / a.name).is_dir()
                      or (PACKAGE.parent / name.replace(".", "/") / f"{a.name}.py").is_file()]
    return found


MODULES = _modules()


def test_every_module_is_in_a_known_stage():
    for module, _ in MODULES:
        assert _stage(module) in STAGES, module
    # Every subpackage is a stage of the list (a new one must be placed in the order).
    subpackages = {p.name for p in PACKAGE.iterdir()
                   if p.is_dir() and (p / "__init__.py").is_file()}
    assert subpackages <= set(STAGES), subpackages - set(STAGES)


@pytest.mark.parametrize("module,path", MODULES, ids=[m for m, _ in MODULES])
def test_imports_run_down_the_stages(module, path):
    mine = STAGES.index(_stage(module))
    upward = []
    for name, line in _imports(module, path):
        if name == "grasp_bench" or not name.startswith("grasp_bench."):
            continue
        theirs = STAGES.index(_stage(name))
        if theirs > mine:
            upward.append(f"{path.name}:{line} imports {name} ({_stage(name)} after "
                          f"{_stage(module) or 'the foundations'})")
    assert not upward, "\n".join(upward)


@pytest.mark.parametrize("module,path", MODULES, ids=[m for m, _ in MODULES])
def test_the_core_never_imports_the_baselines(module, path):
    names = [n for n, _ in _imports(module, path)]
    assert not [n for n in names if n == "baselines" or n.startswith("baselines.")]
    if module.startswith(NO_TORCH):
        assert not [n for n in names if n == "torch" or n.startswith("torch.")], module


ISSUE = re.compile(r"\bissues?\s*#?\s*\d+|\bnote of (the )?issue"
                   r"|(?<![&\w])#\d{1,4}\b(?![0-9a-fA-F])", re.IGNORECASE)


def _comments_and_docstrings(path: Path) -> list[tuple[int, str]]:
    """(line, text) of every comment and docstring of a Python file."""
    source = path.read_text()
    out = [(t.start[0], t.string) for t in tokenize.generate_tokens(io.StringIO(source).readline)
           if t.type == tokenize.COMMENT]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            doc = ast.get_docstring(node, clean=False)
            if doc:
                out.append((getattr(node, "lineno", 1), doc))
    return out


def test_no_comment_or_docstring_names_an_issue():
    roots = [PACKAGE, PACKAGE.parent / "baselines", PACKAGE.parent / "benchmarks",
             PACKAGE.parent / "tests"]
    hits = [f"{path.name}:{line}: {m.group(0)}"
            for root in roots for path in root.rglob("*.py")
            for line, text in _comments_and_docstrings(path)
            for m in ISSUE.finditer(text)]
    assert not hits, "\n".join(hits)
    # The pattern itself catches what it is for.
    assert ISSUE.search("Measured: the note of issue 4.")
    assert ISSUE.search("see issue #12") and not ISSUE.search("colour #111111")


def test_the_checker_sees_an_upward_import(tmp_path):
    # A stage module importing a later stage is caught (the check can fail).
    fake = tmp_path / "capture.py"
    fake.write_text("from grasp_bench.scoring.evaluate import Evaluator\n")
    names = [n for n, _ in _imports("grasp_bench.sensing.capture", fake)]
    assert "grasp_bench.scoring.evaluate" in names
    assert STAGES.index(_stage("grasp_bench.scoring.evaluate")) > STAGES.index("sensing")




def test_the_architecture_page_lists_every_module():
    """docs/ARCHITECTURE.md's stage table names every module of the package, and nothing
    that is not there. A root module that is a stage of its own has a row of its own, its
    first cell starting with its name: ``| `api` | `api` | the declared public API |``."""
    page = (PACKAGE.parent / "docs" / "ARCHITECTURE.md").read_text()
    section = page[page.index("## The stages"):]
    section = section[:section.index("\n## ", 4)]
    listed: dict[str, set[str]] = {}
    for row in re.findall(r"^\| (.+?) \| (.+?) \|", section, re.M):
        folder = re.search(r"`([a-z_]+)/`", row[0])
        alone = re.match(r"`([a-z_]+)`", row[0])  # a stage that is one root module (``api``)
        stage = ("" if row[0].startswith("foundations") else folder.group(1) if folder
                 else alone.group(1) if alone and alone.group(1) in ROOT_STAGES else None)
        if stage is not None:
            listed[stage] = set(re.findall(r"`([a-z_0-9]+)/?`", row[1]))
    actual: dict[str, set[str]] = {}
    for module, path in MODULES:
        parts = module.split(".")[1:]
        if not parts or parts[-1] in ("__main__",) or path.name == "__init__.py":
            continue
        actual.setdefault(_stage(module), set()).add(parts[-1])
    actual[""].add("presets")
    assert listed == actual, {k: (listed.get(k, set()) ^ actual.get(k, set()))
                              for k in set(listed) | set(actual)
                              if listed.get(k) != actual.get(k)}


# ------------------------------------------------------------------ inside a stage: no cycles

def _edges(module: str, path: Path) -> set[str]:
    """The modules ``module`` depends on: every import, at module level, inside functions and
    under TYPE_CHECKING. ``from pkg import sub`` depends on the submodule only, so a module
    naming a sibling through its package is no edge to the package's ``__init__``."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            name = _absolute(package, node)
            for a in node.names:
                sub = f"{name}.{a.name}"
                out.add(sub if _is_module(sub) else name)
    return out - {module}


def _absolute(package: str, node: ast.ImportFrom) -> str:
    """The absolute dotted module of a ``from ... import`` inside ``package``."""
    if not node.level:
        return node.module or ""
    base = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join(base + ([node.module] if node.module else []))


def _is_module(name: str) -> bool:
    """Whether the dotted ``name`` is a module or package of this repository."""
    path = PACKAGE.parent / name.replace(".", "/")
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one module (or a module
    importing itself), each sorted; found as the sets of mutually reachable modules."""
    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for nxt in graph.get(todo.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    reachable = {m: reach(m) for m in graph}
    found = []
    for m in sorted(graph):
        component = sorted({m} | {o for o in reachable[m] if m in reachable[o]})
        if (len(component) > 1 or m in reachable[m]) and component[0] == m:
            found.append(component)
    return found


def _stage_graph(modules: list[tuple[str, Path]]) -> dict[str, dict[str, set[str]]]:
    """Per stage, the import graph of its modules restricted to that stage."""
    known = {m for m, _ in modules}
    graphs: dict[str, dict[str, set[str]]] = {}
    for module, path in modules:
        stage = _stage(module)
        graphs.setdefault(stage, {})[module] = {
            n for n in _edges(module, path) if n in known and _stage(n) == stage}
    return graphs


def test_no_import_cycle_inside_a_stage():
    cycles = [f"{stage or 'foundations'}: {' <-> '.join(c)}"
              for stage, graph in _stage_graph(MODULES).items() for c in _cycles(graph)]
    assert not cycles, "\n".join(cycles)


def test_the_checker_sees_a_cycle_inside_a_stage(tmp_path):
    # Two modules of one stage importing each other (one lazily, one for type checking only)
    # are a cycle; the same imports across two stages, or a chain, are not.
    a, b, c = tmp_path / "a.py", tmp_path / "b.py", tmp_path / "c.py"
    a.write_text("def f():\n    from grasp_bench.sensing.capture import g\n")
    b.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                 "    from grasp_bench.sensing.camera import f\n")
    c.write_text("from grasp_bench.sensing import camera\n")
    assert "grasp_bench.sensing.capture" in _edges("grasp_bench.sensing.camera", a)
    assert _edges("grasp_bench.sensing.scene", c) == {"grasp_bench.sensing.camera"}
    cycle = _stage_graph([("grasp_bench.sensing.camera", a), ("grasp_bench.sensing.capture", b)])
    assert _cycles(cycle["sensing"]) == [["grasp_bench.sensing.camera",
                                          "grasp_bench.sensing.capture"]]
    chain = _stage_graph([("grasp_bench.sensing.camera", a), ("grasp_bench.sensing.scene", c)])
    assert _cycles(chain["sensing"]) == []
    across = _stage_graph([("grasp_bench.sensing.camera", a),
                           ("grasp_bench.labelling.starts", tmp_path / "b.py")])
    assert not [c for g in across.values() for c in _cycles(g)]


# ------------------------------------------------------- no private names across modules

ROOTS = (PACKAGE, PACKAGE.parent / "baselines")


def _all_modules() -> list[tuple[str, Path]]:
    """Every module of ``grasp_bench/`` and ``baselines/`` with its dotted name."""
    out = []
    for root in ROOTS:
        for path in sorted(root.rglob("*.py")):
            parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out.append((".".join(parts), path))
    return out


ALL_MODULES = _all_modules()
OURS = ("grasp_bench", "baselines")


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _dotted(node: ast.expr) -> str | None:
    """``a.b.c`` of a chain of attributes on a name, else None."""
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        head = _dotted(node.value)
        return f"{head}.{node.attr}" if head else None
    return None


def _private_uses(module: str, path: Path) -> list[str]:
    """Every ``_private`` name ``module`` takes from another module of this repository:
    ``from x import _name``, and ``x._name`` on a module it imported."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    bound: dict[str, str] = {}  # local name -> the module of ours it is bound to
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in OURS:
                    local = a.asname or a.name.split(".")[0]
                    bound[local] = a.name if a.asname else local
        elif isinstance(node, ast.ImportFrom):
            name = _absolute(package, node)
            if name.split(".")[0] not in OURS or name == module:
                continue
            for a in node.names:
                if _private(a.name):
                    found.append(f"{path.name}:{node.lineno} imports {a.name} from {name}")
                elif _is_module(f"{name}.{a.name}"):
                    bound[a.asname or a.name] = f"{name}.{a.name}"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr):
            chain = _dotted(node.value)
            if chain is None or chain.split(".")[0] not in bound:
                continue
            head, _, rest = chain.partition(".")
            target = bound[head] + (f".{rest}" if rest else "")
            if _is_module(target) and target != module:
                found.append(f"{path.name}:{node.lineno} uses {target}.{node.attr}")
    return found


@pytest.mark.parametrize("module,path", ALL_MODULES, ids=[m for m, _ in ALL_MODULES])
def test_no_private_name_is_taken_from_another_module(module, path):
    found = _private_uses(module, path)
    assert not found, "\n".join(found)


def test_the_checker_sees_a_private_name(tmp_path):
    fake = tmp_path / "shapes.py"
    fake.write_text("from grasp_bench import __version__\n"
                    "from grasp_bench.objects.primitives import _box, revolve\n"
                    "from grasp_bench.objects import meshes\n"
                    "import grasp_bench.objects.catalogue as cat\n"
                    "def f():\n    return meshes._helper, cat._Built, meshes.public, self._x\n")
    found = _private_uses("grasp_bench.objects.shapes", fake)
    assert len(found) == 3, found
    assert "shapes.py:2 imports _box from grasp_bench.objects.primitives" in found
    assert "shapes.py:6 uses grasp_bench.objects.meshes._helper" in found
    assert "shapes.py:6 uses grasp_bench.objects.catalogue._Built" in found


# ----------------------------------------------------------------- sizes of functions, modules

MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 600


def _function_lengths(path: Path) -> list[tuple[str, int, int]]:
    """(name, line, body lines) of every function and method in a file; the body is counted
    from the first statement after the docstring to the function's last line."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if (len(body) > 1 and isinstance(body[0], ast.Expr)
                    and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                body = body[1:]
            out.append((node.name, node.lineno, (node.end_lineno or 0) - body[0].lineno + 1))
    return out


@pytest.mark.parametrize("module,path", ALL_MODULES, ids=[m for m, _ in ALL_MODULES])
def test_no_function_is_over_80_lines(module, path):
    long = [f"{path.name}:{line} {name}: {n} lines"
            for name, line, n in _function_lengths(path) if n > MAX_FUNCTION_LINES]
    assert not long, "\n".join(long)


def test_no_module_is_over_600_lines():
    long = [f"{m}: {n}" for m, p in ALL_MODULES
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES]
    assert not long, long


def test_the_checker_sees_a_long_function(tmp_path):
    fake = tmp_path / "long.py"
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    doc = '    """A docstring is not counted.\n\n    However long.\n    """\n'
    fake.write_text(f"def ok(a,\n       b):\n{doc}{body}\n"
                    f"def long():\n    x = 0\n{body}")
    lengths = {name: n for name, _, n in _function_lengths(fake)}
    assert lengths == {"ok": MAX_FUNCTION_LINES, "long": MAX_FUNCTION_LINES + 1}
