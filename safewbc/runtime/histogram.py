"""A fixed-size log histogram for a service's timing statistics (median, p99, max over a whole run
without keeping one number per tick: memory stays the same for a 10 s or a 10 h run)."""

from __future__ import annotations

import math

import numpy as np


class LogHistogram:
    """Positive samples in log-spaced bins between `lo` and `hi` (underflow and overflow go to the
    end bins, whose quantiles are the exact min and max). `quantile(p)` returns the geometric
    centre of the bin holding it: relative error ≤ 10^(1 / (2 bins_per_decade)) − 1 (0.58 % at
    200 per decade)."""

    def __init__(self, lo: float = 1e-7, hi: float = 100.0, bins_per_decade: int = 200):
        if not 0 < lo < hi:
            raise ValueError("LogHistogram needs 0 < lo < hi")
        self.lo, self.bins_per_decade = float(lo), int(bins_per_decade)
        self.n_bins = int(math.ceil(math.log10(hi / lo) * bins_per_decade))
        self.counts = np.zeros(self.n_bins, dtype=np.int64)
        self.count = 0
        self.min = math.inf
        self.max = -math.inf

    def add(self, x: float) -> None:
        x = float(x)
        if not math.isfinite(x):
            raise ValueError(f"LogHistogram.add: {x} is not finite")
        i = 0 if x <= self.lo else int(math.log10(x / self.lo) * self.bins_per_decade)
        self.counts[min(i, self.n_bins - 1)] += 1
        self.count += 1
        self.min, self.max = min(self.min, x), max(self.max, x)

    def quantile(self, p: float) -> float | None:
        """The p-quantile (0 ≤ p ≤ 1), None when empty; within [min, max]."""
        if self.count == 0:
            return None
        rank = max(1, math.ceil(p * self.count))
        i = int(np.searchsorted(np.cumsum(self.counts), rank))
        if i == self.n_bins - 1 and self.max >= self.lo * 10 ** (i / self.bins_per_decade):
            return self.max  # the overflow bin: its centre means nothing
        if i == 0:
            return self.min
        centre = self.lo * 10 ** ((i + 0.5) / self.bins_per_decade)
        return min(max(centre, self.min), self.max)
