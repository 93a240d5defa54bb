"""Simulate a colour video held in a NumPy array, then reconstruct colour frames from its events.

    python examples/python/simulate_and_reconstruct.py [OUT.npz]
"""
import sys

import numpy as np

import chromadvs

# A 1 s video, 64 x 48 at 100 frames/s: a red disc moving right over a grey-blue gradient.
t = np.arange(100) / 100.0
yy, xx = np.mgrid[0:48, 0:64]
video = np.empty((100, 48, 64, 3), np.uint8)
for k, tk in enumerate(t):
    video[k] = np.stack([40 + xx, 60 + xx, 120 + 0 * xx], -1)
    video[k][(xx - 10 - 40 * tk) ** 2 + (yy - 24) ** 2 < 64] = (220, 30, 30)

events = chromadvs.simulate(video, t, sensor="davis346-color", seed=1)
print(events, "ON fraction", events.p.mean().round(3))
frames, times = chromadvs.reconstruct(events, "naive", init="gray", bin_ms=20, start_s=0.0)
print("reconstructed", frames.shape, "at", times[:3], "...")
if len(sys.argv) > 1:
    np.savez_compressed(sys.argv[1], frames=frames, times=times)
