"""The monitor's heap trim: freed memory inside the C heap goes back to the OS."""

import platform

import pytest

from safewbc.runtime.realtime import release_free_heap
from safewbc.runtime.service import memory_account, resident_kb


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_a_trim_returns_the_pages_a_burst_freed():
    """40 MB of 4 kB buffers (malloc'd, not pymalloc's) freed below a live one stay resident
    until release_free_heap() hands them back."""
    burst = [bytes(4096) for _ in range(10_000)]
    keep = bytes(4096)  # allocated last: the heap's top stays in use, so free() cannot shrink it
    del burst
    before = resident_kb()
    assert release_free_heap() is True
    after = resident_kb()
    assert before - after > 20_000, (before, after)
    assert keep  # alive until here


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_the_stop_account_measures_growth_after_returning_the_free_heap():
    """Like its baseline, the stop's growth is read after the trim; the reading before it is kept."""
    rss0 = resident_kb()
    burst = [bytes(4096) for _ in range(10_000)]
    keep = bytes(4096)
    del burst
    m = memory_account(rss0)
    assert m["rss_cached_kb"] - m["rss_kb"] > 20_000, m
    assert m["rss_growth_kb"] == m["rss_kb"] - rss0
    assert keep
