"""MorphPlayer: the data-driven morph through a Sequence, played inline (section 7.1)."""

import html

import ipywidgets as widgets
import traitlets

from .._progress import Progress
from .._validate import check_int
from ..collection import texture_anchors
from ..errors import InputError
from ._flipbook import FlipBook
from ._utils import WidgetBar, show_png, strip_picture, thumbnail

__all__ = ["MorphPlayer"]

#: Side of a thumbnail in the strip of the sequence's images, and the width of
#: the frame around each (coloured around the image nearest the frame shown).
STRIP_THUMB, STRIP_BORDER = 72, 3


def _texture_options(n):
    options = [("every image (N-step morph)", "all"), ("the two ends (direct morph)", "ends")]
    options += [(f"{m} evenly chosen images", m) for m in range(3, n)]
    return options


class MorphPlayer(widgets.VBox):
    """Play the morph through a :class:`~sketchsoup_nb.Sequence`, and export it.

    Above the player: whose textures are carried (every image, the two ends,
    or that many evenly chosen), frames per consecutive pair, and a strip of
    the sequence's images with the one nearest the frame shown outlined.
    Changing either setting renders the morph again (with a progress bar);
    the player itself is a :class:`FlipBook` (play/pause, speed, loop, frame
    slider, GIF/MP4 export, :meth:`to_html`).

    Parameters
    ----------
    sequence : Sequence
        For example ``coll.sequence(ids)``.
    steps : int
        Frames per consecutive pair, 1 to 60.
    textures : "all", "ends" or int
        As in :meth:`Sequence.frames`.
    fps : float
        Playback speed, 0.5 to 60.

    Attributes
    ----------
    book : FlipBook
        The player of the frames rendered last.
    renders : int
        How many times the morph was rendered.

    Examples
    --------
    >>> import sketchsoup_nb as ss  # doctest: +SKIP
    >>> MorphPlayer(coll.sequence(coll.smooth_path("a", "b")), textures="ends")  # doctest: +SKIP
    """

    steps = traitlets.Int(8)
    textures = traitlets.Union([traitlets.Unicode(), traitlets.Int()], default_value="all")

    def __init__(self, sequence, *, steps=8, textures="all", fps=12):
        if not hasattr(sequence, "iter_frames") or not hasattr(sequence, "names"):
            raise InputError(
                f"sequence must be a Sequence (coll.sequence(ids)), got {type(sequence).__name__}"
            )
        self.sequence = sequence
        self.renders = 0
        n = len(sequence)
        texture_anchors(textures, n)  # raises InputError naming the bad value
        if not isinstance(textures, str):
            textures = {2: "ends", n: "all"}.get(int(textures), int(textures))
        self._busy = False
        self._textures = widgets.Dropdown(
            options=_texture_options(n),
            value=textures,
            description="textures",
            layout=widgets.Layout(width="360px"),
        )
        self._steps = widgets.IntSlider(
            value=check_int(steps, "steps", low=1, high=60),
            min=1,
            max=60,
            description="steps",
            continuous_update=False,
        )
        self._bar = widgets.IntProgress(
            value=0, min=0, max=1, layout=widgets.Layout(visibility="hidden")
        )
        self._status = widgets.HTML()
        self._strip = widgets.Image(format="png")
        self._strip.add_class("sketchsoup-morph-strip")
        self._thumbs = [thumbnail(im, STRIP_THUMB) for im in sequence.images]
        with self.hold_trait_notifications():
            self.steps = self._steps.value
            self.textures = textures
        self.book = FlipBook(self._render_frames(), fps=fps, path="morph.gif")
        self.book.add_class("sketchsoup-morph-player")
        self.book.observe(lambda _c: self._draw_strip(), names="frame")
        widgets.link((self._textures, "value"), (self, "textures"))
        widgets.link((self._steps, "value"), (self, "steps"))
        self._draw_strip()
        super().__init__(
            [
                widgets.HTML(
                    f"<b>morph through {n} images</b>: "
                    + html.escape(" → ".join(map(str, sequence.names)))
                ),
                widgets.HBox([self._textures, self._steps, self._bar]),
                self._strip,
                self.book,
                self._status,
            ]
        )

    # ------------------------------------------------------------------ handlers

    @traitlets.validate("steps")
    def _valid_steps(self, proposal):
        return check_int(proposal["value"], "steps", low=1, high=60)

    @traitlets.validate("textures")
    def _valid_textures(self, proposal):
        texture_anchors(proposal["value"], len(self.sequence))
        return proposal["value"]

    @traitlets.observe("steps", "textures")
    def _on_settings(self, _change):
        if hasattr(self, "book"):
            self.render()

    def render(self):
        """Render the morph with the current settings and show it from frame 0."""
        self.book.set_frames(self._render_frames())
        self._draw_strip()

    def _render_frames(self):
        n, steps = len(self.sequence), self.steps
        total = (n - 1) * steps + 1
        self._bar.layout.visibility = "visible"
        bar = Progress(WidgetBar(self._bar), total, "morph")
        frames = []
        try:
            for frame in self.sequence.iter_frames(steps=steps, textures=self.textures):
                frames.append(frame)
                bar.step()
        finally:
            bar.close()
            self._bar.layout.visibility = "hidden"
        self.renders += 1
        self._status.value = (
            f"{len(frames)} frames, {steps} per pair; textures: {html.escape(str(self.textures))}"
        )
        return frames

    @property
    def frames(self):
        """The frames shown (list of (H, W, 3) uint8)."""
        return self.book.frames

    @property
    def image_index(self):
        """Index of the sequence image nearest the frame shown."""
        return min(len(self.sequence) - 1, int(round(self.book.frame / self.steps)))

    def _draw_strip(self):
        picture = strip_picture(self._thumbs, border=STRIP_BORDER, selected=self.image_index)
        show_png(self._strip, picture)

    def save(self, path):
        """Write the frames shown as ``.gif``, ``.mp4`` or ``.html``; see :meth:`FlipBook.save`."""
        return self.book.save(path)

    def to_html(self, *, full=False):
        """The frames as a player that needs no kernel; see :meth:`FlipBook.to_html`."""
        return self.book.to_html(full=full)
