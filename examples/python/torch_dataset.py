"""A PyTorch Dataset that simulates colour events on the fly from clips of frames (a sketch to adapt:
`clips` is any sequence of (frames (T, H, W, 3) uint8, times_s (T,)) pairs).

Each item is a (n_bins, H, W) voxel grid of one clip's events and the clip's last frame as the
target; the seed is the item index, so an epoch is reproducible whatever the worker count.
"""
import numpy as np
import torch

import chromadvs


class SimulatedEvents(torch.utils.data.Dataset):
    def __init__(self, clips, sensor="davis346-color", n_bins=5, **options):
        self.clips, self.sensor, self.n_bins, self.options = clips, sensor, n_bins, options

    def __len__(self):
        return len(self.clips)

    def __getitem__(self, i):
        frames, times = self.clips[i]
        ev = chromadvs.simulate(frames, times, sensor=self.sensor, seed=i, threads=1, **self.options)
        grid = chromadvs.voxel_grid(ev, n_bins=self.n_bins)  # float32, E2VID's bilinear-in-time form
        target = frames[-1].astype(np.float32) / 255.0
        return torch.from_numpy(grid), torch.from_numpy(target).permute(2, 0, 1)


if __name__ == "__main__":
    rng = np.random.default_rng(0)
    clips = [(rng.integers(0, 256, (8, 48, 64, 3), dtype=np.uint8), np.arange(8) / 100.0) for _ in range(4)]
    loader = torch.utils.data.DataLoader(SimulatedEvents(clips, realism="typical"), batch_size=2, num_workers=2)
    for grid, target in loader:
        print(grid.shape, target.shape)
