"""EmbeddingExplorer: move through the design space and see the sketch there (section 4)."""

import html
import tempfile
import threading
from pathlib import Path

import ipywidgets as widgets
import numpy as np
import traitlets

from .. import io
from .._validate import check_int, check_number
from ..errors import InputError
from ..sketch import embedding_picture
from ._utils import error_html, event_to_display, picture_to_embedding, report_errors, to_png

__all__ = ["EmbeddingExplorer"]


def _fixed_layout(w, h):
    return widgets.Layout(
        width=f"{w}px",
        height=f"{h}px",
        min_width=f"{w}px",
        min_height=f"{h}px",
        object_fit="fill",
        flex="0 0 auto",
        border="0",
        padding="0",
    )


class EmbeddingExplorer(widgets.VBox):
    """The 2D design space beside the sketch interpolated under the pointer.

    The left picture is the embedding of section 4.3: a thumbnail of every
    sketch at its position and the Delaunay triangles between them. Moving
    the pointer over it (or dragging) renders, on the right, the blend of
    the sketches of the triangle under the pointer with their barycentric
    contributions (sections 4.1, 4.2), at the blending non-linearity ``k`` of
    the slider. The per-sketch sliders are the other interface: any mix of
    contributions, renormalised to sum to 1. "single" mode shows only the
    strokes of one sketch, warped to the interpolated shape.

    Frames are throttled to what the kernel can render: pointer positions
    arriving while a frame renders only replace a single pending position,
    which is rendered when that frame is done, so there is never a queue of
    stale frames and the last frame shown is that of the last position.

    Parameters
    ----------
    space : SketchSpace
        A registered space (:func:`sketchsoup_nb.register`).
    k : float
        Initial blending non-linearity, 0 to 5.
    size : int
        Side of the embedding picture in pixels.
    background : bool
        Render in a worker thread (the kernel keeps reading pointer events
        while a frame renders). False renders in the caller's thread, one
        frame per request: for scripts and tests.

    Attributes
    ----------
    frames_rendered : int
        Frames rendered and shown so far.
    last_xy : (2,) float64 or None
        Embedding position of the frame shown (None when it came from the
        sliders).
    last_weights : (N,) float64 or None
        Contributions of the frame shown.
    pointer_xy : (2,) float64 or None
        The latest position received from the pointer.
    frame_png : bytes
        The PNG shown on the right.
    """

    k = traitlets.Float(2.0)
    mode = traitlets.Unicode("blend")
    #: Sketch shown in single mode; -1 for the largest contribution.
    source = traitlets.Int(-1)
    interface = traitlets.Unicode("pointer")

    def __init__(self, space, *, k=2.0, size=480, background=True):
        """Lay out the pictures and controls, wire them, and show the space's centre.

        Parameters are those of the class.

        Raises
        ------
        InputError
            ``size`` or ``k`` is out of range.
        """
        self.space = space
        self.size = check_int(size, "size", low=128, high=2048)
        self.background = bool(background)
        self.frames_rendered = 0
        self.last_xy = None
        self.last_weights = None
        self.pointer_xy = None
        self.marker_xy = None
        self.error = None
        self._transform = None
        self._pending = None
        self._busy = False
        self._lock = threading.Lock()
        self._idle = threading.Event()
        self._idle.set()
        self._callbacks = []
        self._setting_sliders = False
        self._dragging = False

        h, w = space.shape
        self._picture = widgets.Image(format="png", layout=_fixed_layout(self.size, self.size))
        self._picture.add_class("sketchsoup-embedding")
        self._frame = widgets.Image(format="png", layout=_fixed_layout(w, h))
        self._frame.add_class("sketchsoup-frame")
        self._k = widgets.FloatSlider(
            value=check_number(k, "k", low=0, high=5),
            min=0,
            max=5,
            step=0.1,
            description="k",
            continuous_update=True,
        )
        self._mode = widgets.ToggleButtons(
            options=[("blend", "blend"), ("single", "single")], description="mode"
        )
        self._source = widgets.Dropdown(description="source", layout=widgets.Layout(width="220px"))
        self._interface = widgets.ToggleButtons(
            options=["pointer", "sliders"], description="interface"
        )
        self._flip_x = widgets.Button(description="flip x", icon="arrows-h")
        self._flip_y = widgets.Button(description="flip y", icon="arrows-v")
        self._swap = widgets.Button(description="swap axes", icon="exchange")
        self._path = widgets.Text(
            value="sketch.png", description="file:", layout=widgets.Layout(width="260px")
        )
        self._save = widgets.Button(description="save this sketch", icon="save")
        self._upload = widgets.FileUpload(
            accept="image/*", multiple=False, description="add a sketch"
        )
        self._progress = widgets.IntProgress(
            value=0, min=0, max=1, layout=widgets.Layout(visibility="hidden")
        )
        self._status = widgets.HTML()
        self._sliders = widgets.VBox(layout=widgets.Layout(display="none"))

        widgets.link((self._k, "value"), (self, "k"))
        widgets.link((self._mode, "value"), (self, "mode"))
        widgets.link((self._interface, "value"), (self, "interface"))
        self._source.observe(self._on_source, names="value")
        self._flip_x.on_click(lambda _b: self._report(self.flip, 0))
        self._flip_y.on_click(lambda _b: self._report(self.flip, 1))
        self._swap.on_click(lambda _b: self._report(self.swap_axes))
        self._save.on_click(lambda _b: self._report(self.save_png, self._path.value))
        self._upload.observe(self._on_upload, names="value")
        self.observe(self._on_settings, names=["k", "mode", "source"])
        self.observe(self._on_interface, names="interface")

        self._events = []
        try:
            from ipyevents import Event
        except ImportError:
            self._status.value = "<i>install ipyevents to explore with the pointer</i>"
        else:
            # No client-side throttle: every position reaches the kernel at once
            # and only the latest is kept (see pointer_moved).
            ev = Event(
                source=self._picture,
                prevent_default_action=True,
                watched_events=["mousemove", "mousedown", "mouseup", "mouseleave"],
            )
            ev.on_dom_event(self.handle_event)
            self._events.append(ev)

        super().__init__(
            [
                widgets.HBox([self._picture, self._frame]),
                widgets.HBox([self._k, self._mode, self._source]),
                widgets.HBox([self._interface, self._flip_x, self._flip_y, self._swap]),
                self._sliders,
                widgets.HBox([self._path, self._save, self._upload, self._progress]),
                self._status,
            ]
        )
        self._rebuild()
        self.show_at(space.embedding.mean(0))

    # -- rendering -------------------------------------------------------------------------

    def on_frame(self, callback):
        """Call ``callback(explorer)`` after every frame shown (from the render thread)."""
        self._callbacks.append(callback)

    def _request(self, job):
        with self._lock:
            self._pending = job
            if self._busy:
                return
            self._busy = True
            self._idle.clear()
        if self.background:
            threading.Thread(target=self._drain, name="sketchsoup-explorer", daemon=True).start()
        else:
            self._drain()

    def _drain(self):
        # The pending slot holds at most one request; each render takes the
        # latest and frees the slot, so a burst of pointer moves costs one
        # frame after the one in progress.
        while True:
            with self._lock:
                job, self._pending = self._pending, None
                if job is None:
                    self._busy = False
                    self._idle.set()
                    return
            try:
                self._render(*job)
            except Exception as exc:  # shown to the user; the thread must keep draining
                self.error = exc
                self._status.value = error_html(exc)

    def _render(self, xy, weights):
        if weights is None:
            weights = self.space.weights_at(xy)
        source = None if self.source < 0 else self.source
        png = self.space.render_png(weights, k=self.k, mode=self.mode, source=source)
        self._frame.value = png
        self.last_xy = None if xy is None else np.array(xy, np.float64)
        if xy is not None:
            # The marker follows the frame shown: where the pointer was when it was drawn.
            self.marker_xy = self.last_xy
            self._draw_picture()
        self.last_weights = np.asarray(weights, np.float64)
        self.frames_rendered += 1
        for cb in self._callbacks:
            cb(self)

    @property
    def pending(self):
        """The request waiting for the frame in progress (at most one), or None."""
        with self._lock:
            return self._pending

    @property
    def frame_png(self):
        """The PNG bytes of the frame shown."""
        return self._frame.value

    def wait(self, timeout=30.0):
        """Block until every requested frame is shown; return False on timeout."""
        return self._idle.wait(timeout)

    def show_at(self, xy):
        """Render the sketch at embedding position ``xy`` (throttled, see the class)."""
        xy = np.asarray(xy, np.float64).reshape(-1)
        if xy.shape != (2,) or not np.isfinite(xy).all():
            raise InputError(f"xy must be a finite (x, y) position; got {xy.tolist()}")
        self.pointer_xy = xy
        self._request((xy, None))

    def show_weights(self, weights):
        """Render the sketch of contributions ``weights`` (N,), renormalised to sum to 1."""
        w = np.asarray(weights, np.float64)
        if w.shape != (self.space.n,) or not np.isfinite(w).all() or (w < 0).any():
            raise InputError(
                f"weights must be {self.space.n} finite non-negative numbers, one per sketch; "
                f"got {np.asarray(weights).tolist()}"
            )
        if w.sum() <= 0:
            raise InputError("weights are all zero: raise at least one sketch's slider")
        self._request((None, w / w.sum()))

    def pointer_moved(self, px, py):
        """Handle the pointer at pixel ``(px, py)`` of the embedding picture."""
        scale, offset = self._transform
        self.show_at(picture_to_embedding(px, py, (scale, offset)))

    def handle_event(self, event):
        """Handle an ipyevents mouse event on the embedding picture."""
        kind = event.get("type")
        px, py = event_to_display(event, (self.size, self.size))
        if kind == "mousedown":
            self._dragging = True
        elif kind in ("mouseup", "mouseleave"):
            self._dragging = False
        if self.interface != "pointer" or kind == "mouseleave":
            return
        self.pointer_moved(px, py)
        if kind == "mouseup":
            self.marker_xy = self.pointer_xy
            self._draw_picture()

    # -- controls --------------------------------------------------------------------------

    def _report(self, fn, *args):
        """Run a handler for the front end; show what went wrong in the status line."""
        report_errors(self._status, fn, *args)

    def _rerender(self):
        if self.interface == "sliders" and self.last_weights is not None:
            self._request((None, self.last_weights))
        elif self.pointer_xy is not None:
            self._request((self.pointer_xy, None))

    def _on_source(self, change):
        if change["new"] is not None:
            self.source = change["new"]

    @traitlets.validate("source")
    def _valid_source(self, proposal):
        return check_int(proposal["value"], "source", low=-1, high=self.space.n - 1)

    @traitlets.validate("mode")
    def _valid_mode(self, proposal):
        if proposal["value"] not in ("blend", "single"):
            raise InputError(f"mode must be 'blend' or 'single'; got {proposal['value']!r}")
        return proposal["value"]

    @traitlets.validate("interface")
    def _valid_interface(self, proposal):
        if proposal["value"] not in ("pointer", "sliders"):
            raise InputError(
                f"interface must be 'pointer' or 'sliders'; got {proposal['value']!r}"
            )
        return proposal["value"]

    def _on_settings(self, change):
        if change["name"] == "source" and self._source.value != change["new"]:
            self._source.value = change["new"]
        self._rerender()

    def _on_interface(self, change):
        sliders = change["new"] == "sliders"
        self._sliders.layout.display = None if sliders else "none"
        if sliders and self.last_weights is not None:
            self._setting_sliders = True
            for s, v in zip(self._sliders.children, self.last_weights, strict=True):
                s.value = float(v)
            self._setting_sliders = False
        self._rerender()

    def _on_slider(self, _change):
        if not self._setting_sliders and self.interface == "sliders":
            self._report(self.show_weights, [s.value for s in self._sliders.children])

    def _draw_picture(self):
        pic, self._transform = embedding_picture(self.space, size=self.size, marker=self.marker_xy)
        self._picture.value = to_png(pic)

    def _rebuild(self):
        n = self.space.n
        self._source.options = [("largest contribution", -1)] + [
            (f"sketch {i}", i) for i in range(n)
        ]
        if self.source >= n:
            self.source = -1
        self._source.value = self.source
        sliders = []
        for i in range(n):
            s = widgets.FloatSlider(
                value=1.0 / n, min=0, max=1, step=0.01, description=f"sketch {i}"
            )
            s.observe(self._on_slider, names="value")
            sliders.append(s)
        self._sliders.children = sliders
        self._draw_picture()

    def flip(self, axis):
        """Mirror the design space about an axis (0: x, 1: y) and redraw."""
        axis = check_int(axis, "axis", low=0, high=1)
        self.wait()
        self.space.flip(axis)
        self._moved_embedding()

    def swap_axes(self):
        """Exchange the design space's axes and redraw."""
        self.wait()
        self.space.swap_axes()
        self._moved_embedding()

    def _moved_embedding(self):
        self.marker_xy = None
        self._draw_picture()
        self._rerender()

    def save_png(self, path):
        """Write the sketch shown to ``path`` (PNG), to draw over and add back."""
        if self.last_weights is None:
            raise InputError("no sketch is shown yet: move the pointer over the design space")
        if Path(path).suffix.lower() != ".png":
            raise InputError(f"save_png writes PNG files; '{path}' does not end in .png")
        self.wait()
        source = None if self.source < 0 else self.source
        image = self.space.render(self.last_weights, k=self.k, mode=self.mode, source=source)
        io.save_image(path, image)
        self._status.value = f"saved {html.escape(str(path))}"

    def add_sketch(self, image, correspondences=None):
        """Register a new drawing into the space (:meth:`SketchSpace.add_sketch`) and redraw.

        Returns
        -------
        int
            The new sketch's index.
        """
        self.wait()
        bar = self._progress
        bar.layout.visibility = "visible"

        def progress(done, total):
            bar.max, bar.value = max(int(total), 1), int(done)

        try:
            new = self.space.add_sketch(image, correspondences, progress=progress)
        finally:
            bar.layout.visibility = "hidden"
        self.marker_xy = self.space.embedding[new]
        self._rebuild()
        self.show_at(self.space.embedding[new])
        self._status.value = f"added sketch {new}"
        return new

    def _on_upload(self, change):
        files = change["new"]
        if not files:
            return
        item = files[0]
        suffix = Path(item["name"]).suffix or ".png"
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"upload{suffix}"
            path.write_bytes(bytes(item["content"]))
            self._report(self.add_sketch, path)
        self._upload.value = ()
