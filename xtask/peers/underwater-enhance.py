"""A Python/OpenCV DCP (He et al. 2009/2013) on the same hazy images as
crates/underwater-enhance/benches/pipeline.rs (written by it to target/underwater-enhance-peer/):
dark channel by cv2.erode of the per-pixel channel minimum (15 x 15 patch), background light by
He's rule (brightest R+G+B among the top 0.1 % of the dark channel), t = 1 - 0.95 dark(I/B),
cv2.ximgproc.guidedFilter on the gray image (radius 60, eps 1e-4: OpenCV's exact O(N) filter),
recovery with t0 = 0.1, clipped; and the same DCP with the fast guided filter (He & Sun 2015)
at our s = 4, built from cv2.resize (INTER_AREA down, INTER_LINEAR up) and cv2.boxFilter at
radius 60 / 4, like for like with ours. Float32 throughout, as ours. 1 and 2 threads
(cv2.setNumThreads). Each timing is attached to our DCP, paper and tuned pipelines of the same size
and thread count (tuned both one call per frame and as a stream with kept planes). Prints JSON for `cargo xtask bench`."""
import json

import cv2
import numpy as np

from timing import mean_ns


def fast_guided(guide, p, r, eps, s):
    # He & Sun 2015: the coefficients at 1/s resolution (radius r/s), upsampled, applied at
    # full resolution
    h, w = guide.shape
    small = (w // s, h // s)
    gs = cv2.resize(guide, small, interpolation=cv2.INTER_AREA)
    ps = cv2.resize(p, small, interpolation=cv2.INTER_AREA)
    k = (2 * max(1, r // s) + 1,) * 2
    box = lambda x: cv2.boxFilter(x, -1, k)
    mi, mp = box(gs), box(ps)
    a = (box(gs * ps) - mi * mp) / (box(gs * gs) - mi * mi + eps)
    b = mp - a * mi
    ma = cv2.resize(box(a), (w, h), interpolation=cv2.INTER_LINEAR)
    mb = cv2.resize(box(b), (w, h), interpolation=cv2.INTER_LINEAR)
    return ma * guide + mb


def exact_guided(guide, p, r, eps):
    return cv2.ximgproc.guidedFilter(guide, p, r, eps)


def dcp(img, refine=exact_guided):
    # img: H x W x 3 float32 RGB in [0, 1]
    kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (15, 15))
    dark = cv2.erode(img.min(axis=2), kernel)
    n = max(1, dark.size // 1000)
    idx = np.argpartition(dark.ravel(), -n)[-n:]
    flat = img.reshape(-1, 3)
    b = flat[idx[np.argmax(flat[idx].sum(axis=1))]]
    norm = img / np.maximum(b, 1e-3)
    t = 1.0 - 0.95 * cv2.erode(norm.min(axis=2), kernel)
    gray = img.mean(axis=2).astype(np.float32)
    t = refine(gray, t.astype(np.float32), 60, 1e-4)
    t = np.maximum(t, 0.1)[..., None]
    return np.clip((img - b) / t + b, 0.0, 1.0)


def main():
    res = []
    for (w, h) in ((640, 480), (1920, 1080), (3840, 2160)):
        bgr = cv2.imread(f"target/underwater-enhance-peer/{w}x{h}.png")
        img = (cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0)
        for threads in (1, 2):
            cv2.setNumThreads(threads)
            reps = 10 if w < 3000 else 4
            fast = lambda g, p, r, eps: fast_guided(g, p, r, eps, 4)
            for name, refine in (("ximgproc.guidedFilter", exact_guided),
                                 ("fast guided filter s = 4 (resize + boxFilter)", fast)):
                ns = mean_ns(lambda: dcp(img, refine), reps)
                for ours in ("dcp/total", "paper/total", "tuned/total", "tuned/stream"):
                    res.append({"id": f"OpenCV DCP + {name} ({threads}t)",
                                "ours": f"underwater/{w}x{h}/{ours}/{threads}-thread",
                                "mean_ns": ns, "elements": w * h})
    print(json.dumps({"peers": f"OpenCV {cv2.__version__} (contrib), NumPy {np.__version__}",
                      "results": res}))


main()
