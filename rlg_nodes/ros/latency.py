"""Loop-latency statistics in constant time and memory, for a node that reports them live.

Sorting every sample a long run has collected, once a second, costs milliseconds inside the
very loop being measured (60,000 samples a minute at 1 kHz); a fixed histogram costs a few
microseconds per report, with quantiles exact to one bin.
"""

from __future__ import annotations

import math

import numpy as np


class LatencyHistogram:
    """Latencies [s] counted in bins of `bin_s` up to `max_s`; longer ones in an overflow bin.

    quantile(q) returns the upper edge of the bin holding the q-quantile (so it never reads
    low by more than one bin), or the largest sample when that falls in the overflow.
    """

    def __init__(self, bin_s: float = 1e-5, max_s: float = 0.1) -> None:
        if not (bin_s > 0 and max_s > bin_s):
            raise ValueError(f"bin_s = {bin_s!r}, max_s = {max_s!r}: expected 0 < bin_s < max_s")
        self.bin_s = float(bin_s)
        self.counts = np.zeros(int(math.ceil(max_s / bin_s)) + 1, dtype=np.int64)
        self.count = 0
        self.max_s = 0.0

    def add(self, latency_s: float) -> None:
        """Count one latency [s] (negative ones, from clock jitter, count as zero)."""
        i = min(max(int(latency_s / self.bin_s), 0), len(self.counts) - 1)
        self.counts[i] += 1
        self.count += 1
        if latency_s > self.max_s:
            self.max_s = latency_s

    def quantile(self, q: float) -> float:
        """The q-quantile (0 <= q <= 1) [s]; nan without samples."""
        if not 0.0 <= q <= 1.0:
            raise ValueError(f"q = {q!r}: expected 0 <= q <= 1")
        if self.count == 0:
            return math.nan
        rank = max(math.ceil(q * self.count), 1)
        i = int(np.searchsorted(np.cumsum(self.counts), rank))
        if i == len(self.counts) - 1:
            return self.max_s
        return min((i + 1) * self.bin_s, self.max_s)
