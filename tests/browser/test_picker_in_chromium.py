"""The CorrespondencePicker's undo and delete in a real browser (Voila + chromium).

Issue 17, item 3: with a correspondence on (0, 1) and a click waiting for its
partner, showing sketch 2 beside the representative and pressing undo used to
remove a point of (0, 1), out of sight, and leave a ring on sketch 0 asking
for "its partner on sketch 2". Here the clicks, the dropdown and the buttons
are the page's; the notebook writes the kernel's state to a JSON file on
every change. Screenshots go to the test's temporary folder (and to
notebooks/figures/ when SKETCHSOUP_UPDATE_FIGURES=1).
"""

import base64

import cv2
import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.widgets import CorrespondencePicker

from browser_harness import (  # isort: skip (on sys.path through conftest)
    DUMP_CELL,
    IMAGE_BYTES_JS,
    keep_figure,
    read_json,
    served_page,
    wait_for,
    write_notebook,
)

ONE_PX = 1.0 + 1e-9
MUG = dict(views=4, seed=0, size=256)


@pytest.fixture(scope="module")
def session(browser_tools, tmp_path_factory):
    """A page showing a picker of four mug views, 0 beside 1; its state folder."""
    root = tmp_path_factory.mktemp("voila_picker")
    state = root / "state"
    state.mkdir()
    write_notebook(
        root / "picker.ipynb",
        [
            DUMP_CELL,
            f"""
import sketchsoup_nb as ss
from sketchsoup_nb.widgets import CorrespondencePicker
STATE = {str(state)!r}
data = ss.datasets.synthetic_sketches("mug", **{MUG!r})
picker = CorrespondencePicker(data.images, representative=0, other=1)
def report(p):
    dump(STATE + "/picker.json", {{
        "pairs": [[i, j, pts] for (i, j), pts in p.correspondences.items()],
        "pending": p.pending, "other": p.other, "selected": p.selected}})
picker.on_change(report)
picker.observe(lambda c: report(picker), names=["other", "selected"])
picker
""",
        ],
    )
    with served_page(root / "picker.ipynb", [".sketchsoup-picker-undo"]) as page:
        yield page, state, root


def shown(page, selector):
    png = base64.b64decode(page.eval_on_selector(selector, IMAGE_BYTES_JS))
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)


def drawn(picker, side):
    """What ``picker`` draws on its left (0) or right (1) image, decoded."""
    png = picker._images[side].value
    return cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED)


def state_where(state, predicate, message):
    return wait_for(
        lambda: (d := read_json(state / "picker.json")) and predicate(d) and d, 20, message
    )


def status(page):
    return page.locator(".sketchsoup-picker-status").inner_text()


def status_says(page, text):
    """Wait until the status line shows ``text``; return the line."""
    return wait_for(
        lambda: text in (s := status(page)) and s, 20, f"the status never said {text!r}"
    )


def test_undo_after_a_switch_leaves_the_hidden_pair_and_no_ring(session):
    page, state, root = session
    left, right = page.locator(".sketchsoup-picker-left"), page.locator(".sketchsoup-picker-right")
    for loc, (x, y) in [(left, (30, 40)), (right, (200, 61)), (left, (117, 229))]:
        loc.click(position={"x": x + 0.5, "y": y + 0.5})
    doc = state_where(
        state, lambda d: d["pairs"] and d["pending"], "the third click never arrived"
    )
    ((i, j, pts),) = doc["pairs"]
    assert (i, j) == (0, 1) and np.abs(np.subtract(pts[0], [30, 40, 200, 61])).max() <= ONE_PX
    status_says(page, "now click its partner on sketch 1")

    # Show sketch 2 beside: the waiting click is cancelled, with its ring.
    page.locator(".sketchsoup-picker-other select").select_option(label="sketch 2")
    doc = state_where(state, lambda d: d["other"] == 2, "the switch never reached the kernel")
    assert doc["pending"] is None and doc["selected"] == -1
    # Undo has nothing to take back on (0, 2), and says so; (0, 1) keeps its point.
    page.locator(".sketchsoup-picker-undo button, button.sketchsoup-picker-undo").first.click()
    assert status_says(page, "nothing to undo") == "nothing to undo on sketches 0 and 2"
    doc = read_json(state / "picker.json")
    assert doc["pending"] is None and [len(p) for _, _, p in doc["pairs"]] == [1]
    # The page shows sketches 0 and 2 bare: no ring, no point of (0, 1).
    data = ss.datasets.synthetic_sketches("mug", **MUG)
    bare = CorrespondencePicker(data.images, representative=0, other=2)
    wait_for(
        lambda: np.array_equal(shown(page, ".sketchsoup-picker-left"), drawn(bare, 0)),
        20,
        "the left sketch still shows a mark",
    )
    assert np.array_equal(shown(page, ".sketchsoup-picker-right"), drawn(bare, 1))
    shot = root / "picker_undo_after_switch.png"
    page.locator(".sketchsoup-picker-left").locator("xpath=../../..").screenshot(path=str(shot))
    keep_figure(shot)

    # Delete, too, has nothing selected on (0, 2).
    page.locator(".sketchsoup-picker-delete button, button.sketchsoup-picker-delete").first.click()
    status_says(page, "nothing is selected")
    assert [len(p) for _, _, p in read_json(state / "picker.json")["pairs"]] == [1]

    # Back on (0, 1), undo takes back the partner on sketch 1, in sight: the
    # ring of the first click is back on sketch 0, waiting for sketch 1.
    page.locator(".sketchsoup-picker-other select").select_option(label="sketch 1")
    state_where(state, lambda d: d["other"] == 1, "the switch back never reached the kernel")
    page.locator(".sketchsoup-picker-undo button, button.sketchsoup-picker-undo").first.click()
    doc = state_where(state, lambda d: not d["pairs"], "undo on (0, 1) did nothing")
    sketch, x, y = doc["pending"]
    assert sketch == 0 and abs(x - 30) <= ONE_PX and abs(y - 40) <= ONE_PX
    status_says(page, "now click its partner on sketch 1")
    shot = root / "picker_undo_back_on_the_pair.png"
    page.locator(".sketchsoup-picker-left").locator("xpath=../../..").screenshot(path=str(shot))
