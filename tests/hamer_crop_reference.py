"""An independent implementation of HaMeR's crop preprocessing (ViTDetDataset + generate_image_patch_cv2)
in numpy, to check egohafl's Rust crop against. Written from HaMeR's documented steps, not from the Rust:

1. d = box_size / 256 / 2; if d > 1.1, blur the frame with a Gaussian, sigma = (d - 1) / 2, as
   skimage.filters.gaussian(..., channel_axis=2, preserve_range=True): scipy's gaussian_filter, truncate 4,
   mode 'nearest', on float64 0..255;
2. left hands: mirror the frame (img[:, ::-1]) and c_x = W - c_x - 1;
3. cv2.warpAffine with the patch transform of gen_trans_from_patch_cv (patch centre (128, 128) <- box
   centre, 256 px <- box_size), INTER_LINEAR (coordinates on a 1/32 grid), BORDER_CONSTANT 0;
4. (x - 255 mean) / (255 std) per RGB channel, CHW.

Usage: python3 tests/hamer_crop_reference.py DIR   (DIR has frame.npy (H, W, 3), cases.json, crop_K.npy)
Prints JSON: the max absolute difference per case.
"""
import json
import os
import sys

import numpy as np

MEAN = np.array([0.485, 0.456, 0.406]) * 255.0
STD = np.array([0.229, 0.224, 0.225]) * 255.0


def gaussian_nearest(img, sigma):
    r = int(4.0 * sigma + 0.5)
    x = np.arange(-r, r + 1, dtype=np.float64)
    k = np.exp(-0.5 * x * x / (sigma * sigma))
    k /= k.sum()
    out = img
    for axis in (0, 1):
        pad = [(0, 0)] * 3
        pad[axis] = (r, r)
        p = np.pad(out, pad, mode="edge")
        acc = np.zeros_like(out)
        n = out.shape[axis]
        for i, w in enumerate(k):
            sl = [slice(None)] * 3
            sl[axis] = slice(i, i + n)
            acc += w * p[tuple(sl)]
        out = acc
    return out


def crop(frame, cx, cy, b, right):
    img = frame.astype(np.float64)
    h, w = img.shape[:2]
    d = b / 256.0 / 2.0
    if d > 1.1:
        img = gaussian_nearest(img, (d - 1.0) / 2.0)
    if not right:
        img = img[:, ::-1, :]
        cx = w - cx - 1.0
    ys, xs = np.mgrid[0:256, 0:256].astype(np.float64)
    sx = np.round((cx + (xs - 128.0) * b / 256.0) * 32.0) / 32.0
    sy = np.round((cy + (ys - 128.0) * b / 256.0) * 32.0) / 32.0
    x0, y0 = np.floor(sx), np.floor(sy)
    ax, ay = (sx - x0)[..., None], (sy - y0)[..., None]
    x0, y0 = x0.astype(np.int64), y0.astype(np.int64)

    def at(x, y):
        ok = (x >= 0) & (x < w) & (y >= 0) & (y < h)
        v = img[np.clip(y, 0, h - 1), np.clip(x, 0, w - 1)]
        return v * ok[..., None]

    v = (at(x0, y0) * (1 - ax) + at(x0 + 1, y0) * ax) * (1 - ay) + (at(x0, y0 + 1) * (1 - ax) + at(x0 + 1, y0 + 1) * ax) * ay
    v = (v - MEAN) / STD
    return v.transpose(2, 0, 1)


def load_npy(path):
    return np.load(path)


if __name__ == "__main__":
    d = sys.argv[1]
    frame = np.load(os.path.join(d, "frame.npy"))
    cases = json.load(open(os.path.join(d, "cases.json")))
    out = []
    for i, c in enumerate(cases):
        ours = load_npy(os.path.join(d, f"crop_{i}.npy")).reshape(3, 256, 256)
        ref = crop(frame, c["cx"], c["cy"], c["size"], c["right"])
        out.append(float(np.abs(ours - ref).max()))
    print(json.dumps(out))
