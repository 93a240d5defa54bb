#!/usr/bin/env python3
"""The Python package's overheads (issue 15), measured in one process:

1. ``chromadvs.simulate`` on in-memory ``uint8`` frames (T, 720, 1280, 3) against the library's
   ``Simulator`` alone on the same frames (converted beforehand; ``_bench_library_simulate``),
   ``threads`` threads, the better of ``--rounds`` alternating rounds each;
2. ``chromadvs.read`` of a large EVT 3.0 file (written by the CLI) and of the same events as AEDAT 4
   into NumPy against the CLI's own decode of each (``chromadvs info``, which reads every event),
   best of ``--rounds`` each.

Usage: ``PYTHONPATH=<folder with the built package> python scripts/bench_python.py --cli target/release/chromadvs``
"""

import argparse
import json
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import chromadvs
from chromadvs import _chromadvs as native


def panning_frames(n, w=1280, h=720):
    """A natural-looking scene (smooth colour blobs and edges) panned 4 px per frame, uint8 sRGB."""
    rng = np.random.default_rng(1)
    big_w = w + 4 * n
    yy, xx = np.mgrid[0:h, 0:big_w].astype(np.float32)
    img = np.zeros((h, big_w, 3), np.float32)
    for _ in range(40):
        cx, cy, r = rng.uniform(0, big_w), rng.uniform(0, h), rng.uniform(20, 160)
        col = rng.uniform(0, 1, 3)
        m = ((xx - cx) ** 2 + (yy - cy) ** 2) < r * r
        img[m] = 0.5 * img[m] + 0.5 * col
    img += 0.1 * (np.sin(xx / 7.0) * np.cos(yy / 11.0))[..., None]
    img = (np.clip(img, 0, 1) * 255).astype(np.uint8)
    return np.stack([img[:, 4 * k:4 * k + w] for k in range(n)])


def best(f, rounds):
    out = []
    for _ in range(rounds):
        t = time.perf_counter()
        r = f()
        out.append(time.perf_counter() - t)
    return min(out), r


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cli", required=True)
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--only", choices=["simulate", "read"], help="run one of the two cases")
    a = ap.parse_args()
    if a.only != "read":
        bench_simulate(a)
    if a.only != "simulate":
        bench_read(a)


def bench_simulate(a):

    frames = panning_frames(a.frames)
    times = np.arange(a.frames) / 1000.0
    opts = dict(sensor="sdavis192", threads=a.threads, seed=1)

    opts_json = json.dumps(opts)
    px = frames.shape[0] * frames.shape[1] * frames.shape[2]
    py_s, lib_s = [], []
    for _ in range(a.rounds):
        t = time.perf_counter()
        ev = chromadvs.simulate(frames, times, **opts)
        py_s.append(time.perf_counter() - t)
        s, n = native._bench_library_simulate(frames, list(times), opts_json)
        lib_s.append(s)
        assert n == len(ev), (n, len(ev))
    print(f"simulate {frames.shape} uint8, {len(ev)} events, {a.threads} threads, best of {a.rounds}:")
    print(f"  python chromadvs.simulate   {min(py_s):.3f} s  {px / min(py_s) / 1e6:.1f} Mpixel/s")
    print(f"  library Simulator alone     {min(lib_s):.3f} s  {px / min(lib_s) / 1e6:.1f} Mpixel/s")
    print(f"  python / library time       {min(py_s) / min(lib_s):.3f}")



def bench_read(a):
    with tempfile.TemporaryDirectory() as d:
        raw = Path(d) / "big.raw"
        subprocess.run([a.cli, "simulate", "stimulus:blobs", "--size", "640x480", "--fps", "2000", "--duration",
                        "1", "--theta-on", "0.05", "--theta-off", "0.05", "--quiet", "-o", str(raw)], check=True)
        aedat4 = Path(d) / "big.aedat4"
        subprocess.run([a.cli, "convert", str(raw), str(aedat4), "--quiet"], check=True)
        for name, path in (("EVT 3.0", raw), ("AEDAT 4", aedat4)):
            rd, ev = best(lambda: chromadvs.read(path), a.rounds)
            cli, _ = best(lambda: subprocess.run([a.cli, "info", str(path)], check=True, capture_output=True),
                          a.rounds)
            mb = path.stat().st_size / 1e6
            print(f"read {name} ({mb:.1f} MB, {len(ev)} events), best of {a.rounds}:")
            print(f"  python chromadvs.read       {rd:.3f} s  {len(ev) / rd / 1e6:.1f} M events/s")
            print(f"  CLI chromadvs info          {cli:.3f} s  {len(ev) / cli / 1e6:.1f} M events/s (process included)")
            print(f"  python / CLI time           {rd / cli:.3f}")
            del ev


if __name__ == "__main__":
    main()
