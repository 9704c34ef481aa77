"""FlipBook: play a list of frames inline, export it, or as a page that needs no kernel."""

import html
import json
import uuid
from pathlib import Path

import ipywidgets as widgets
import numpy as np
import traitlets

from .. import io
from .._validate import check_number
from ..errors import InputError
from ._utils import check_picture, png_data_url, report_errors, to_png

__all__ = ["FlipBook"]

_PLAYER_JS = """
(function () {
  var root = document.getElementById(%(id)s);
  var frames = %(frames)s;
  var n = frames.length, i = 0, timer = null;
  var img = root.querySelector("img"), play = root.querySelector(".ss-play");
  var slider = root.querySelector(".ss-frame"), fps = root.querySelector(".ss-fps");
  var loop = root.querySelector(".ss-loop"), label = root.querySelector(".ss-label");
  function show(k) {
    i = k; img.src = frames[k]; slider.value = k; label.textContent = (k + 1) + " / " + n;
    root.dataset.frame = k;
  }
  function stop() { clearInterval(timer); timer = null; play.textContent = "play"; }
  function tick() {
    if (i + 1 < n) show(i + 1); else if (loop.checked) show(0); else stop();
  }
  function start() {
    stop(); if (!loop.checked && i + 1 >= n) show(0);
    timer = setInterval(tick, 1000 / Math.max(0.1, +fps.value)); play.textContent = "pause";
  }
  play.onclick = function () { if (timer) stop(); else start(); };
  slider.oninput = function () { show(+slider.value); };
  fps.oninput = function () { if (timer) start(); };
  show(0);
})();
"""


def _check_frames(frames):
    """``frames`` as a list of uint8 images of one size, and their PNGs."""
    if isinstance(frames, np.ndarray) and frames.ndim == 2:
        raise InputError("frames must be a sequence of images, got a single 2-D array")
    try:
        frames = list(frames)
    except TypeError:
        raise InputError(
            f"frames must be a sequence of images, got {type(frames).__name__}"
        ) from None
    if not frames:
        raise InputError("frames is empty: a flip-book needs at least one frame")
    frames = [check_picture(f, f"frames[{k}]") for k, f in enumerate(frames)]
    shape = frames[0].shape
    for k, f in enumerate(frames):
        if f.shape != shape:
            raise InputError(
                f"frames[{k}] has shape {f.shape} but frames[0] has {shape}: all frames "
                "must be of one size"
            )
    return frames, [to_png(f) for f in frames]


