"""A text progress bar on stderr, drawn only when stderr is a terminal.

A log file or a pipe gets nothing: a bar there would be hundreds of carriage returns.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Callable, TextIO


class ProgressBar:
    """A callable taking the fraction done (0 to 1) that redraws one line of text.

    Parameters
    ----------
    label
        Shown before the bar (the scene's name).
    stream
        Where to draw; default ``sys.stderr`` at the time of the call.
    width
        Characters of the bar itself.
    min_interval
        Seconds between two redraws; calls in between only remember the fraction, so that a
        scene may report every step at no cost.
    enabled
        Draw at all; default: when ``stream`` is a terminal.
    clock
        Seconds, monotonic (a test passes its own).

    Examples
    --------
    >>> with ProgressBar("taylor_green") as progress:  # doctest: +SKIP
    ...     run_scene("taylor_green", {}, progress)
    """

    def __init__(
        self,
        label: str,
        *,
        stream: TextIO | None = None,
        width: int = 30,
        min_interval: float = 0.1,
        enabled: bool | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.min_interval = min_interval
        self.enabled = _is_terminal(self.stream) if enabled is None else enabled
        self._clock = clock
        self._start = clock()
        self._last_draw: float | None = None
        self._last_length = 0
        self._drawn = False
        self._finished = False

    def __call__(self, fraction: float) -> None:
        """Record ``fraction`` done; redraw when due; end the line at 1."""
        if not self.enabled or self._finished:
            return
        try:
            fraction = float(fraction)
        except (TypeError, ValueError):
            return
        if not math.isfinite(fraction):
            return  # a scene's bad estimate must not end the run
        fraction = min(max(fraction, 0.0), 1.0)
        now = self._clock()
        if fraction < 1.0 and self._last_draw is not None and now - self._last_draw < self.min_interval:
            return
        self._draw(fraction, now)
        if fraction >= 1.0:
            self._end_line()

    def close(self) -> None:
        """End the line if a bar was drawn and not finished (a run that stopped early)."""
        if self.enabled and self._drawn and not self._finished:
            self._end_line()
        self._finished = True

    def clear(self) -> None:
        """Wipe the drawn bar off its line (to print a line there); the next call draws it again."""
        if self.enabled and self._drawn and not self._finished:
            self.stream.write("\r" + " " * self._last_length + "\r")
            self.stream.flush()
            self._last_draw = None

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exception: object) -> None:
        self.close()

    def _draw(self, fraction: float, now: float) -> None:
        filled = int(round(fraction * self.width))
        elapsed = now - self._start
        text = f"{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {100 * fraction:3.0f}% {elapsed:6.1f} s"
        if 0.0 < fraction < 1.0:
            text += f", {elapsed * (1.0 - fraction) / fraction:.1f} s left"
        # Padding to the previous length wipes the tail of a longer previous line.
        self.stream.write("\r" + text.ljust(self._last_length))
        self.stream.flush()
        self._last_length = len(text)
        self._last_draw = now
        self._drawn = True

    def _end_line(self) -> None:
        self.stream.write("\n")
        self.stream.flush()
        self._finished = True


def _is_terminal(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False
