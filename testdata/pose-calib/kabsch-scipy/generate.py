#!/usr/bin/env python3
"""Records SciPy's Rotation.align_vectors (Kabsch/Markley) on random weighted point sets as a
fixture for pose-calib. align_vectors does not centre the points, so both sets are centred on
their weighted centroids first (as pose-calib does). Run:
    python testdata/pose-calib/kabsch-scipy/generate.py
"""
import json
import pathlib

import numpy as np
import scipy
from scipy.spatial.transform import Rotation

rng = np.random.default_rng(31)
cases, out = [], []
angles = list(rng.uniform(0, np.pi, 50)) + [np.pi - 1e-3, np.pi - 1e-6, np.pi, 1e-9, 0.0]
for ang in angles:
    n = int(rng.integers(3, 10))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    r = Rotation.from_rotvec(axis * ang)
    before = rng.normal(size=(n, 3)) * 100
    after = r.apply(before) + rng.normal(size=(n, 3)) * 0.05 + rng.normal(size=3) * 1000
    w = rng.uniform(0.2, 3.0, n)
    bc = before - np.average(before, axis=0, weights=w)
    ac = after - np.average(after, axis=0, weights=w)
    est, _ = Rotation.align_vectors(ac, bc, weights=w)
    cases.append({"before": before.tolist(), "after": after.tolist(), "weights": w.tolist()})
    out.append(est.as_matrix().tolist())
here = pathlib.Path(__file__).parent
(here / "input.json").write_text(json.dumps({"cases": cases}, indent=1) + "\n")
(here / "expected.json").write_text(json.dumps({"rotations": out}, indent=1) + "\n")
(here / "case.json").write_text(json.dumps({
    "kind": "align", "tolerance": 1e-9,
    "peer": f"scipy {scipy.__version__} Rotation.align_vectors",
    "note": "SciPy's output: --bless never rewrites it; pose-calib's kabsch, horn and refined must all match"}, indent=1) + "\n")
