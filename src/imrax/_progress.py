"""Progress of long work (a profile, a posterior) on a text stream, default stderr.

A [`imrax._progress.Progress`][] is told how far the work is (a fraction, and what it is
doing in words) and prints a line at most every `every` seconds: what is done, the time
elapsed and the estimated time left (from the pace since its first report). The work
reports from its Python loop between compiled calls (the profile's grid points, the SMC
stages) or, inside one compiled program (NUTS), through a host callback that is compiled
only when a `Progress` is given: without one the programs are those of a run without
progress.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections.abc import Callable
from typing import TextIO

__all__ = ["Progress", "ProfileProgress", "format_seconds"]


def format_seconds(seconds: float) -> str:
    """`"42 s"`, `"3 min 05 s"`, `"1 h 02 min"` (seconds rounded)."""
    s = max(0, int(round(seconds)))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {(s % 3600) // 60:02d} min"


class Progress:
    """Reports the progress of one task on `stream`.

    **Arguments:**

    - `task`: what the work is, e.g. `"posterior"`; it starts every line.
    - `every`: seconds between lines at least (default 10; 0 prints every report).
    - `stream`: where the lines go (default `sys.stderr` at the time of printing).
    - `clock`: seconds, monotonic (default `time.perf_counter`; a test may pass its own).

    The clock of the elapsed time starts at the object's creation or at `restart`; the
    pace (for the time left) is measured from the first `update`.
    """

    def __init__(
        self,
        task: str,
        *,
        every: float = 10.0,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.perf_counter,
    ):
        if not (math.isfinite(every) and every >= 0):
            raise ValueError(f"`every` must be a number of seconds >= 0, got {every!r}.")
        self.task = task
        self.every = float(every)
        self.stream = stream
        self.clock = clock
        self._lock = threading.Lock()
        self.restart()

    def restart(self, task: str | None = None) -> None:
        """Start the clock again (and rename the task, if given)."""
        if task is not None:
            self.task = task
        self._start = self.clock()
        self._last = self._start
        self._first: tuple[float, float] | None = None

    def elapsed(self) -> float:
        """Seconds since the start (creation or `restart`)."""
        return self.clock() - self._start

    def update(
        self, fraction: float | None, what: str, *, final: bool = False, left: float | None = None
    ) -> None:
        """The work is `fraction` done (0 to 1, or `None` if unknown) and doing `what`.

        Prints a line when `every` seconds have passed since the last one, or when
        `final`. `left`: the time left in seconds, if the caller knows better than the
        pace since the first update (default estimated from it)."""
        with self._lock:
            now = self.clock()
            if self._first is None and fraction is not None:
                self._first = (now, float(fraction))
            if not final and now - self._last < self.every:
                return
            self._last = now
            if left is None and fraction is not None and self._first is not None:
                t0, f0 = self._first
                if fraction > f0 and now > t0:
                    left = (now - t0) / (fraction - f0) * (1.0 - fraction)
            tail = (
                "done"
                if final
                else "time left not yet known"
                if left is None
                else f"about {format_seconds(left)} left"
            )
            line = (
                f"imrax: {self.task}: {what}; {format_seconds(now - self._start)} elapsed, {tail}"
            )
            print(line, file=self.stream if self.stream is not None else sys.stderr, flush=True)


class ProfileProgress:
    """Progress of a run of profiles (`imrax.rheometry.profile.profile_all`): which quantity
    of how many, its grid points re-fitted, elapsed, and the time left: the re-fits left
    (the mean of the finished profiles' per profile, before the first ends `points_guess`)
    at the mean time a re-fit has taken so far.

    **Arguments:**

    - `progress`: the [`imrax._progress.Progress`][] that prints.
    - `quantities`: the profiles to run (an estimate is enough).
    - `points_guess`: the re-fits a profile is expected to need before one has ended.
    """

    def __init__(self, progress: Progress, quantities: int, points_guess: int = 25):
        self.progress = progress
        self.quantities = max(int(quantities), 1)
        self.points_guess = max(int(points_guess), 1)
        self._label = ""
        self._index = 0
        self._points = 0  # re-fits of the current profile
        self._finished: list[int] = []  # re-fits of each finished profile

    def begin(self, label: str) -> None:
        """A profile of `label` starts."""
        if self._label:
            self._finished.append(self._points)
        self._label, self._points = label, 0
        self._index += 1

    def point(self, count: int = 1) -> None:
        """`count` more grid points of the current profile re-fitted."""
        self._points += int(count)
        per = sum(self._finished) / len(self._finished) if self._finished else self.points_guess
        done = sum(self._finished) + self._points
        left = max(per - self._points, 1.0) + per * max(self.quantities - self._index, 0)
        self.progress.update(
            done / (done + left),
            f"{self._label} ({self._index} of {self.quantities}), grid point {self._points}",
            left=self.progress.elapsed() / done * left,
        )

    def end(self) -> None:
        """Every profile has ended."""
        self.progress.update(1.0, f"{self._index} profiles", final=True)
