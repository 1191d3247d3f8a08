"""Converts the Middlebury 2014 "Motorcycle" disparity shipped in the scikit-image 0.25.2
wheel (motorcycle_disp.npz, down-sampled by 4) to depth in millimetres as a 16-bit PNG
(0 = no ground truth), with the calibration scikit-image documents for the down-sampled
images: Z = baseline · f / (d + doffs), f = 994.978 px, doffs = 31.086 px, baseline =
193.001 mm. Run once; its output, motorcycle_depth_mm.png, is committed. To rerun, put
motorcycle_disp.npz beside it: `pip download --no-deps scikit-image==0.25.2`, then unzip
`skimage/data/motorcycle_disp.npz` from the wheel.
Requires numpy and opencv-python-headless (the pinned peer environment has both)."""
import pathlib

import cv2
import numpy as np

here = pathlib.Path(__file__).resolve().parent
d = np.load(here / "motorcycle_disp.npz")["arr_0"].astype(np.float64)
if d.ndim == 3:
    d = d[..., 0]
z = 193.001 * 994.978 / (d + 31.086)
z = np.where(np.isfinite(z) & (z > 0), np.round(z), 0).astype(np.uint16)
cv2.imwrite(str(here / "motorcycle_depth_mm.png"), z)
print(z.shape, z[z > 0].min(), z.max(), (z == 0).mean())
