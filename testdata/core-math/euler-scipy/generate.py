#!/usr/bin/env python3
"""Records SciPy's z-y-x Euler conversions as a fixture for core-math.

Run (from the repo root, with the pinned peer environment `cargo xtask bench` creates, or any
Python with scipy==1.15.3 and numpy):
    python testdata/core-math/euler-scipy/generate.py
Writes input.json (angles) and expected.json (SciPy's outputs) beside this script.
SciPy 'ZYX' (upper case) is intrinsic z-y-x: R = Rz(yaw) Ry(pitch) Rx(roll).
"""
import json
import pathlib

import numpy as np
import scipy
from scipy.spatial.transform import Rotation

rng = np.random.default_rng(20261213)
cases = []
# 200 random angles, away from the gimbal-lock band where SciPy's and our thresholds differ
while len(cases) < 200:
    yaw, roll = rng.uniform(-np.pi, np.pi, 2)
    pitch = rng.uniform(-np.pi / 2, np.pi / 2)
    if abs(abs(pitch) - np.pi / 2) < 1e-5:
        continue
    cases.append([float(yaw), float(pitch), float(roll)])
# exact gimbal lock (pitch = +-90 deg), several yaw/roll
for pitch in (np.pi / 2, -np.pi / 2):
    for yaw, roll in [(0.0, 0.0), (0.3, 0.0), (1.0, -0.4), (-2.5, 1.5), (2.0, 2.0), (0.0, 1.0)]:
        cases.append([yaw, pitch, roll])
# half turns about principal and mixed axes, identity, small angles
cases += [
    [0.0, 0.0, np.pi - 1e-9],
    [np.pi - 1e-9, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [1e-9, -1e-9, 1e-9],
    [np.radians(179.9), 0.0, 0.0],
    [0.0, np.radians(89.999), 0.0],
    [np.radians(120.0), np.radians(45.0), np.radians(-170.0)],
]
angles = np.array(cases)
rot = Rotation.from_euler("ZYX", angles)
mats = rot.as_matrix()
euler = rot.as_euler("ZYX")
mag = rot.magnitude()
# geodesic angle between consecutive rotations
pairs = (rot[:-1].inv() * rot[1:]).magnitude()

here = pathlib.Path(__file__).parent
(here / "input.json").write_text(json.dumps({"angles_zyx": angles.tolist()}, indent=1) + "\n")
(here / "expected.json").write_text(
    json.dumps(
        {
            "matrices": mats.tolist(),
            "euler_zyx": euler.tolist(),
            "magnitude": mag.tolist(),
            "geodesic_consecutive": pairs.tolist(),
        },
        indent=1,
    )
    + "\n"
)
(here / "case.json").write_text(
    json.dumps(
        {
            "kind": "euler_zyx",
            "tolerance": 1e-9,
            "peer": f"scipy {scipy.__version__}, numpy {np.__version__}",
            "note": "SciPy's output: --bless never rewrites it; regenerate with generate.py",
        },
        indent=1,
    )
    + "\n"
)
print(len(cases), "cases")
