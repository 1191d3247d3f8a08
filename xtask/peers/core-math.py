"""OpenCV peers of core-math's window kernels, on the same 2048x2048 u8 image as
crates/core-math/benches/kernels.rs, one thread (cv2.setNumThreads(1)), replicate borders.
Prints JSON for `cargo xtask bench`."""
import json

import cv2
import numpy as np

from timing import mean_ns

N = 2048


def image():
    s = 0x9E3779B9
    out = np.empty(N * N, dtype=np.uint8)
    # same xorshift32 as the Rust bench, vectorised in chunks would change the sequence: loop once
    for i in range(N * N):
        s ^= (s << 13) & 0xFFFFFFFF
        s ^= s >> 17
        s ^= (s << 5) & 0xFFFFFFFF
        out[i] = s >> 24
    return out.reshape(N, N)


def main():
    cv2.setNumThreads(1)
    img = image()
    res = []
    for r in (1, 2, 7):
        k = 2 * r + 1
        ker = np.ones((k, k), np.uint8)
        name = f"{k}x{k}"
        for ours, peer, f in [
            (f"window/min_u8/{name}", f"cv2.erode {name}",
             lambda: cv2.erode(img, ker, borderType=cv2.BORDER_REPLICATE)),
            (f"window/max_u8/{name}", f"cv2.dilate {name}",
             lambda: cv2.dilate(img, ker, borderType=cv2.BORDER_REPLICATE)),
            (f"window/box_mean_u8_to_f64/{name}", f"cv2.boxFilter CV_64F {name}",
             lambda: cv2.boxFilter(img, cv2.CV_64F, (k, k), borderType=cv2.BORDER_REPLICATE)),
        ]:
            res.append({"id": peer, "ours": ours, "mean_ns": mean_ns(f, 20), "elements": N * N})
    print(json.dumps({"peers": f"OpenCV {cv2.__version__} (1 thread), NumPy {np.__version__}",
                      "results": res}))


main()
