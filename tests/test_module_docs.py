"""The package's own documentation rules: every method module opens with the algorithm at a glance (at most 25
lines), and nothing in the package cites documents that are not in the repository."""

import ast
import importlib.util
from pathlib import Path

import pytest
from goalbench.benchmark.registry import BUILTIN_METHODS

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_FOLDERS = ("baselines", "benchmark", "envs", "replication", "results")
OUTSIDE_DOCUMENTS = ("experiments.md", "original-code.md")
MAX_DOCSTRING_LINES = 25


def _method_module_files() -> list[Path]:
    modules = {reference.partition(":")[0] for reference in BUILTIN_METHODS.values()}
    return sorted({Path(importlib.util.find_spec(module).origin) for module in modules})


@pytest.mark.parametrize("path", _method_module_files(), ids=lambda path: path.stem)
def test_every_method_module_opens_with_a_short_algorithm_at_a_glance(path):
    docstring = ast.get_docstring(ast.parse(path.read_text()), clean=False)
    assert docstring, f"{path.name} has no module docstring"
    lines = len(docstring.strip("\n").splitlines())
    assert lines <= MAX_DOCSTRING_LINES, f"{path.name}'s docstring is {lines} lines (at most {MAX_DOCSTRING_LINES})"


def test_no_file_of_the_package_cites_documents_outside_the_repository():
    files = [ROOT / "README.md", ROOT / "CONTRIBUTING.md"]
    files += [
        path
        for folder in PACKAGE_FOLDERS
        for path in (ROOT / folder).rglob("*")
        if path.suffix in {".py", ".toml", ".md"}
    ]
    citing = [
        f"{path.relative_to(ROOT)}: {name}"
        for path in files
        if path.is_file()
        for name in OUTSIDE_DOCUMENTS
        if name in path.read_text()
    ]
    assert not citing, citing
