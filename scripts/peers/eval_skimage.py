#!/usr/bin/env python3
"""Independent peer of `chromadvs eval`: scores a reconstruction folder against a truth folder with
scikit-image and colour-science, the way EVREAL scores grey frames, and prints JSON.

Usage: eval_skimage.py TRUTH_DIR RECON_DIR [TOLERANCE_MS]

Both folders have the layout of `chromadvs simulate --save-frames` (frames/NNNNNN.png,
timestamps.txt). Each reconstruction frame is paired with the nearest truth frame in time (ties to
the earlier one) if within the tolerance (default 1 ms). Per pair:
  mse   skimage.metrics.mean_squared_error of the BT.601 luma 0.299 R' + 0.587 G' + 0.114 B'
  ssim  skimage.metrics.structural_similarity(truth, recon, gaussian_weights=True, sigma=1.5,
        use_sample_covariance=False, data_range=1.0) of the same luma (EVREAL's call)
  delta_e00_mean  mean of colour.delta_E(Lab_truth, Lab_recon, method="CIE 2000"), with
        Lab = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(rgb), D65)
Prints {"frames": [{"recon_index", "truth_index", "mse", "ssim", "delta_e00_mean"}, ...]}.
Exits 3 with a message when scikit-image or colour-science is missing.
"""

import bisect
import json
import os
import struct
import sys
import warnings
import zlib

try:
    import numpy as np
    from skimage.metrics import mean_squared_error, structural_similarity

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import colour
except ImportError as e:  # pragma: no cover - depends on the environment
    print(f"missing peer package: {e}", file=sys.stderr)
    sys.exit(3)


def times(folder):
    with open(os.path.join(folder, "timestamps.txt"), encoding="utf-8") as f:
        return [float(line) for line in f if line.strip() and not line.lstrip().startswith("#")]


def read_png(path):
    """Decodes a non-interlaced 8- or 16-bit grey, RGB or RGBA PNG to floats in 0..1, written out
    here from the PNG specification because Pillow (and so imageio) truncates 16-bit RGB to 8 bits.
    """
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError(f"{path}: not a PNG")
    pos, idat, header = 8, b"", None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        elif kind == b"IEND":
            break
    width, height, depth, ctype, _, _, interlace = header
    channels = {0: 1, 2: 3, 4: 2, 6: 4}[ctype]
    if depth not in (8, 16) or interlace:
        raise ValueError(f"{path}: unsupported PNG (depth {depth}, interlace {interlace})")
    bpp = channels * depth // 8
    stride = width * bpp
    raw = zlib.decompress(idat)
    out = np.zeros((height, stride), dtype=np.int64)
    prev = np.zeros(stride, dtype=np.int64)
    for y in range(height):
        ftype = raw[y * (stride + 1)]
        line = np.frombuffer(raw, dtype=np.uint8, count=stride, offset=y * (stride + 1) + 1).astype(np.int64)
        if ftype == 0:
            cur = line
        elif ftype == 2:
            cur = (line + prev) & 0xFF
        else:  # Sub, Average and Paeth depend on the bytes just decoded: byte by byte.
            cur = np.zeros(stride, dtype=np.int64)
            for i in range(stride):
                a = cur[i - bpp] if i >= bpp else 0
                b = prev[i]
                c = prev[i - bpp] if i >= bpp else 0
                if ftype == 1:
                    pred = a
                elif ftype == 3:
                    pred = (a + b) // 2
                elif ftype == 4:
                    p = a + b - c
                    pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                    pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                else:
                    raise ValueError(f"{path}: bad filter type {ftype}")
                cur[i] = (line[i] + pred) & 0xFF
        out[y] = cur
        prev = cur
    if depth == 16:
        out = out[:, 0::2] * 256 + out[:, 1::2]
    img = out.reshape(height, width, channels).astype(np.float64) / float((1 << depth) - 1)
    if channels < 3:
        img = np.repeat(img[..., :1], 3, axis=-1)
    return img[..., :3]


def read_rgb(folder, k):
    return read_png(os.path.join(folder, "frames", f"{k:06d}.png"))


def nearest(sorted_times, t):
    pos = bisect.bisect_left(sorted_times, t)
    if pos == 0:
        return 0
    if pos == len(sorted_times):
        return pos - 1
    before, after = sorted_times[pos - 1], sorted_times[pos]
    return pos if after - t < t - before else pos - 1


def main():
    truth_dir, recon_dir = sys.argv[1], sys.argv[2]
    tol_s = (float(sys.argv[3]) if len(sys.argv) > 3 else 1.0) * 1e-3
    t_truth, t_recon = times(truth_dir), times(recon_dir)
    d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    weights = np.array([0.299, 0.587, 0.114])
    out = []
    for r, t in enumerate(t_recon):
        k = nearest(t_truth, t)
        if abs(t - t_truth[k]) > tol_s + 1e-9:
            continue
        a, b = read_rgb(truth_dir, k), read_rgb(recon_dir, r)
        ya, yb = np.clip(a @ weights, 0, 1), np.clip(b @ weights, 0, 1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            lab_a = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(a), d65)
            lab_b = colour.XYZ_to_Lab(colour.sRGB_to_XYZ(b), d65)
            de = colour.delta_E(lab_a, lab_b, method="CIE 2000")
        out.append(
            {
                "recon_index": r,
                "truth_index": k,
                "mse": float(mean_squared_error(ya, yb)),
                "ssim": float(
                    structural_similarity(
                        ya, yb, gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.0
                    )
                ),
                "delta_e00_mean": float(np.mean(de)),
            }
        )
    json.dump({"frames": out}, sys.stdout)
    print()


if __name__ == "__main__":
    main()
