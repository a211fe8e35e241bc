"""Helpers shared by the benchmarks."""

import math
import time


def best_of(fn, repeat: int, number: int = 1) -> float:
    """Best mean seconds per call of ``fn`` over ``repeat`` rounds of ``number`` calls: the
    least disturbed round on a shared machine."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best
