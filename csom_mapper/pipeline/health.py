"""The mapper's health level: what rate of rejected input means something is wrong.

One GPS outlier gated in a run of 10,000 messages is the filter doing its job, not a
warning; a driver whose every other fix is refused is. `RejectionRate` therefore looks at
the last `window_s` seconds only: it warns while the messages rejected in that window are at
least `warn_count` and more than `warn_share` of those received in it. (What DDS lost, or a
publisher it could not match, stays a warning for good in the node: those messages are
missing from the map, however few.)
"""

from __future__ import annotations

from collections import deque
from typing import NamedTuple

__all__ = ['RejectionRate', 'RejectionVerdict']


class RejectionVerdict(NamedTuple):
    """Whether to warn, and the window's figures in words."""

    warn: bool
    rejected: int
    received: int
    text: str


class RejectionRate:
    """Rejected input as a share of the input received over a sliding window of time."""

    def __init__(self, window_s: float = 10.0, warn_share: float = 0.05,
                 warn_count: int = 3) -> None:
        if not window_s > 0.0:
            raise ValueError(f'window_s must be positive, got {window_s!r}')
        if not 0.0 <= warn_share < 1.0:
            raise ValueError(f'warn_share must be in [0, 1), got {warn_share!r}')
        if warn_count < 1:
            raise ValueError(f'warn_count must be at least 1, got {warn_count!r}')
        self.window_s, self.warn_share, self.warn_count = window_s, warn_share, warn_count
        self._samples: deque[tuple[float, int, int]] = deque()

    def update(self, now: float, received: int, rejected: int) -> RejectionVerdict:
        """The running totals at `now` (s, a monotonic clock) -> the verdict on the window.

        A total that goes down (the map was reset) starts the window again."""
        samples = self._samples
        if samples and (received < samples[-1][1] or rejected < samples[-1][2]
                        or now < samples[-1][0]):
            samples.clear()
        samples.append((now, received, rejected))
        while len(samples) > 1 and samples[1][0] <= now - self.window_s:
            samples.popleft()
        _, received0, rejected0 = samples[0]
        got, bad = received - received0, rejected - rejected0
        warn = bad >= self.warn_count and bad > self.warn_share * got
        text = f'{bad} of {got} messages rejected in the last {self.window_s:g} s'
        return RejectionVerdict(warn, bad, got, text)
