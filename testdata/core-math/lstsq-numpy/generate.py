#!/usr/bin/env python3
"""Records numpy.linalg.lstsq (LAPACK gelsd: SVD, minimum norm, rcond = max(m,n)*eps) on a few
systems as a fixture for core-math's SVD least squares. Run from anywhere:
    python testdata/core-math/lstsq-numpy/generate.py
"""
import json
import pathlib

import numpy as np

rng = np.random.default_rng(7)
systems = []
# well-conditioned overdetermined
a = rng.normal(size=(50, 4)); b = rng.normal(size=50); systems.append((a, b))
# polynomial fit (moderately conditioned Vandermonde)
t = np.linspace(0, 2, 30); a = np.vander(t, 5); b = np.sin(3 * t); systems.append((a, b))
# rank deficient: a repeated column, minimum-norm solution
a = rng.normal(size=(20, 3)); a = np.column_stack([a, a[:, 1]]); b = rng.normal(size=20); systems.append((a, b))
# underdetermined (more unknowns than equations)
a = rng.normal(size=(3, 6)); b = rng.normal(size=3); systems.append((a, b))
# the Rodrigues block structure of pose-calib: stacked skew matrices of sums
pts = rng.normal(size=(5, 3))
blocks = []
for p in pts:
    x, y, z = p
    blocks.append([[0, -z, y], [z, 0, -x], [-y, x, 0]])
a = np.vstack(blocks); b = rng.normal(size=15); systems.append((a, b))

out, inp = [], []
for a, b in systems:
    x, _, rank, sv = np.linalg.lstsq(a, b, rcond=None)
    inp.append({"a": a.tolist(), "b": b.tolist()})
    out.append({"x": x.tolist(), "rank": int(rank), "singular_values": sv.tolist()})
here = pathlib.Path(__file__).parent
(here / "input.json").write_text(json.dumps({"systems": inp}, indent=1) + "\n")
(here / "expected.json").write_text(json.dumps({"solutions": out}, indent=1) + "\n")
(here / "case.json").write_text(json.dumps({
    "kind": "lstsq", "tolerance": 1e-9,
    "peer": f"numpy {np.__version__} linalg.lstsq (LAPACK gelsd)",
    "note": "NumPy's output: --bless never rewrites it; regenerate with generate.py"}, indent=1) + "\n")
