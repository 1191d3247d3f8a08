"""SciPy peer of pose-calib: Rotation.align_vectors on centred points (it does not centre
them itself), 3 and 100 points, same data shape as crates/pose-calib/benches/solve.rs.
Prints JSON for `cargo xtask bench`."""
import json
import time

import numpy as np
import scipy
from scipy.spatial.transform import Rotation


def timeit(f, min_time=1.0):
    f()
    n, t0 = 0, time.perf_counter_ns()
    while time.perf_counter_ns() - t0 < min_time * 1e9:
        f()
        n += 1
    return (time.perf_counter_ns() - t0) / n


def main():
    rng = np.random.default_rng(9)
    r = Rotation.from_euler("ZYX", [0.7, 1.0, -2.0])
    res = []
    for n in (3, 100):
        before = rng.normal(size=(n, 3)) * 100
        after = r.apply(before) + rng.normal(size=(n, 3)) * 0.01 + [5000, -1000, -700]

        def solve():
            b = before - before.mean(axis=0)
            a = after - after.mean(axis=0)
            return Rotation.align_vectors(a, b)

        ns = timeit(solve)
        for ours in ("refined", "kabsch", "horn", "rodrigues"):
            res.append({"id": "scipy align_vectors (incl. centring)", "ours": f"solve/{ours}/{n}",
                        "mean_ns": ns, "elements": 1})
    print(json.dumps({"peers": f"SciPy {scipy.__version__}, NumPy {np.__version__}", "results": res}))


main()
