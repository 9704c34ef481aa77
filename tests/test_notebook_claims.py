"""The teaching notebooks check what their text says (issue 17, item 2).

The notebooks run as tests (``--nbmake``). Each one's statements about its
own output are asserted in the cell that shows them, through a ``claim``
helper: on the default data a false statement fails the notebook, on a
reader's own ``DATA`` it is printed instead. These tests read the notebook
files (no kernel): every notebook has the helper and uses it, runs on the
default data (``DATA = None``) and is stored without outputs.
"""

import ast
import contextlib
import io
from pathlib import Path

import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def _code(path):
    return [c.source for c in nbformat.read(path, as_version=4).cells if c.cell_type == "code"]


def _claim_calls(source):
    tree = ast.parse(source)
    return sum(
        isinstance(node, ast.Call) and getattr(node.func, "id", None) == "claim"
        for node in ast.walk(tree)
    )


def _claim_function(path):
    """The notebook's ``claim`` helper as a function, and the namespace it reads DATA from."""
    for source in _code(path):
        tree = ast.parse(source)
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and node.name == "claim":
                namespace = {}
                exec(compile(ast.Module([node], []), str(path), "exec"), namespace)
                return namespace["claim"], namespace
    raise AssertionError(f"{path.name} defines no claim() helper")


def test_every_notebook_is_found():
    assert {"01", "02", "03", "04", "05", "06"} <= {p.name[:2] for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_is_stored_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    for n, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, f"cell {n} has outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_runs_on_the_default_data(path):
    assert _code(path)[0].strip().startswith("DATA = None"), "the first code cell sets DATA"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_checks_its_claims(path):
    calls = [_claim_calls(source) for source in _code(path)]
    # Every notebook states several things about its output; each is a claim() call.
    assert sum(calls) >= 5, f"{path.name}: only {sum(calls)} claims checked"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_claim_fails_on_default_data_and_reports_on_own_data(path):
    claim, namespace = _claim_function(path)
    namespace["DATA"] = None
    claim(True, "holds")
    with pytest.raises(AssertionError, match="a false statement"):
        claim(False, "a false statement")
    namespace["DATA"] = "my/folder"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        claim(False, "a false statement")
        claim(True, "holds")
    assert out.getvalue() == "not so on this data: a false statement\n"
