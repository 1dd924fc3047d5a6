"""The hardware bus clock's pacing (pure: the caller passes monotonic time).

This is the one place in the stack that paces itself. In simulation the sim steps physics and
publishes the clock in lockstep, so nobody sleeps. On the robot the world runs in real time
and no one can wait for it: the gateway, which owns the servo link, ticks at
timing.control_rate_hz on the wall clock with `lockstep = false`, and controllers use the
latest fresh inputs. A steady tick also keeps the Teensy's watchdog fed.
"""

from __future__ import annotations

import math


class TickPacer:
    """Deadlines k * period after a start time. A late tick is taken at once; ticks missed
    entirely are skipped (tick numbers jump), never bunched up to catch up."""

    def __init__(self, period_s: float, start_s: float) -> None:
        self.period_s = period_s
        self.tick = -1
        self._start_s = start_s
        self._next = 0

    def wait_s(self, now_s: float) -> float:
        """Seconds until the next tick is due (0 if due)."""
        return max(0.0, self._start_s + self._next * self.period_s - now_s)

    def advance(self, now_s: float) -> int:
        """Take the due tick (`self.tick`); returns how many ticks were missed before it."""
        late = math.floor((now_s - self._start_s) / self.period_s) - self._next
        skipped = max(0, late)
        self.tick = self._next + skipped
        self._next = self.tick + 1
        return skipped
