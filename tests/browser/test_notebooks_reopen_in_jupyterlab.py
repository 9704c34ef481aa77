"""Saved, executed notebooks reopen in JupyterLab with no "Error displaying widget".

JupyterLab (``jupyter lab --allow-root --no-browser``, no token, on a free
port of 127.0.0.1) serves a folder with a small collection of silhouettes.
Two notebooks index it with ``progress=True`` and show a live slider:

* one executed by nbclient and saved (as ``jupyter nbconvert --execute`` or
  nbmake leave it), then opened in JupyterLab;
* one run cell by cell in JupyterLab itself, saved there, and reopened. This
  is where a closed progress bar's view showed "Error displaying widget:
  model not found" (issue 17, item 4): JupyterLab forgets a closed widget,
  the saved output still named it.

Screenshots go to the test's temporary folder (and to notebooks/figures/ when
SKETCHSOUP_UPDATE_FIGURES=1).
"""

import re

import nbformat
import pytest
from nbclient import NotebookClient

import sketchsoup_nb as ss

from browser_harness import (  # isort: skip (on sys.path through conftest)
    LabServer,
    keep_figure,
    kernel_env,
    launch_chromium,
    missing_lab_tools,
    open_in_lab,
    read_json,
    run_all_in_lab,
    wait_for,
    write_notebook,
)
from conftest import require_browser  # isort: skip

VIEW = "application/vnd.jupyter.widget-view+json"
ERROR = "Error displaying widget"
#: The line a finished bar leaves, e.g. "descriptors: 6/6 in 00:01".
SUMMARY = re.compile(r"\w+: \d+/\d+ in \d\d:\d\d")

CELLS = [
    "import ipywidgets as widgets\nimport sketchsoup_nb as ss",
    "coll = ss.Collection.from_folder('fish', n_jobs=1, progress=True)",
    "coll.build_graph(k=3, n_jobs=1, progress=True)\nlen(coll)",
    "widgets.IntSlider(3, description='alive')",
]


@pytest.fixture(scope="module")
def lab(browser_tools, tmp_path_factory):
    """A JupyterLab serving a folder with the collection and the two notebooks."""
    missing = missing_lab_tools()
    if missing:
        reason = "JupyterLab browser test needs " + ", ".join(missing)
        if require_browser():
            pytest.fail(reason + " (SKETCHSOUP_REQUIRE_BROWSER=1 requires it)")
        pytest.skip(reason)
    from playwright.sync_api import sync_playwright

    root = tmp_path_factory.mktemp("lab")
    ss.datasets.synthetic_silhouettes(6, "fish", seed=1, size=96, dims=1).save(root / "fish")
    write_notebook(root / "in_lab.ipynb", CELLS)
    nb = nbformat.read(str(write_notebook(root / "executed.ipynb", CELLS)), as_version=4)
    client = NotebookClient(nb, timeout=300, resources={"metadata": {"path": str(root)}})
    client.execute(env=kernel_env())
    nbformat.write(nb, str(root / "executed.ipynb"))
    with LabServer(root) as server, sync_playwright() as pw:
        # Trusted, as the notebooks a user ran are: JupyterLab renders no
        # widget of an untrusted notebook, and so would show no error either.
        server.trust(root / "executed.ipynb")
        browser = launch_chromium(pw)
        try:
            yield server, browser, root
        finally:
            browser.close()


def widgets_shown(page):
    """Wait until the slider is drawn (widgets render at all); return the page's text."""
    page.wait_for_selector(".jp-Notebook .widget-slider", timeout=60_000)
    return page.locator(".jp-Notebook").inner_text()


def saved_views(path):
    """``(cell, model_id)`` of the widget views saved in ``path`` ([] while being written)."""
    doc = read_json(path, {"cells": []})
    return [
        (k, out["data"][VIEW]["model_id"])
        for k, cell in enumerate(doc["cells"])
        for out in cell.get("outputs", [])
        if VIEW in out.get("data", {})
    ]


def test_a_notebook_executed_by_nbclient_opens_without_widget_errors(lab):
    server, browser, root = lab
    assert [k for k, _ in saved_views(root / "executed.ipynb")] == [3]
    page = open_in_lab(browser, server, "executed.ipynb")
    try:
        text = widgets_shown(page)
        shot = root / "lab_executed.png"
        page.screenshot(path=str(shot))
        assert ERROR not in text, text
        assert len(SUMMARY.findall(text)) >= 2, text
    finally:
        page.close()


def test_a_notebook_run_and_saved_in_jupyterlab_reopens_without_widget_errors(lab):
    server, browser, root = lab
    path = root / "in_lab.ipynb"
    page = open_in_lab(browser, server, "in_lab.ipynb")
    try:
        run_all_in_lab(page)
        text = widgets_shown(page)
        assert ERROR not in text and len(SUMMARY.findall(text)) >= 2, text
        page.keyboard.press("Control+s")
        wait_for(
            lambda: saved_views(path) and SUMMARY.search(path.read_text()) and read_json(path),
            30,
            "JupyterLab never saved the executed notebook",
        )
    finally:
        page.close()
    # Only the live slider's view is saved; the bars left their summaries.
    assert [k for k, _ in saved_views(path)] == [3]
    page = open_in_lab(browser, server, "in_lab.ipynb")
    try:
        text = widgets_shown(page)
        shot = root / "lab_reopened.png"
        page.screenshot(path=str(shot))
        keep_figure(shot)
        assert ERROR not in text, text
        assert page.locator(f"text={ERROR}").count() == 0
        assert len(SUMMARY.findall(text)) >= 2, text
    finally:
        page.close()
