"""The one timing helper of the benchmarks: the median of repeated calls after a warm-up."""
from __future__ import annotations

import statistics
import time


def median_time(func, repeat: int) -> float:
    """Median wall time (s) of ``repeat`` calls of ``func()``, after one warm-up call
    (compilation, caches)."""
    func()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        func()
        times.append(time.perf_counter() - t)
    return statistics.median(times)
