"""CorrespondencePicker handlers, called as a click would call them."""

import json

import numpy as np
import pytest

import sketchsoup_nb as ss
from sketchsoup_nb.errors import FormatError, InputError
from sketchsoup_nb.widgets import CorrespondencePicker


@pytest.fixture
def picker(mug):
    return CorrespondencePicker(mug.images, representative=0, other=2)


def test_pairs_of_clicks_make_correspondences(picker):
    assert picker.add_point(0, 10, 20) is None
    assert picker.pending == (0, 10.0, 20.0)
    assert picker.add_point(2, 12.5, 21.25) == 0
    assert picker.pending is None
    # The partner may come first: the pair is stored in (i < j) order.
    assert picker.add_point(2, 100, 101) is None
    assert picker.add_point(0, 3, 4) == 1
    assert picker.correspondences == {
        (0, 2): [(10.0, 20.0, 12.5, 21.25), (3.0, 4.0, 100.0, 101.0)]
    }
    assert picker.selected == 1


def test_representative_after_the_other_is_stored_in_index_order(mug):
    p = CorrespondencePicker(mug.images, representative=3, other=1)
    p.add_point(3, 7, 8)
    p.add_point(1, 9, 10)
    assert p.correspondences == {(1, 3): [(9.0, 10.0, 7.0, 8.0)]}


def test_second_click_on_the_same_sketch_moves_the_waiting_point(picker):
    picker.add_point(0, 10, 20)
    picker.add_point(0, 11, 22)
    picker.add_point(2, 5, 5)
    assert picker.correspondences == {(0, 2): [(11.0, 22.0, 5.0, 5.0)]}


def test_move_remove_undo(picker):
    picker.add_point(0, 10, 20)
    picker.add_point(2, 30, 40)
    picker.add_point(0, 50, 60)
    picker.add_point(2, 70, 80)
    picker.move_point(2, 0, 33.5, 44)
    assert picker.points[0] == (10.0, 20.0, 33.5, 44.0)
    picker.move_point(0, 1, 51, 61)
    assert picker.points[1] == (51.0, 61.0, 70.0, 80.0)
    picker.remove_point(0)
    assert picker.points == [(51.0, 61.0, 70.0, 80.0)]
    assert picker.undo()
    assert picker.points == [(10.0, 20.0, 33.5, 44.0), (51.0, 61.0, 70.0, 80.0)]
    assert picker.undo() and picker.points[1] == (50.0, 60.0, 70.0, 80.0)
    assert picker.undo() and picker.points[0] == (10.0, 20.0, 30.0, 40.0)
    for _ in range(4):
        assert picker.undo()
    assert picker.correspondences == {} and picker.pending is None
    assert not picker.undo()


def test_a_drag_undoes_as_one_step(picker):
    picker.add_point(0, 10, 20)
    picker.add_point(2, 30, 40)
    picker.begin_drag(2, 0)
    for x in (31, 32, 35):
        picker.move_point(2, 0, x, 41)
    picker.end_drag()
    assert picker.points == [(10.0, 20.0, 35.0, 41.0)]
    picker.undo()
    assert picker.points == [(10.0, 20.0, 30.0, 40.0)]


def test_mouse_events_click_and_drag(mug):
    p = CorrespondencePicker(mug.images, zoom=2)
    ev = {"boundingRectWidth": 256, "boundingRectHeight": 256}
    # A click (press and release) on the left image at display pixel (41, 61)
    # is image position ((41 + 0.5) / 2 - 0.5, (61 + 0.5) / 2 - 0.5).
    for kind in ("mousedown", "mouseup"):
        p.handle_event(0, {**ev, "type": kind, "relativeX": 41, "relativeY": 61})
    assert p.pending == (0, 20.25, 30.25)
    for kind in ("mousedown", "mouseup"):
        p.handle_event(1, {**ev, "type": kind, "relativeX": 100, "relativeY": 20})
    assert p.points == [(20.25, 30.25, 49.75, 9.75)]
    # Press on the right point, drag it, release.
    p.handle_event(1, {**ev, "type": "mousedown", "relativeX": 101, "relativeY": 21})
    p.handle_event(1, {**ev, "type": "mousemove", "relativeX": 121, "relativeY": 41})
    p.handle_event(1, {**ev, "type": "mouseup", "relativeX": 131, "relativeY": 51})
    assert p.points == [(20.25, 30.25, 65.25, 25.25)]
    p.undo()
    assert p.points == [(20.25, 30.25, 49.75, 9.75)]


