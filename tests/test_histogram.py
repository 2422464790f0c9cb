"""LogHistogram: quantiles within its stated resolution of numpy's, in constant memory."""

import numpy as np
import pytest

from safewbc.runtime.histogram import LogHistogram


def test_quantiles_agree_with_numpy_within_the_bin_resolution():
    rng = np.random.default_rng(3)
    x = rng.lognormal(mean=np.log(400e-6), sigma=0.6, size=20000)  # state->command latencies, s
    h = LogHistogram()
    for v in x:
        h.add(v)
    tol = 10 ** (1 / (2 * h.bins_per_decade)) - 1
    for p in (0.5, 0.9, 0.99):
        assert h.quantile(p) == pytest.approx(np.quantile(x, p), rel=2 * tol)
    assert h.max == x.max() and h.min == x.min() and h.count == x.size
    assert h.counts.nbytes < 20_000  # fixed, whatever the number of samples


def test_edges_and_bad_input():
    h = LogHistogram(lo=1e-6, hi=1.0)
    assert h.quantile(0.5) is None
    for v in (1e-9, 5.0, 5.0):  # below lo, above hi: end bins; min/max exact
        h.add(v)
    assert h.quantile(0.0) == 1e-9 and h.quantile(1.0) == 5.0
    with pytest.raises(ValueError):
        h.add(float("nan"))
