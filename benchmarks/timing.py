"""The one timing helper the benchmarks share."""

import statistics
import time


def median_seconds(run, repeat: int) -> float:
    """The median wall time of `repeat` calls of `run()`."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return statistics.median(times)