def test_marks_are_numbered_and_coloured_in_pairs(picker):
    picker.add_point(0, 10, 20)
    picker.add_point(2, 30, 40)
    picker.add_point(0, 50, 60)
    left, right = picker.marks(0), picker.marks(2)
    assert [m[2] for m in left] == ["1", ""] and [m[2] for m in right] == ["1"]
    assert left[0][3] == right[0][3] and left[1][4] == "pending"
    assert picker._images[0].value[:4] == b"\x89PNG"


def test_switching_the_other_sketch_keeps_each_pairs_points(picker):
    picker.add_point(0, 1, 2)
    picker.add_point(2, 3, 4)
    picker.other = 1
    assert picker.points == []
    picker.add_point(1, 5, 6)
    picker.add_point(0, 7, 8)
    assert picker.correspondences == {
        (0, 1): [(7.0, 8.0, 5.0, 6.0)],
        (0, 2): [(1.0, 2.0, 3.0, 4.0)],
    }


def _four_on_pair_0_3(mug):
    p = CorrespondencePicker(mug.images, representative=0, other=3)
    for k in range(4):
        p.add_point(0, 10 + k, 20)
        p.add_point(3, 30 + k, 40)
    return p


def test_undo_never_changes_a_pair_that_is_not_shown(mug):
    # Issue 17, item 3: point 4 on (0, 3), partner switched to sketch 1, undo
    # removed point 4's partner on sketch 3 and left a ring on sketch 0 asking
    # for "its partner on sketch 1".
    p = _four_on_pair_0_3(mug)
    before = p.correspondences
    p.other = 1
    assert not p.undo()
    assert p.correspondences == before
    assert p.pending is None and p.marks(0) == [] and p.marks(1) == []
    assert "now click its partner" not in p._status.value
    # (0, 1)'s own history is undone there, and only there.
    p.add_point(1, 5, 6)
    p.add_point(0, 7, 8)
    assert p.undo() and p.pending == (1, 5.0, 6.0)
    assert p.undo() and p.pending is None
    assert not p.undo()
    assert p.correspondences == before
    # Back on (0, 3), undo takes back point 4's partner on sketch 3, with the
    # ring of its first point on sketch 0, both in sight.
    p.other = 3
    assert p.undo()
    assert p.points == before[(0, 3)][:3] and p.pending == (0, 13.0, 20.0)
    assert [m[4] for m in p.marks(0)] == ["point"] * 3 + ["pending"]
    assert "partner on sketch 3" in p._status.value


def test_the_undo_button_says_when_the_pair_shown_has_nothing_to_undo(mug):
    p = _four_on_pair_0_3(mug)
    p.other = 2
    p._undo.click()
    assert p._status.value == "nothing to undo on sketches 0 and 2"
    assert len(p.correspondences[(0, 3)]) == 4


def test_a_switch_cancels_the_waiting_point(mug):
    p = _four_on_pair_0_3(mug)
    p.add_point(0, 50, 60)
    assert p.pending == (0, 50.0, 60.0)
    p.other = 1
    assert p.pending is None and p.marks(0) == []
    # The next click starts a correspondence of the pair shown, not one with
    # the cancelled point.
    assert p.add_point(1, 9, 9) is None and p.pending == (1, 9.0, 9.0)
    p.other = 3
    assert p.pending is None
    # The cancelled click's step is gone from (0, 3)'s history: undo takes
    # back the last correspondence there, not an invisible ring.
    assert p.undo() and p.pending == (0, 13.0, 20.0)
    # A press on one pair does not become a point after the switch.
    ev = {"boundingRectWidth": 128, "boundingRectHeight": 128, "relativeX": 3, "relativeY": 3}
    p.handle_event(0, {**ev, "type": "mousedown"})
    p.other = 2
    p.handle_event(0, {**ev, "type": "mouseup"})
    assert p.pending is None and p.correspondences == {(0, 3): p.correspondences[(0, 3)]}


