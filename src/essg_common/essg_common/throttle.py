"""Per-reason log throttling: one flood of a kind of warning does not hide the others.

rclpy's ``throttle_duration_sec`` keys on the call site, so a node that warns from one helper
would let a flood of one reason ('late' frames) swallow every other ('no_depth'). This keys on
the reason, logs the first of each at once, and says how many were held back since.
It returns the line instead of logging it: rclpy ties a logging call site to one severity (a
second severity from the same line raises), so each node logs at its own call sites.
"""
from __future__ import annotations

import time
from collections.abc import Callable


class ReasonThrottle:
    """At most one message per reason every ``period`` seconds (steady time), with a count of the rest."""

    def __init__(self, period: float = 5.0, clock: Callable[[], float] = time.monotonic):
        self.period, self._clock = period, clock
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def __call__(self, reason: str, text: str) -> str | None:
        """The text to log now (with the held-back count of this reason), or None to stay quiet."""
        now = self._clock()
        last = self._last.get(reason)
        if last is not None and now - last < self.period:
            self._held[reason] = self._held.get(reason, 0) + 1
            return None
        held = self._held.pop(reason, 0)
        self._last[reason] = now
        if held:
            return f'{text} (+{held} more "{reason}" in the last {now - last:.0f} s)'
        return text
