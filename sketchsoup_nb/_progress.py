"""One way to report progress, whatever the caller passed as ``progress=``.

``progress`` may be None or False (silent), True (a ``tqdm.auto`` bar), a ``tqdm``-like
object (anything with ``update``), or a callable ``progress(done, total)``
(the same convention as the dataset downloads). ``total`` is None when the
number of steps is not known in advance (a stream of frames); a callable
then gets ``progress(done, None)``. A tqdm bar also shows the stage that is
running.

In a notebook, the bar that ``progress=True`` shows is replaced, once closed,
by a one-line text summary (``"preprocess: 12/12 in 00:03"``), and its
widgets are closed: the saved notebook keeps no view of a widget that no
longer exists, which JupyterLab would show on reopening as "Error displaying
widget: model not found".
"""

import sys

from .errors import InputError


def _notebook_bar(tqdm):
    """True when ``tqdm`` (from ``tqdm.auto``) draws ipywidgets in a notebook."""
    notebook = sys.modules.get("tqdm.notebook")
    return notebook is not None and issubclass(tqdm, notebook.tqdm_notebook)


class Progress:
    """Report ``done`` out of ``total`` steps of a named stage."""

    def __init__(self, progress, total, stage=""):
        self._own = False
        self._handle = None
        self.total = None if total is None else int(total)
        self.done = 0
        self.stage = stage
        if progress is False:
            progress = None
        elif progress is True:
            progress = self._own_bar(total, stage)
        elif progress is not None and not (hasattr(progress, "update") or callable(progress)):
            raise InputError(
                "progress must be None, False, True, a tqdm bar or a callable "
                f"progress(done, total); got {type(progress).__name__}"
            )
        self._target = progress
        if hasattr(progress, "reset") and not self._own:
            progress.reset(total=total)
        self._describe(stage)

    def _own_bar(self, total, stage):
        from tqdm.auto import tqdm

        self._own = True
        if not _notebook_bar(tqdm):
            return tqdm(total=total, desc=stage, leave=False)
        # Shown through a display handle, so close() can put text in its place.
        bar = tqdm(total=total, desc=stage, leave=False, display=False)
        container = getattr(bar, "container", None)  # None when tqdm is disabled
        if container is not None:
            from IPython.display import display

            self._handle = display(container, display_id=True)
        return bar

    def _describe(self, stage):
        if hasattr(self._target, "set_description"):
            self._target.set_description(stage, refresh=False)

    def step(self, n=1, stage=None):
        """Advance by ``n`` steps, optionally naming the stage now running."""
        self.done += n
        if stage is not None and stage != self.stage:
            self.stage = stage
            self._describe(stage)
        if self._target is None:
            return
        if hasattr(self._target, "update"):
            self._target.update(n)
        else:
            self._target(self.done, self.total)

    def summary(self):
        """One line: the stage, the steps done (of how many) and the time taken.

        Examples
        --------
        >>> bar = Progress(None, 12, "preprocess")
        >>> bar.step(12)
        >>> bar.summary()
        'preprocess: 12/12'
        >>> bar = Progress(None, 12, "contours")
        >>> bar.step(5)
        >>> bar.summary()
        'contours: stopped at 5/12'
        """
        head = f"{self.stage}: " if self.stage else ""
        count = f"{self.done}" if self.total is None else f"{self.done}/{self.total}"
        stopped = self.total is not None and self.done < self.total
        text = head + ("stopped at " if stopped else "") + count
        elapsed = getattr(self._target, "format_dict", {}).get("elapsed") if self._own else None
        if elapsed is not None:
            from tqdm import tqdm

            text += (" after " if stopped else " in ") + tqdm.format_interval(elapsed)
        return text

    def close(self):
        """Close a bar of our own; in a notebook, leave its one-line summary instead."""
        if not self._own:
            return
        summary = self.summary()
        self._own = False  # once
        bar = self._target
        bar.close()
        if self._handle is not None:
            self._handle.update({"text/plain": summary}, raw=True)
            container = bar.container
            for widget in (*container.children, container):
                widget.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