class FlipBook(widgets.VBox):
    """Play frames inline: play/pause, speed, loop, a frame slider, GIF/MP4 export.

    Playback runs in the browser (``ipywidgets.Play``); the kernel only swaps
    the PNG of the frame shown. :meth:`to_html` gives a player that needs no
    kernel at all.

    Parameters
    ----------
    frames : sequence of arrays
        Grey (H, W) or RGB (H, W, 3), uint8 or float in [0, 1], all of one
        size (e.g. ``list(space.tour(8))``).
    fps : float
        Frames per second, 0.5 to 60.
    loop : bool
        Start again after the last frame.
    path : str
        The file name the export box starts with (``.gif``, ``.mp4`` or ``.html``).

    Examples
    --------
    >>> import numpy as np
    >>> from sketchsoup_nb.widgets import FlipBook
    >>> book = FlipBook([np.full((8, 8), v, np.uint8) for v in (0, 128, 255)], fps=6)
    >>> book.frame = 2
    >>> book.n
    3
    """

    frame = traitlets.Int(0)
    fps = traitlets.Float(12.0)
    loop = traitlets.Bool(True)

    def __init__(self, frames, fps=12, *, loop=True, path="flipbook.gif"):
        self.frames, self.pngs = _check_frames(frames)
        shape = self.frames[0].shape
        fps = check_number(fps, "fps", low=0.5, high=60)
        h, w = shape[:2]
        n = len(self.frames)

        self._image = widgets.Image(
            value=self.pngs[0],
            format="png",
            layout=widgets.Layout(width=f"{w}px", height=f"{h}px", object_fit="fill"),
        )
        self._image.add_class("sketchsoup-flipbook-frame")
        self._play = widgets.Play(
            value=0,
            min=0,
            max=n - 1,
            interval=round(1000 / fps),
            repeat=bool(loop),
            show_repeat=False,
        )
        self._play.add_class("sketchsoup-flipbook-play")
        self._slider = widgets.IntSlider(value=0, min=0, max=n - 1, description="frame")
        self._fps = widgets.FloatSlider(value=fps, min=0.5, max=60, step=0.5, description="fps")
        self._loop = widgets.Checkbox(value=bool(loop), description="loop", indent=False)
        self._path = widgets.Text(
            value=str(path), description="file:", layout=widgets.Layout(width="260px")
        )
        self._export = widgets.Button(
            description="export", icon="download", tooltip="Write a .gif or .mp4"
        )
        self._status = widgets.HTML()
        # Play and slider move together in the browser; the kernel follows the slider.
        widgets.jslink((self._play, "value"), (self._slider, "value"))
        widgets.link((self._slider, "value"), (self, "frame"))
        widgets.link((self._fps, "value"), (self, "fps"))
        widgets.link((self._loop, "value"), (self, "loop"))
        widgets.link((self._loop, "value"), (self._play, "repeat"))
        self._export.on_click(lambda _b: report_errors(self._status, self.save, self._path.value))
        super().__init__(
            [
                self._image,
                widgets.HBox([self._play, self._slider, self._fps, self._loop]),
                widgets.HBox([self._path, self._export]),
                self._status,
            ]
        )
        self.frame = 0

    def set_frames(self, frames):
        """Show other frames (of any one size) in this player, from frame 0."""
        frames, pngs = _check_frames(frames)
        h, w = frames[0].shape[:2]
        self._play.playing = False
        self.frame = 0
        self._play.value = 0
        self.frames, self.pngs = frames, pngs
        self._play.max = self._slider.max = len(frames) - 1
        self._image.layout.width, self._image.layout.height = f"{w}px", f"{h}px"
        self._image.value = pngs[0]

    @property
    def n(self):
        """Number of frames."""
        return len(self.frames)

    @traitlets.validate("frame")
    def _valid_frame(self, proposal):
        k = proposal["value"]
        if not 0 <= k < self.n:
            raise InputError(f"frame must be between 0 and {self.n - 1}, got {k}")
        return k

    @traitlets.validate("fps")
    def _valid_fps(self, proposal):
        return check_number(proposal["value"], "fps", low=0.5, high=60)

    @traitlets.observe("frame")
    def _show(self, change):
        self._image.value = self.pngs[change["new"]]

    @traitlets.observe("fps")
    def _speed(self, change):
        self._play.interval = round(1000 / change["new"])

    @property
    def playing(self):
        """Whether the browser is playing (``ipywidgets.Play.playing``)."""
        return self._play.playing

    def save(self, path):
        """Write the frames as ``.gif`` or ``.mp4`` at the current fps and loop setting.

        Returns
        -------
        int
            The number of frames written.
        """
        if Path(path).suffix.lower() == ".html":
            Path(path).write_text(self.to_html(full=True))
            count = self.n
        else:
            count = io.save_animation(self.frames, path, fps=self.fps, loop=self.loop)
        self._status.value = f"wrote {count} frames to {html.escape(str(path))}"
        return count

    def to_html(self, *, full=False):
        """A player in plain HTML and JavaScript, with every frame inlined as base64 PNG.

        It plays without a kernel (in a notebook's saved output, an e-mail, a
        web page): play/pause, a frame slider, speed and loop.

        Parameters
        ----------
        full : bool
            A whole HTML document rather than a fragment to embed.

        Returns
        -------
        str
        """
        pid = "sketchsoup-flipbook-" + uuid.uuid4().hex[:12]
        h, w = self.frames[0].shape[:2]
        script = _PLAYER_JS % {
            "id": json.dumps(pid),
            "frames": json.dumps([png_data_url(p) for p in self.pngs]),
        }
        loop = " checked" if self.loop else ""
        body = (
            f'<div id="{pid}" class="sketchsoup-flipbook" data-frame="0">'
            f'<img width="{w}" height="{h}" style="display:block" alt="frame"><div>'
            '<button class="ss-play">play</button> '
            f'<input class="ss-frame" type="range" min="0" max="{self.n - 1}" value="0"> '
            '<span class="ss-label"></span> fps '
            f'<input class="ss-fps" type="number" min="0.5" max="60" step="0.5" '
            f'value="{self.fps:g}" style="width:4em"> '
            f'<label><input class="ss-loop" type="checkbox"{loop}> loop</label>'
            f"</div><script>{script}</script></div>"
        )
        if not full:
            return body
        return (
            '<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>flip-book</title>'
            f"</head><body>{body}</body></html>\n"
        )
