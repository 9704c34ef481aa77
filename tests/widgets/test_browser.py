"""CollectionBrowser: clicks on the grid, roles, and the sequences its buttons find."""

import pytest

from sketchsoup_nb.errors import InputError
from sketchsoup_nb.widgets import CollectionBrowser, MorphPlayer
from sketchsoup_nb.widgets._browser import ROLE_COLOURS
from sketchsoup_nb.widgets._utils import GRID_GAP as GAP
from sketchsoup_nb.widgets._utils import GRID_LABEL as LABEL
from sketchsoup_nb.widgets._utils import grid_cell_at


def _centre(browser, image_id):
    """The grid pixel at the centre of ``image_id``'s thumbnail (on its page)."""
    k = browser.coll.ids.index(image_id) % (browser.columns * browser.rows)
    r, c = divmod(k, browser.columns)
    return (
        GAP + c * (browser.cell + GAP) + browser.cell // 2,
        GAP + r * (browser.cell + LABEL + GAP) + browser.cell // 2,
    )


def test_grid_cell_at_maps_cells_and_rejects_gaps():
    kw = dict(columns=3, rows=2, cell=50, gap=6, label=14)
    assert grid_cell_at(6, 6, **kw) == (0, 0)
    assert grid_cell_at(6 + 56 + 49, 6 + 70 + 63, **kw) == (1, 1)
    assert grid_cell_at(3, 10, **kw) is None  # left margin
    assert grid_cell_at(6 + 52, 10, **kw) is None  # gap between columns
    assert grid_cell_at(6 + 3 * 56, 10, **kw) is None  # right of the grid
    assert grid_cell_at(10, 6 + 2 * 70, **kw) is None  # below the last row


def test_clicks_set_roles_and_are_drawn(fish):
    data, coll = fish
    b = CollectionBrowser(coll, columns=5, rows=2, cell=64)
    seen = []
    b.on_change(lambda w: seen.append((w.source, w.target, list(w.anchors))))
    assert b.pages == 3  # 24 images, 10 a page
    a, t, x = coll.ids[1], coll.ids[7], coll.ids[3]
    for role, image_id in (("source", a), ("target", t), ("anchor", x)):
        b.role = role
        px, py = _centre(b, image_id)
        b.handle_event({"type": "click", "relativeX": px, "relativeY": py})
    assert (b.source, b.target, b.anchors) == (a, t, [x])
    assert seen == [(a, None, []), (a, t, []), (a, t, [x])]
    pic = b.grid_picture()
    for role, image_id in (("source", a), ("target", t), ("anchor", x)):
        px, py = _centre(b, image_id)
        # The outline 2 px outside the thumbnail's top edge has the role's colour.
        assert tuple(pic[py - b.cell // 2 - 2, px]) == ROLE_COLOURS[role]
    b.handle_event({"type": "click", "relativeX": px, "relativeY": py})
    assert b.anchors == []  # a second click toggles the anchor off
    b.page = 2
    px, py = _centre(b, coll.ids[21])
    b.select(b.id_at(px, py), "anchor")
    assert b.anchors == [coll.ids[21]]
    assert b.id_at(*_centre(b, coll.ids[1])) == coll.ids[21]  # same cell, other page
    b.page = 2
    assert b.id_at(GAP + 4 * (b.cell + GAP) + 5, GAP + 5) is None  # past the last image


def test_path_tour_explore_and_morph(fish):
    data, coll = fish
    lo, hi = data.extremes()
    b = CollectionBrowser(coll, columns=6, rows=4, cell=48, k=6, length=10)
    with pytest.raises(InputError, match="source and a target"):
        b.find_path()
    b._report(b.find_path)
    assert "source and a target" in b._status.value
    assert b._bar.layout.visibility == "hidden"
    b.select(lo, "source")
    b.select(hi, "target")
    ids = b.find_path()
    assert coll.graph is not None and ids[0] == lo and ids[-1] == hi
    assert data.kendall_tau(ids) >= 0.9
    assert b.ids == ids and b._strip.layout.display == "block"
    assert f"{len(ids)} images" in b._status.value
    mid = ids[len(ids) // 2]
    b.select(mid, "anchor")
    assert mid in b.find_tour()
    roam = b.explore()
    assert roam[0] == lo and len(set(roam)) == len(roam) == b._length.value
    b.ids = ids[:3]
    player = b.make_morph(steps=2)
    assert isinstance(player, MorphPlayer) and b._player_box.children == (player,)
    assert len(player.frames) == 5 and b.sequence.names == ids[:3]
    b.clear()
    assert (b.source, b.target, b.anchors, b.ids, b.player) == (None, None, [], [], None)
    with pytest.raises(InputError, match="find a path"):
        b.make_morph()


def test_bad_arguments_name_themselves(fish):
    _, coll = fish
    with pytest.raises(InputError, match="coll must be a Collection"):
        CollectionBrowser([1, 2, 3])
    b = CollectionBrowser(coll)
    with pytest.raises(InputError, match="not an image of the collection"):
        b.select("no_such_image", "source")
    with pytest.raises(InputError, match="role must be one of"):
        b.select(coll.ids[0], "middle")
    with pytest.raises(InputError, match="page"):
        b.page = 5
