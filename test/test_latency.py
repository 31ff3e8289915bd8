"""The constant-memory latency statistics sim_plant reports, against numpy on seeded data."""

import math

import numpy as np
import pytest

from rlg_nodes.ros.latency import LatencyHistogram


def test_quantiles_match_numpy_within_one_bin():
    rng = np.random.default_rng(7)
    samples = rng.lognormal(mean=math.log(8e-4), sigma=0.5, size=20_000)  # ~0.8 ms, long tail
    samples[::5000] = 0.25  # a few stalls beyond the histogram's range
    h = LatencyHistogram(bin_s=1e-5, max_s=0.1)
    for x in samples:
        h.add(float(x))
    assert h.count == len(samples) and h.max_s == samples.max()
    for q in (0.5, 0.9, 0.99):
        exact = float(np.quantile(samples, q, method="inverted_cdf"))
        assert exact <= h.quantile(q) <= exact + 1e-5
    assert h.quantile(1.0) == 0.25  # in the overflow bin: the largest sample


def test_empty_negative_and_bad_input():
    h = LatencyHistogram()
    assert math.isnan(h.quantile(0.5))
    h.add(-1e-6)  # clock jitter: counts as zero
    assert h.count == 1 and h.quantile(0.5) == 0.0  # never above the largest sample
    with pytest.raises(ValueError, match="q = 2"):
        h.quantile(2)
    with pytest.raises(ValueError, match="bin_s"):
        LatencyHistogram(bin_s=0.0)
