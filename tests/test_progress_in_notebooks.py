"""Progress bars in an executed, saved notebook leave no view of a closed widget.

A notebook saved with the view of a widget that was closed shows "Error
displaying widget: model not found" where the bar was when it is reopened
(issue 17, item 4). The notebook here is executed by nbclient, which, unlike
JupyterLab, keeps a closed widget's state; the client below forgets it when
the kernel closes the widget, as JupyterLab does, so a saved view of a
closed bar is caught.
"""

import os
import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

import sketchsoup_nb as ss

VIEW = "application/vnd.jupyter.widget-view+json"
STATE = "application/vnd.jupyter.widget-state+json"
#: The one line a finished bar leaves: "stage: done/total in mm:ss".
SUMMARY = re.compile(r"^[\w ()-]+: \d+/\d+ in \d\d:\d\d$")


class FrontEnd(NotebookClient):
    """nbclient that forgets a widget once the kernel closes it, as JupyterLab does."""

    def handle_comm_msg(self, outs, msg, cell_index):
        super().handle_comm_msg(outs, msg, cell_index)
        if msg["msg_type"] == "comm_close":
            comm_id = msg["content"]["comm_id"]
            self.closed.add(comm_id)
            self.widget_state.pop(comm_id, None)

    def execute(self, **kwargs):
        self.closed = set()
        return super().execute(**kwargs)


def kernel_env():
    """The environment for a kernel that imports the sketchsoup_nb under test."""
    root = str(Path(ss.__file__).resolve().parents[1])
    path = os.environ.get("PYTHONPATH", "")
    return {**os.environ, "PYTHONPATH": root + (os.pathsep + path if path else "")}


def widget_views(nb):
    """``(cell index, model_id)`` of every widget view among the outputs."""
    return [
        (k, out["data"][VIEW]["model_id"])
        for k, cell in enumerate(nb.cells)
        for out in cell.get("outputs", [])
        if VIEW in out.get("data", {})
    ]


def text_outputs(cell):
    return [
        out["data"]["text/plain"] for out in cell.outputs if "text/plain" in out.get("data", {})
    ]


#: A bar stopped by an interrupt, 3 steps of 10 in.
INTERRUPTED = """
from sketchsoup_nb._progress import Progress
try:
    with Progress(True, 10, "demo") as bar:
        bar.step(3)
        raise KeyboardInterrupt
except KeyboardInterrupt:
    pass
"""


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    """A notebook that indexes a small collection with progress=True, run and saved."""
    root = tmp_path_factory.mktemp("progress_nb")
    ss.datasets.synthetic_silhouettes(6, "fish", seed=1, size=96, dims=1).save(root / "fish")
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    nb.cells = [
        nbformat.v4.new_code_cell(c)
        for c in (
            "import sketchsoup_nb as ss\nimport ipywidgets as widgets",
            "coll = ss.Collection.from_folder('fish', n_jobs=1, progress=True)",
            "coll.build_graph(k=3, n_jobs=1, progress=True)\nlen(coll)",
            INTERRUPTED,
            "widgets.IntSlider(3)",  # a live widget: its view must stay
        )
    ]
    client = FrontEnd(
        nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(root)}}
    )
    client.execute(env=kernel_env())
    path = root / "executed.ipynb"
    nbformat.write(nb, str(path))
    return nbformat.read(str(path), as_version=4), client.closed


def test_the_saved_notebook_has_no_view_of_a_closed_widget(executed):
    nb, closed = executed
    assert closed, "the bars' widgets were never closed"
    state = nb.metadata["widgets"][STATE]["state"]
    views = widget_views(nb)
    dead = [(k, m) for k, m in views if m not in state or m in closed]
    assert not dead, f"views of closed widgets (cell, model): {dead}"
    # The slider is still there, and nothing else is.
    assert [k for k, _ in views] == [4]


def test_a_finished_bar_leaves_a_one_line_summary(executed):
    nb, _ = executed
    for k in (1, 2):
        lines = text_outputs(nb.cells[k])
        summaries = [t for t in lines if SUMMARY.match(t)]
        assert summaries, f"cell {k} shows no summary line, only {lines}"
    assert text_outputs(nb.cells[2])[-1] == "6"
    # A bar stopped early says so, and leaves no widget either.
    (line,) = text_outputs(nb.cells[3])
    assert re.fullmatch(r"demo: stopped at 3/10 after \d\d:\d\d", line), line


def test_progress_false_is_silent_and_other_values_are_named(capsys):
    # progress=False raised "'bool' object is not callable" at the first step.
    from sketchsoup_nb._progress import Progress

    bar = Progress(False, 3, "stage")
    bar.step(3)
    bar.close()
    assert capsys.readouterr() == ("", "")
    with pytest.raises(ss.errors.InputError, match="progress must be"):
        Progress("yes", 3)
