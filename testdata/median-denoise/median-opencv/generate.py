"""Records OpenCV's medianBlur (ksize 3 and 5, BORDER_REPLICATE, 8- and 16-bit) on small
deterministic images with salt-and-pepper noise, for `cargo xtask regress` (kind
median_peer). Run with the peer environment: target/peer-venv/bin/python generate.py"""
import json

import cv2
import numpy as np

rng = np.random.default_rng(20261213)
cases = []
for (h, w) in [(23, 37), (1, 9), (9, 1), (64, 70)]:
    yy, xx = np.mgrid[0:h, 0:w]
    base = (120 + 60 * np.sin(xx / 5.0) * np.cos(yy / 7.0)).astype(np.uint8)
    hit = rng.random((h, w)) < 0.3
    salt = rng.random((h, w)) < 0.5
    img8 = base.copy()
    img8[hit & salt] = 255
    img8[hit & ~salt] = 0
    img16 = (img8.astype(np.uint16) * 257 + (xx % 3).astype(np.uint16))
    for depth, img in [(8, img8), (16, img16)]:
        for k in (3, 5):
            if depth == 16 and k > 5:
                continue
            out = cv2.medianBlur(img, k)
            cases.append({"width": w, "height": h, "depth": depth, "ksize": k,
                          "input": img.flatten().tolist(), "expected": out.flatten().tolist()})
json.dump({"cases": [{k: v for k, v in c.items() if k != "expected"} for c in cases]},
          open("input.json", "w"))
json.dump({"outputs": [c["expected"] for c in cases]}, open("expected.json", "w"))
json.dump({"kind": "median_peer", "tolerance": 0,
           "peer": f"opencv-python-headless {cv2.__version__}, numpy {np.__version__}",
           "note": "OpenCV's output: --bless never rewrites it; regenerate with generate.py"},
          open("case.json", "w"), indent=1)
