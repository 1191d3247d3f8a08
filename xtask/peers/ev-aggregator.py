"""HiGHS peer of ev-aggregator: scipy.optimize.milp on the MILPs our MPS writer exported
(crates/ev-aggregator/benches/solve.rs writes them to target/ev-aggregator-peer/ with our
objectives). The MPS reader below reads the free-MPS subset our writer emits. Prints JSON for
`cargo xtask bench`."""
import json
import pathlib
import time

import numpy as np
import scipy
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix

DIR = pathlib.Path(__file__).resolve().parents[2] / "target" / "ev-aggregator-peer"


def read_mps(path):
    rows, row_index, sense = [], {}, {}
    cols, col_index, integer = [], {}, []
    entries, rhs, lo, hi = [], {}, {}, {}
    obj, offset, maximise = {}, 0.0, False
    section, in_int = None, False
    for line in path.read_text().splitlines():
        if not line.strip():
            continue
        if not line.startswith(" "):
            section = line.split()[0]
            continue
        f = line.split()
        if section == "OBJSENSE":
            maximise = f[0] == "MAX"
        elif section == "ROWS":
            if f[0] != "N":
                row_index[f[1]] = len(rows)
                rows.append(f[1])
                sense[f[1]] = f[0]
        elif section == "COLUMNS":
            if len(f) == 3 and f[1] == "'MARKER'":
                in_int = f[2] == "'INTORG'"
                continue
            name = f[0]
            if name not in col_index:
                col_index[name] = len(cols)
                cols.append(name)
                integer.append(in_int)
            for r, v in zip(f[1::2], f[2::2]):
                if r == "obj":
                    obj[name] = obj.get(name, 0.0) + float(v)
                else:
                    entries.append((row_index[r], col_index[name], float(v)))
        elif section == "RHS":
            for r, v in zip(f[1::2], f[2::2]):
                if r == "obj":
                    offset = -float(v)
                else:
                    rhs[r] = float(v)
        elif section == "BOUNDS":
            kind, name = f[0], f[2]
            if kind == "FX":
                lo[name] = hi[name] = float(f[3])
            elif kind == "LO":
                lo[name] = float(f[3])
            elif kind == "UP":
                hi[name] = float(f[3])
            elif kind == "MI":
                lo[name] = -np.inf
    n, m = len(cols), len(rows)
    c = np.array([obj.get(x, 0.0) for x in cols])
    r, k, v = zip(*entries)
    a = coo_matrix((v, (r, k)), shape=(m, n)).tocsr()
    b = np.array([rhs.get(x, 0.0) for x in rows])
    lb = np.where([sense[x] in "GE" for x in rows], b, -np.inf)
    ub = np.where([sense[x] in "LE" for x in rows], b, np.inf)
    bounds = Bounds([lo.get(x, 0.0) for x in cols], [hi.get(x, np.inf) for x in cols])
    return (-c if maximise else c), maximise, offset, a, lb, ub, bounds, np.array(integer, dtype=int)


def solve(path, time_limit=600.0):
    c, maximise, offset, a, lb, ub, bounds, integ = read_mps(path)
    t0 = time.perf_counter_ns()
    res = milp(c, integrality=integ, bounds=bounds, constraints=LinearConstraint(a, lb, ub),
               options={"time_limit": time_limit})
    ns = time.perf_counter_ns() - t0
    objective = (-res.fun if maximise else res.fun) + offset if res.x is not None else float("nan")
    return ns, objective, res.status, a.shape, int(integ.sum())


def main():
    ours = json.loads((DIR / "ours.json").read_text())
    res = []
    for name, ours_id in (("hour", "hour/kkt_milp_microlp/case3"), ("day", "day/slr/day")):
        # the hour is quick: repeat it for a stable time
        reps = 20 if name == "hour" else 1
        runs = [solve(DIR / f"{name}.mps") for _ in range(reps)]
        ns = min(r[0] for r in runs)
        _, objective, status, shape, ints = runs[0]
        if name == "hour":
            want = ours["hour"]
            same = "equal" if abs(objective - want) <= 1e-6 * max(1.0, abs(want)) else "DIFFERENT"
            verdict = f"objective {objective:.4f} vs our enumeration {want:.4f}: {same}"
        else:
            lo, hi = ours["day"], ours["day_bound"]
            inside = "inside" if lo - 1e-6 <= objective <= hi + 1e-6 else "OUTSIDE"
            verdict = (f"optimum {objective:.4f}; our SLR feasible {lo:.4f}, bound {hi:.4f}: "
                       f"{inside}, SLR {100 * (objective - lo) / abs(objective):.2f} % below it")
        res.append({"id": f"scipy milp / HiGHS ({name}: {shape[1]} vars, {ints} integer; "
                          f"{verdict}; status {status})",
                    "ours": ours_id, "mean_ns": ns, "elements": 1})
    print(json.dumps({"peers": f"SciPy {scipy.__version__} (HiGHS), NumPy {np.__version__}",
                      "results": res}))


main()
