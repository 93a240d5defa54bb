#!/usr/bin/env python3
"""FireNet in PyTorch on the same frames as chromadvs' learned-method benchmark (the baseline of
`cargo bench -p chromadvs --bench learned`, which calls this script with the frames it timed).

FireNet's architecture (Scheerlinck et al. 2020, as in shared/research/reconstruction.md): 16
channels, a 3x3 head on a 5-bin voxel grid, ConvGRU, residual block, ConvGRU, residual block, 1x1
prediction, all at full resolution (about 38 k parameters). Random weights: only its speed matters.

Usage: bench_firenet.py VOXELS.npy THREADS...   (VOXELS: frames x 5 x H x W float32)
Prints one line per thread count: 'firenet threads=N frames=F seconds=S frames_per_s=R'.
"""

import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "training"))
from train import FireNet, params  # noqa: E402


def main():
    voxels = torch.from_numpy(np.load(sys.argv[1]))
    threads = [int(a) for a in sys.argv[2:]] or [1]
    torch.manual_seed(0)
    net = FireNet().eval()
    assert 37_000 < params(net) < 40_000, params(net)
    f, _, h, w = voxels.shape
    for n in threads:
        torch.set_num_threads(n)
        with torch.no_grad():
            h1 = torch.zeros(1, 16, h, w)
            h2 = torch.zeros(1, 16, h, w)
            for k in range(min(3, f)):  # warm-up
                net(voxels[k : k + 1], h1, h2)
            t = time.perf_counter()
            for k in range(f):
                _, h1, h2 = net(voxels[k : k + 1], h1, h2)
            dt = time.perf_counter() - t
        print(f"firenet threads={n} frames={f} seconds={dt:.3f} frames_per_s={f / dt:.1f} params={params(net)}")


if __name__ == "__main__":
    main()
