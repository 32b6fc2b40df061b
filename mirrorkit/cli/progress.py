"""A progress bar on stderr for long jobs: only on a terminal, only once the job has taken more
than a couple of seconds, never with ``--quiet``.

On a first run, before numba's cache holds the kernels the command needs (after a plain ``pip
install``), one line says that they are being compiled once and about how long that takes, and the
bar keeps moving while they compile: its clock ticks even when no stage reports progress.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import TextIO

from mirrorkit.kernels import jit_cache as _jit_cache

#: The bar appears once a job has run this long [s].
SHOW_AFTER_S = 2.0
WIDTH = 30
#: While kernels compile, the bar is redrawn this often [s] when no stage reports progress.
TICK_S = 0.5


class ProgressBar:
    """``bar(stage, fraction)`` redraws ``[#####.....]  45%  stage`` in place."""

    def __init__(self, stream: TextIO, enabled: bool) -> None:
        self._stream = stream
        self._enabled = enabled
        self._start = time.monotonic()
        self._shown = False
        self._last = ("", 0.0)
        self._lock = threading.Lock()
        #: While set, a first run's kernels compile: redraws say so, with the seconds so far.
        self.compiling_since: float | None = None

    def __call__(self, stage: str, fraction: float) -> None:
        self._last = (stage, fraction)
        self._draw(stage, fraction)

    def tick(self) -> None:
        """Redraw the last stage, with the clock of a compilation under way."""
        self._draw(*self._last)

    def _draw(self, stage: str, fraction: float) -> None:
        if not self._enabled or time.monotonic() - self._start < SHOW_AFTER_S:
            return
        filled = int(round(WIDTH * min(max(fraction, 0.0), 1.0)))
        label = stage
        if self.compiling_since is not None:
            label = f"{stage} (compiling kernels, first run: {time.monotonic() - self.compiling_since:.0f} s)"
        with self._lock:
            self._stream.write(
                f"\r[{'#' * filled}{'.' * (WIDTH - filled)}] {100 * fraction:3.0f}%  {label:<10}"
            )
            self._stream.flush()
            self._shown = True

    def clear(self) -> None:
        with self._lock:
            if self._shown:
                self._stream.write("\r" + " " * (WIDTH + 70) + "\r")
                self._stream.flush()


@contextmanager
def progress_bar(quiet: bool, kernels: Iterable[tuple[str, str]] = ()) -> Iterator[ProgressBar]:
    """The bar for one command; erased when the command ends.

    Args:
        quiet: No bar (``--quiet``); the first-run notice is printed all the same.
        kernels: The numba kernels the command runs (:mod:`mirrorkit.kernels.jit_cache`): where numba's
            cache lacks them, the notice is printed and the bar ticks while they compile.
    """
    bar = ProgressBar(sys.stderr, enabled=not quiet and sys.stderr.isatty())
    stop = threading.Event()
    ticker = None
    kernels = tuple(kernels)
    if kernels and _jit_cache.ANNOUNCE:
        cold = _jit_cache.cold(kernels)
        if cold:
            print(_jit_cache.notice(cold), file=sys.stderr, flush=True)
            bar.compiling_since = time.monotonic()
            waiting = [(m, f) for m, f in kernels if m in cold]

            def tick() -> None:
                # numba writes each kernel to its cache as soon as it is compiled: the clock stops
                # when every one the command waits for is there.
                while not stop.wait(TICK_S) and not all(_jit_cache.is_cached(m, f) for m, f in waiting):
                    bar.tick()
                bar.compiling_since = None

            ticker = threading.Thread(target=tick, name="mirrorkit-progress", daemon=True)
            ticker.start()
    try:
        yield bar
    finally:
        stop.set()
        if ticker is not None:
            ticker.join()
        bar.clear()
