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
#: The foundations (modules at the package root) come first, the command line last.
STAGES = ("", "objects", "simulation", "pictures", "sensing", "labelling", "data", "publishing",
          "scoring", "cli")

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


def test_no_module_is_much_over_600_lines():
    long = [f"{m}: {len(p.read_text().splitlines())}" for m, p in MODULES
            if len(p.read_text().splitlines()) > 650]
    assert not long, long


def test_the_architecture_page_lists_every_module():
    """docs/ARCHITECTURE.md's stage table names every module of the package, and nothing
    that is not there."""
    page = (PACKAGE.parent / "docs" / "ARCHITECTURE.md").read_text()
    section = page[page.index("## The stages"):]
    section = section[:section.index("\n## ", 4)]
    listed: dict[str, set[str]] = {}
    for row in re.findall(r"^\| (.+?) \| (.+?) \|", section, re.M):
        folder = re.search(r"`([a-z_]+)/`", row[0])
        stage = "" if row[0].startswith("foundations") else folder.group(1) if folder else None
        if stage is not None:
            listed[stage] = set(re.findall(r"`([a-z_0-9]+)/?`", row[1]))
    actual: dict[str, set[str]] = {}
    for module, path in MODULES:
        parts = module.split(".")[1:]
        if not parts or parts[-1] in ("__main__",) or path.name == "__init__.py":
            continue
        stage = parts[0] if len(parts) > 1 else ""
        actual.setdefault(stage, set()).add(parts[-1])
    actual[""].add("presets")
    assert listed == actual, {k: (listed.get(k, set()) ^ actual.get(k, set()))
                              for k in set(listed) | set(actual)
                              if listed.get(k) != actual.get(k)}