def test_delete_acts_on_the_selection_of_the_pair_shown(mug):
    p = _four_on_pair_0_3(mug)
    assert p.selected == 3
    p.other = 1
    assert p.selected == -1
    with pytest.raises(InputError, match="nothing is selected"):
        p.remove_selected()
    p.add_point(0, 1, 1)
    p.add_point(1, 2, 2)
    p.add_point(0, 3, 3)
    p.add_point(1, 4, 4)
    p.remove_selected()  # the second of (0, 1), selected by its last click
    assert p.correspondences[(0, 1)] == [(1.0, 1.0, 2.0, 2.0)]
    assert len(p.correspondences[(0, 3)]) == 4
    # An undo restores a selection of its own pair only.
    assert p.undo() and p.selected == 1
    p.other = 3
    p.move_point(3, 1, 60, 60)
    p.other = 1
    # Undo on (0, 1) takes back its last step (the second correspondence's
    # partner), not the move on (0, 3) nor its selection.
    assert p.selected == -1 and p.undo()
    assert p.selected == -1 and p.pending == (0, 3.0, 3.0)
    p.remove_selected()  # deletes the waiting point, which is in sight
    assert p.pending is None and p.correspondences[(0, 1)] == [(1.0, 1.0, 2.0, 2.0)]
    assert p.correspondences[(0, 3)][1] == (11.0, 20.0, 60.0, 60.0)


def test_json_round_trip_exact(picker, mug, tmp_path):
    picker.add_point(0, 10.25, 20.5)
    picker.add_point(2, 12.75, 21.0)
    picker.other = 3
    picker.add_point(3, 127.5, -0.5)
    picker.add_point(0, 0, 0)
    path = tmp_path / "c.json"
    picker.save(path)
    doc = json.loads(path.read_text())
    assert [p["points"] for p in doc["pairs"]] == [
        [[10.25, 20.5, 12.75, 21.0]],
        [[0, 0, 127.5, -0.5]],
    ]
    loaded = ss.io.load_correspondences(path)
    assert {k: v.tolist() for k, v in loaded.items()} == {
        k: [list(r) for r in v] for k, v in picker.correspondences.items()
    }
    other = CorrespondencePicker(mug.images)
    other.load(path)
    assert other.correspondences == picker.correspondences
    # A load is undone pair by pair, each while it is shown; (0, 1) had none.
    assert not other.undo()
    other.other = 2
    assert other.undo() and other.correspondences == {(0, 3): [(0.0, 0.0, 127.5, -0.5)]}
    other.other = 3
    assert other.undo() and other.correspondences == {}
    # What the picker writes is what register takes.
    assert CorrespondencePicker(mug.images, correspondences=path).correspondences == (
        picker.correspondences
    )


def test_bad_input(picker, mug, tmp_path):
    with pytest.raises(InputError, match="sketch 1 is not shown"):
        picker.add_point(1, 5, 5)
    with pytest.raises(InputError, match="outside the sketch, which is 128x128"):
        picker.add_point(0, 128, 5)
    with pytest.raises(InputError, match="no correspondences yet"):
        picker.remove_point(0)
    picker.add_point(0, 1, 1)
    picker.add_point(2, 1, 1)
    with pytest.raises(InputError, match="index must be between"):
        picker.move_point(0, 3, 1, 1)
    with pytest.raises(InputError, match="must differ from the representative"):
        picker.other = 0
    with pytest.raises(InputError, match="representative must be between 0 and 3"):
        CorrespondencePicker(mug.images, representative=4)
    with pytest.raises(InputError, match="names sketch 7"):
        picker.set_correspondences({(0, 7): [(1, 1, 1, 1)]})
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(FormatError):
        picker.load(bad)
    assert picker.points == [(1.0, 1.0, 1.0, 1.0)]


def test_register_takes_the_picker_correspondences(mug):
    p = CorrespondencePicker(mug.images[:2])
    gt = mug.correspondences(0, 1)[:2]
    for xi, yi, xj, yj in gt:
        p.add_point(0, xi, yi)
        p.add_point(1, xj, yj)
    assert np.allclose(np.asarray(p.correspondences[(0, 1)]), gt)
    space = ss.register(mug.images[:2], p.correspondences, iterations=1, refine=1)
    assert space.is_user[0].sum() == 2
