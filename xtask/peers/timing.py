"""The one timing loop the peer scripts share: one warm-up call, then the mean of `reps` timed
calls, in nanoseconds."""
import time


def mean_ns(f, reps):
    f()
    ts = []
    for _ in range(reps):
        t = time.perf_counter_ns()
        f()
        ts.append(time.perf_counter_ns() - t)
    return sum(ts) / len(ts)
