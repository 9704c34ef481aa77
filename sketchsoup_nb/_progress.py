"""One way to report progress, whatever the caller passed as ``progress=``.

``progress`` may be None (silent), True (a ``tqdm.auto`` bar), a ``tqdm``-like
object (anything with ``update``), or a callable ``progress(done, total)``
(the same convention as the dataset downloads). ``total`` is None when the
number of steps is not known in advance (a stream of frames); a callable
then gets ``progress(done, None)``. A tqdm bar also shows the stage that is
running.
"""


class Progress:
    """Report ``done`` out of ``total`` steps of a named stage."""

    def __init__(self, progress, total, stage=""):
        self._own = False
        if progress is True:
            from tqdm.auto import tqdm

            progress = tqdm(total=total, desc=stage, leave=False)
            self._own = True
        self._target = progress
        self.total = None if total is None else int(total)
        self.done = 0
        self.stage = stage
        if hasattr(progress, "reset") and not self._own:
            progress.reset(total=total)
        self._describe(stage)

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

    def close(self):
        if self._own:
            self._target.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
