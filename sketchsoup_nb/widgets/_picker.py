"""CorrespondencePicker: click matching points on two sketches (paper section 3.5)."""

import copy

import ipywidgets as widgets
import traitlets

from .. import io
from .._validate import check_int
from ..errors import InputError
from ._utils import (
    check_position,
    display_to_image,
    draw_marks,
    event_to_display,
    pair_colour,
    report_errors,
    to_png,
)

__all__ = ["CorrespondencePicker"]


def _image_widget(png, size):
    w, h = size
    # Laid out at exactly the PNG's size and never shrunk by the flex box, so
    # a CSS pixel is a PNG pixel (see _utils: no object_fit scaling).
    layout = widgets.Layout(
        width=f"{w}px",
        height=f"{h}px",
        min_width=f"{w}px",
        min_height=f"{h}px",
        max_width="none",
        object_fit="fill",
        flex="0 0 auto",
        border="0",
        padding="0",
    )
    return widgets.Image(value=png, format="png", layout=layout)


class CorrespondencePicker(widgets.VBox):
    """Click a point on one sketch and its partner on the other.

    The representative sketch is shown on the left, another one (chosen with
    the dropdown) on the right. A click on either starts a correspondence
    (a hollow ring); a click on the other sketch completes it, and the pair
    of points is numbered and drawn in the pair's colour on both. Drag a
    point to move it; "delete" removes the selected correspondence; "undo"
    reverts the last change. A few such correspondences per pair guide the
    automatic registration where it would go wrong (section 3.5).

    Undo and delete act on the pair shown only: each pair keeps its own
    history, so undo never changes a pair you cannot see (a load is undone
    pair by pair, as each is shown). Showing another sketch beside the
    representative cancels a point still waiting for its partner, and the
    selection.

    Parameters
    ----------
    sketches : folder, list of paths or list of arrays
        As :func:`sketchsoup_nb.load_sketches` takes them.
    representative : int
        The sketch shown on the left.
    other : int, optional
        The sketch shown on the right (default: the first other one).
    zoom : int
        Display pixels per image pixel (1 to 8), for precise clicks.
    correspondences : dict or path, optional
        Correspondences to start from, as :attr:`correspondences` returns
        them or a JSON file written by :meth:`save`.
    radius : int
        Radius of a point mark in display pixels; a press that close to a
        point grabs it.

    Attributes
    ----------
    sketches : list of float32 (H, W)
    correspondences : dict
        ``{(i, j): [(x_i, y_i, x_j, y_j), ...]}`` with ``i < j``, in image
        pixels, as :func:`sketchsoup_nb.register` takes it.
    pending : tuple or None
        ``(sketch, x, y)`` of a point waiting for its partner, always on one
        of the two sketches shown.

    Examples
    --------
    >>> import sketchsoup_nb as ss
    >>> from sketchsoup_nb.widgets import CorrespondencePicker
    >>> data = ss.datasets.synthetic_sketches("mug", views=3, size=128)
    >>> picker = CorrespondencePicker(data.images)
    >>> picker.add_point(0, 10, 20)
    >>> picker.add_point(1, 12.5, 21)
    0
    >>> picker.correspondences
    {(0, 1): [(10.0, 20.0, 12.5, 21.0)]}
    """

    other = traitlets.Int()
    zoom = traitlets.Int(1)
    #: Index of the selected correspondence of the pair shown, -1 for none.
    selected = traitlets.Int(-1)

    def __init__(
        self, sketches, representative=0, *, other=None, zoom=1, correspondences=None, radius=6
    ):
        self.sketches = list(io.load_sketches(sketches))
        n = len(self.sketches)
        self.shape = self.sketches[0].shape
        self.representative = check_int(representative, "representative", low=0, high=n - 1)
        if other is None:
            other = 1 if self.representative == 0 else 0
        other = self._check_other(other)
        self.radius = check_int(radius, "radius", low=1, high=100)
        self._points = {}
        self.pending = None
        # Per pair: what to go back to, (rows, pending, selected), last on top.
        self._history = {}
        self._drag = None
        self._press = None
        self._callbacks = []

        self._dropdown = widgets.Dropdown(
            options=[(f"sketch {s}", s) for s in range(n) if s != self.representative],
            value=other,
            description="beside:",
            layout=widgets.Layout(width="180px"),
        )
        self._zoom = widgets.Dropdown(
            options=[(f"{z}x", z) for z in (1, 2, 3, 4, 6, 8)],
            value=check_int(zoom, "zoom", low=1, high=8),
            description="zoom:",
            layout=widgets.Layout(width="140px"),
        )
        self._delete = widgets.Button(
            description="delete", icon="trash", tooltip="Delete the selected correspondence"
        )
        self._undo = widgets.Button(description="undo", icon="undo")
        self._path = widgets.Text(
            value="correspondences.json", description="file:", layout=widgets.Layout(width="320px")
        )
        self._save = widgets.Button(description="save", icon="save")
        self._load = widgets.Button(description="load", icon="folder-open")
        self._status = widgets.HTML()
        self._images = []
        self._boxes = []
        for _side in range(2):
            img = _image_widget(b"", (1, 1))
            box = widgets.Box(
                [img],
                layout=widgets.Layout(
                    max_width="560px", max_height="560px", overflow="auto", border="1px solid #ccc"
                ),
            )
            self._images.append(img)
            self._boxes.append(box)
        self._add_classes()
        self._events = []
        self._connect_events()

        super().__init__(
            [
                widgets.HBox([self._dropdown, self._zoom, self._delete, self._undo]),
                widgets.HBox(self._boxes),
                self._status,
                widgets.HBox([self._path, self._save, self._load]),
            ]
        )
        self.set_trait("other", other)
        self.set_trait("zoom", self._zoom.value)
        widgets.link((self._dropdown, "value"), (self, "other"))
        widgets.link((self._zoom, "value"), (self, "zoom"))
        self._delete.on_click(lambda _b: self._report(self.remove_selected))
        self._undo.on_click(lambda _b: self._report(self._undo_clicked))
        self._save.on_click(lambda _b: self._report(self.save, self._path.value))
        self._load.on_click(lambda _b: self._report(self.load, self._path.value))
        self.observe(self._on_view_change, names=["other", "zoom", "selected"])
        if correspondences is not None:
            self.set_correspondences(correspondences, undoable=False)
        self._redraw()

    def _add_classes(self):
        """CSS classes by which a page (and the browser tests) finds the parts."""
        parts = {
            "left": self._images[0],
            "right": self._images[1],
            "other": self._dropdown,
            "undo": self._undo,
            "delete": self._delete,
            "status": self._status,
        }
        for name, widget in parts.items():
            widget.add_class(f"sketchsoup-picker-{name}")

    # -- events ----------------------------------------------------------------------------

    def _connect_events(self):
        try:
            from ipyevents import Event
        except ImportError:  # the picker still works through its methods and buttons
            self._status.value = "<i>install ipyevents to click on the sketches</i>"
            return
        for side, img in enumerate(self._images):
            press = Event(
                source=img,
                watched_events=["mousedown", "mouseup", "mouseleave"],
                prevent_default_action=True,
            )
            # Moves only matter while dragging; 25 ms keeps the kernel ahead of them.
            move = Event(
                source=img,
                watched_events=["mousemove"],
                prevent_default_action=True,
                throttle_or_debounce="throttle",
                wait=25,
            )
            for ev in (press, move):
                ev.on_dom_event(
                    lambda event, side=side: self._report(self.handle_event, side, event)
                )
            self._events += [press, move]

    def _report(self, fn, *args):
        """Run a handler for the front end; show what went wrong in the status line."""
        report_errors(self._status, fn, *args)

    def handle_event(self, side, event):
        """Handle an ipyevents mouse event on the left (0) or right (1) image.

        A press near a point of this sketch grabs it (moves drag it, the
        release drops it); a press and release elsewhere adds a point where
        the press was.
        """
        sketch = self.representative if side == 0 else self.other
        w, h = self.shape[1] * self.zoom, self.shape[0] * self.zoom
        px, py = event_to_display(event, (w, h))
        x, y = display_to_image(px, py, zoom=self.zoom, shape=self.shape)
        kind = event.get("type")
        if kind == "mousedown":
            hit = self.point_at(sketch, x, y)
            if hit is not None:
                self.begin_drag(sketch, hit)
            else:
                self._press = (sketch, x, y)
        elif kind == "mousemove":
            if self._drag is not None and self._drag[0] == sketch:
                self.move_point(sketch, self._drag[1], x, y)
        elif kind in ("mouseup", "mouseleave"):
            if self._drag is not None:
                if kind == "mouseup" and self._drag[0] == sketch:
                    self.move_point(sketch, self._drag[1], x, y)
                self.end_drag()
            elif kind == "mouseup" and self._press is not None and self._press[0] == sketch:
                self.add_point(*self._press)
            self._press = None

    # -- state -----------------------------------------------------------------------------

    def _check_other(self, other):
        other = check_int(other, "other", low=0, high=len(self.sketches) - 1)
        if other == self.representative:
            raise InputError(
                f"other must differ from the representative sketch {self.representative}"
            )
        return other

    @traitlets.validate("other")
    def _valid_other(self, proposal):
        return self._check_other(proposal["value"])

    @property
    def pair(self):
        """The pair shown, ``(i, j)`` with ``i < j``."""
        return tuple(sorted((self.representative, self.other)))

    def _columns(self, sketch):
        return slice(0, 2) if sketch == self.pair[0] else slice(2, 4)

    def _check_sketch(self, sketch):
        sketch = check_int(sketch, "sketch", low=0, high=len(self.sketches) - 1)
        if sketch not in (self.representative, self.other):
            raise InputError(
                f"sketch {sketch} is not shown: points go on the representative sketch "
                f"{self.representative} or on sketch {self.other} beside it (set .other to "
                "show another)"
            )
        return sketch

    def _check_index(self, index):
        rows = self._points.get(self.pair, [])
        if not rows:
            raise InputError(f"the pair {self.pair} has no correspondences yet")
        index = check_int(index, "index", low=-len(rows), high=len(rows) - 1)
        return index % len(rows)

    def _snapshot(self):
        """Remember the pair shown as it is now, for :meth:`undo`."""
        rows = copy.deepcopy(self._points.get(self.pair, []))
        self._history.setdefault(self.pair, []).append((rows, self.pending, self.selected))

    def _changed(self):
        self._redraw()
        for cb in self._callbacks:
            cb(self)

    def on_change(self, callback):
        """Call ``callback(picker)`` after every change of the points."""
        self._callbacks.append(callback)

    @property
    def correspondences(self):
        """``{(i, j): [(x_i, y_i, x_j, y_j), ...]}`` of every pair with points (i < j)."""
        items = sorted(self._points.items())
        return {key: [tuple(r) for r in rows] for key, rows in items if rows}

    @property
    def points(self):
        """Correspondences of the pair shown, as :attr:`correspondences` gives them."""
        return [tuple(r) for r in self._points.get(self.pair, [])]

    def add_point(self, sketch, x, y):
        """Add a point on ``sketch`` at image position ``(x, y)``.

        The first point of a correspondence waits as :attr:`pending`; the
        next point on the other sketch of the pair shown completes it. A
        second click on the same sketch moves the waiting point.

        Returns
        -------
        int or None
            The index of the completed correspondence within the pair, or
            None while the point waits for its partner.

        Raises
        ------
        InputError
            ``sketch`` is not one of the two shown, or the point lies off it.
        """
        sketch = self._check_sketch(sketch)
        x, y = check_position(x, y, self.shape, "point")
        self._snapshot()
        if self.pending is None or self.pending[0] == sketch:
            self.pending = (sketch, x, y)
            self.set_trait("selected", -1)
            self._changed()
            return None
        other, ox, oy = self.pending
        row = [0.0] * 4
        row[self._columns(sketch)] = [x, y]
        row[self._columns(other)] = [ox, oy]
        rows = self._points.setdefault(self.pair, [])
        rows.append(row)
        self.pending = None
        self.set_trait("selected", len(rows) - 1)
        self._changed()
        return len(rows) - 1

    def begin_drag(self, sketch, index):
        """Grab point ``index`` of ``sketch``: the moves until :meth:`end_drag` undo as one."""
        sketch = self._check_sketch(sketch)
        index = self._check_index(index)
        self._snapshot()
        self._drag = (sketch, index)
        self.set_trait("selected", index)

    def end_drag(self):
        """Drop the point being dragged."""
        self._drag = None

    def move_point(self, sketch, index, x, y):
        """Move the end on ``sketch`` of correspondence ``index`` (pair shown) to ``(x, y)``."""
        sketch = self._check_sketch(sketch)
        index = self._check_index(index)
        x, y = check_position(x, y, self.shape, "point")
        if self._drag != (sketch, index):
            self._snapshot()
        self._points[self.pair][index][self._columns(sketch)] = [x, y]
        self.set_trait("selected", index)
        self._changed()

    def remove_point(self, index):
        """Delete correspondence ``index`` of the pair shown (both of its points)."""
        index = self._check_index(index)
        self._snapshot()
        del self._points[self.pair][index]
        self.set_trait("selected", -1)
        self._changed()

    def remove_selected(self):
        """Delete the selected correspondence of the pair shown, or the waiting point."""
        if self.pending is not None:
            self._snapshot()
            self.pending = None
            self._changed()
        elif self.selected >= 0:
            self.remove_point(self.selected)
        else:
            raise InputError("nothing is selected: click a point first")

    def undo(self):
        """Revert the last change of the pair shown; False when it has nothing to undo.

        Other pairs keep their points whatever was done to them last. A step
        that changes nothing any more (a waiting point that a switch of the
        sketch beside already cancelled) is passed over.
        """
        stack = self._history.get(self.pair, [])
        now = (self._points.get(self.pair, []), self.pending)
        while stack:
            rows, pending, selected = stack.pop()
            if (rows, pending) != now:
                break
        else:
            return False
        if rows:
            self._points[self.pair] = rows
        else:
            self._points.pop(self.pair, None)
        self.pending = pending
        self._drag = None
        self._press = None
        self.set_trait("selected", selected)
        self._changed()
        return True

    def _undo_clicked(self):
        if not self.undo():
            i, j = self.pair
            self._status.value = f"nothing to undo on sketches {i} and {j}"

    def point_at(self, sketch, x, y):
        """Index of the correspondence whose end on ``sketch`` is under ``(x, y)``, or None."""
        cols = self._columns(sketch)
        best, reach = None, (self.radius + 1) / self.zoom
        for k, row in enumerate(self._points.get(self.pair, [])):
            px, py = row[cols]
            d = ((px - x) ** 2 + (py - y) ** 2) ** 0.5
            if d <= reach:
                best, reach = k, d
        return best

    def set_correspondences(self, correspondences, *, undoable=True):
        """Replace every correspondence (a dict like :attr:`correspondences`, or a JSON path).

        With ``undoable``, each pair it changes can be taken back by
        :meth:`undo` while that pair is shown.
        """
        from ..sketch import check_correspondences

        checked = check_correspondences(correspondences, len(self.sketches), self.shape)
        points = {}
        for (i, j), rows in checked.items():
            key = (min(i, j), max(i, j))
            for xi, yi, xj, yj in rows.tolist():
                row = [xi, yi, xj, yj] if i < j else [xj, yj, xi, yi]
                points.setdefault(key, []).append(row)
        if undoable:
            for key in set(self._points) | set(points):
                old = self._points.get(key, [])
                if old != points.get(key, []):
                    shown = key == self.pair
                    entry = (copy.deepcopy(old), self.pending if shown else None, -1)
                    self._history.setdefault(key, []).append(entry)
        self._points = points
        self.pending = None
        self.set_trait("selected", -1)
        self._changed()

    def save(self, path):
        """Write :attr:`correspondences` to a JSON file (via ``io.save_correspondences``).

        The file is what :func:`sketchsoup_nb.register` and :meth:`load` read.
        """
        io.save_correspondences(path, self.correspondences)
        self._status.value = f"saved {sum(map(len, self._points.values()))} correspondences"

    def load(self, path):
        """Replace the correspondences with those of a JSON file written by :meth:`save`."""
        self.set_correspondences(io.load_correspondences(path))

    # -- display ---------------------------------------------------------------------------

    def _on_view_change(self, change):
        if change["name"] == "other":
            # The waiting point's partner, a press and a drag belong to the pair
            # that was shown; the selection indexes its rows.
            self.pending = None
            self._drag = None
            self._press = None
            self.set_trait("selected", -1)
        self._redraw()

    def marks(self, sketch):
        """The marks drawn on ``sketch``: ``(x, y, label, colour, style)`` per point."""
        cols = self._columns(sketch)
        out = []
        for k, row in enumerate(self._points.get(self.pair, [])):
            x, y = row[cols]
            style = "selected" if k == self.selected else "point"
            out.append((x, y, str(k + 1), pair_colour(k), style))
        if self.pending is not None and self.pending[0] == sketch:
            k = len(self._points.get(self.pair, []))
            out.append((self.pending[1], self.pending[2], "", pair_colour(k), "pending"))
        return out

    def _redraw(self):
        size = (self.shape[1] * self.zoom, self.shape[0] * self.zoom)
        for img, sketch in zip(self._images, (self.representative, self.other), strict=True):
            pic = draw_marks(
                self.sketches[sketch], self.marks(sketch), zoom=self.zoom, radius=self.radius
            )
            img.value = to_png(pic)
            for attr, v in (("width", size[0]), ("height", size[1])):
                setattr(img.layout, attr, f"{v}px")
                setattr(img.layout, "min_" + attr, f"{v}px")
        n = len(self._points.get(self.pair, []))
        if self.pending is not None:
            waiting = self.other if self.pending[0] == self.representative else self.representative
            self._status.value = f"now click its partner on sketch {waiting}"
        else:
            self._status.value = (
                f"sketch {self.representative} (left) and sketch {self.other} (right): "
                f"{n} correspondence{'s' * (n != 1)}; click a point on one, then its partner "
                "on the other; drag a point to move it"
            )
