#!/usr/bin/env python3
"""Trains chromadvs' colour reconstruction network (``reconstruct --method learned``) from scratch.

One command does everything (``training/train.sh`` runs it under ``nice``)::

    python training/train.py all --work WORK_DIR

Steps (each can be run alone; each is resumable):

``images``   exports the sample images that scikit-image ships (``skimage.data``; no download) to
             ``WORK/images`` as 8-bit RGB PNG.
``data``     runs ``chromadvs-datagen`` (training/datagen, a Rust binary over the chromadvs library)
             to simulate the training and validation sequences into ``WORK/train`` and ``WORK/val``.
``train``    trains ChromaNet (below) with Adam, checkpointing to ``WORK/checkpoint.pt`` every
             ``--checkpoint-every`` steps; a run that finds a checkpoint continues from it.
             Each batch is ``--batch`` whole sequences from a blind start (zero state), each cut
             to a random ``--crop``, run with truncated backpropagation through time: one
             optimiser step per ``--length`` frames, the state carried on (detached), so the
             network learns both the blind start and to run on from its own state. The
             learning rate follows a cosine schedule over ``--steps`` or ``--time-budget``
             seconds, whichever ends first.
``export``   writes the trained weights as ONNX (``--onnx``, the file the Rust library embeds),
             the Rust-vs-PyTorch equivalence fixture and the metrics for the model card.

No video is used anywhere: the scenes are still images and procedural textures moved by random
homographies. Test videos (``shared/data/video``) are never read here.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

REPO = Path(__file__).resolve().parent.parent
DEFAULT_ONNX = REPO / "crates/chromadvs/src/reconstruct/learned/chromanet.onnx"
FIXTURE_DIR = REPO / "crates/chromadvs/src/reconstruct/learned/testdata"

BINS = 5
PLANES = 4
INPUT_CHANNELS = PLANES * BINS + 1  # must match reconstruct/learned/voxel.rs


# ----------------------------------------------------------------------------------------------
# The network
# ----------------------------------------------------------------------------------------------


class ConvGRU(nn.Module):
    """A convolutional GRU cell (as FireNet's): update and reset gates and the candidate are 3x3
    convolutions of the input and the hidden state."""

    def __init__(self, cin: int, ch: int):
        super().__init__()
        self.gates = nn.Conv2d(cin + ch, 2 * ch, 3, padding=1)
        self.cand = nn.Conv2d(cin + ch, ch, 3, padding=1)

    def forward(self, x, h):
        zr = torch.sigmoid(self.gates(torch.cat([x, h], 1)))
        z, r = zr.chunk(2, 1)
        c = torch.tanh(self.cand(torch.cat([x, r * h], 1)))
        return h + z * (c - h)


class ChromaNet(nn.Module):
    """A recurrent U-Net of the E2VID/FireNet class on the half-resolution CFA planes.

    Input (N, 21, H/2, W/2): per-CFA-channel voxel grids (R, G, B, X) of 5 bins and the RGBW flag
    plane. Three levels, at 1/2, 1/4 and 1/8 of the sensor's resolution; ConvGRUs at the two coarse
    levels hold the state from frame to frame; the output (N, 12, H/2, W/2) is sRGB in [0, 1] for
    each of the four pixels of a 2x2 tile (channel 3 * p + c for tile position p = x%2 + 2 (y%2)
    and colour c), i.e. full-resolution sRGB after depth-to-space.
    """

    def __init__(self, c1: int = 16, c2: int = 32, c3: int = 40):
        super().__init__()
        self.widths = (c1, c2, c3)
        self.head = nn.Conv2d(INPUT_CHANNELS, c1, 3, padding=1)
        self.down1 = nn.Conv2d(c1, c2, 3, stride=2, padding=1)
        self.gru2 = ConvGRU(c2, c2)
        self.down2 = nn.Conv2d(c2, c3, 3, stride=2, padding=1)
        self.gru3 = ConvGRU(c3, c3)
        self.up2 = nn.Conv2d(c3, c2, 3, padding=1)
        self.up1 = nn.Conv2d(c2, c1, 3, padding=1)
        self.res_a = nn.Conv2d(c1, c1, 3, padding=1)
        self.res_b = nn.Conv2d(c1, c1, 3, padding=1)
        self.pred = nn.Conv2d(c1, 12, 1)

    def initial_state(self, n: int, rows: int, cols: int):
        _, c2, c3 = self.widths
        return (
            torch.zeros(n, c2, rows // 2, cols // 2),
            torch.zeros(n, c3, rows // 4, cols // 4),
        )

    def forward(self, x, h2, h3):
        a1 = F.relu(self.head(x))
        a2 = F.relu(self.down1(a1))
        h2 = self.gru2(a2, h2)
        a3 = F.relu(self.down2(h2))
        h3 = self.gru3(a3, h3)
        u2 = F.relu(self.up2(upsample2(h3))) + h2
        u1 = F.relu(self.up1(upsample2(u2))) + a1
        r = u1 + self.res_b(F.relu(self.res_a(u1)))
        return torch.sigmoid(self.pred(F.relu(r))), h2, h3


class FireNet(nn.Module):
    """FireNet (Scheerlinck et al. 2020) as the research notes give it: a 3x3 head (5 -> 16), a
    ConvGRU, a residual block, a second ConvGRU, a residual block and a 1x1 prediction, all at
    full resolution with 16 channels (about 38 k parameters). Only used for timing."""

    def __init__(self, ch: int = 16, bins: int = 5):
        super().__init__()
        self.head = nn.Conv2d(bins, ch, 3, padding=1)
        self.g1 = ConvGRU(ch, ch)
        self.r1a = nn.Conv2d(ch, ch, 3, padding=1)
        self.r1b = nn.Conv2d(ch, ch, 3, padding=1)
        self.g2 = ConvGRU(ch, ch)
        self.r2a = nn.Conv2d(ch, ch, 3, padding=1)
        self.r2b = nn.Conv2d(ch, ch, 3, padding=1)
        self.pred = nn.Conv2d(ch, 1, 1)

    def forward(self, x, h1, h2):
        a = F.relu(self.head(x))
        h1 = self.g1(a, h1)
        a = h1 + self.r1b(F.relu(self.r1a(h1)))
        h2 = self.g2(a, h2)
        a = h2 + self.r2b(F.relu(self.r2a(h2)))
        return torch.sigmoid(self.pred(a)), h1, h2


def upsample2(x):
    """Nearest-neighbour 2x upsampling, exactly ``F.interpolate(x, scale_factor=2, mode="nearest")``,
    written as two concatenations and reshapes: exported to ONNX as Concat and Reshape, which tract
    runs as copies. tract's Resize took 55 % of a step (73 of 134 ms at 346 x 260 on one thread) and
    a broadcast (Expand) 22 ms; the concatenations take about 4 ms."""
    n, c, h, w = x.shape
    x = torch.cat([x[..., None], x[..., None]], -1).reshape(n, c, h, 2 * w)
    return torch.cat([x[:, :, :, None], x[:, :, :, None]], 3).reshape(n, c, 2 * h, 2 * w)


def depth_to_space(y):
    """(N, 12, h, w) tile outputs to (N, 3, 2h, 2w) full-resolution sRGB."""
    n, _, h, w = y.shape
    y = y.view(n, 2, 2, 3, h, w)  # position p = dx + 2 dy -> (dy, dx)
    return y.permute(0, 3, 4, 1, 5, 2).reshape(n, 3, 2 * h, 2 * w)


def params(m: nn.Module) -> int:
    return sum(p.numel() for p in m.parameters())


def macs_per_tile(c1=16, c2=32, c3=40) -> int:
    """Multiply-adds of ChromaNet per half-resolution pixel (one 2x2 tile of the sensor)."""
    k = 9
    return int(
        INPUT_CHANNELS * k * c1
        + c1 * k * c2 / 4
        + 3 * 2 * c2 * c2 * k / 4
        + c2 * k * c3 / 16
        + 3 * 2 * c3 * c3 * k / 16
        + c3 * k * c2 / 4
        + c2 * k * c1
        + 2 * c1 * c1 * k
        + c1 * 12
    )


# ----------------------------------------------------------------------------------------------
# Losses and metrics
# ----------------------------------------------------------------------------------------------


def luma(rgb):
    """BT.601 luma of (N, 3, H, W) sRGB, as chromadvs eval computes it."""
    return 0.299 * rgb[:, 0:1] + 0.587 * rgb[:, 1:2] + 0.114 * rgb[:, 2:3]


def _gauss(sigma=1.5, radius=5):
    x = torch.arange(-radius, radius + 1, dtype=torch.float32)
    g = torch.exp(-(x**2) / (2 * sigma**2))
    g = g / g.sum()
    return g.view(1, 1, 1, -1), g.view(1, 1, -1, 1)


_GX, _GY = _gauss()


def ssim(a, b):
    """Mean SSIM of (N, 1, H, W) images, EVREAL's settings (Gaussian sigma 1.5, data range 1),
    'valid' windows."""
    c1, c2 = 0.01**2, 0.03**2

    def blur(x):
        return F.conv2d(F.conv2d(x, _GX), _GY)

    ma, mb = blur(a), blur(b)
    va = blur(a * a) - ma * ma
    vb = blur(b * b) - mb * mb
    cov = blur(a * b) - ma * mb
    s = ((2 * ma * mb + c1) * (2 * cov + c2)) / ((ma * ma + mb * mb + c1) * (va + vb + c2))
    return s.mean()


def srgb_to_lab(rgb):
    """CIELAB (D65) of (N, 3, H, W) sRGB in [0, 1], differentiable."""
    lin = torch.where(rgb <= 0.04045, rgb / 12.92, ((rgb.clamp(min=0) + 0.055) / 1.055) ** 2.4)
    m = torch.tensor(
        [[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]], dtype=rgb.dtype
    )
    xyz = torch.einsum("ij,njhw->nihw", m, lin)
    white = torch.tensor([0.95047, 1.0, 1.08883], dtype=rgb.dtype).view(1, 3, 1, 1)
    t = xyz / white
    d = 6 / 29
    f = torch.where(t > d**3, t.clamp(min=d**3) ** (1 / 3), t / (3 * d * d) + 4 / 29)
    L = 116 * f[:, 1] - 16
    A = 500 * (f[:, 0] - f[:, 1])
    B = 200 * (f[:, 1] - f[:, 2])
    return torch.stack([L, A, B], 1)


def frame_loss(pred, target):
    """L1 of sRGB + (1 - SSIM of luma) + L1 of CIELAB / 50 (a stand-in for the colour difference
    that chromadvs eval scores as CIEDE2000)."""
    l1 = (pred - target).abs().mean()
    s = ssim(luma(pred), luma(target))
    lab = (srgb_to_lab(pred) - srgb_to_lab(target)).abs().mean() / 50.0
    return l1 + (1.0 - s) + lab, {"l1": l1.item(), "ssim": s.item(), "lab": lab.item() * 50.0}


# ----------------------------------------------------------------------------------------------
# Data
# ----------------------------------------------------------------------------------------------


class Sequences:
    """The sequences under a data folder, read through memory maps."""

    def __init__(self, root: Path):
        self.dirs = sorted(p for p in root.iterdir() if (p / "meta.json").exists())
        if not self.dirs:
            sys.exit(f"train.py: error: {root}: no sequences (run the 'data' step)")

    def __len__(self):
        return len(self.dirs)

    def load(self, i: int):
        d = self.dirs[i]
        return np.load(d / "voxels.npy", mmap_mode="r"), np.load(d / "frames.npy", mmap_mode="r")

    def meta(self, i: int):
        return json.loads((self.dirs[i] / "meta.json").read_text())


def batch(seqs: Sequences, rng: np.random.Generator, n: int, crop: tuple[int, int] | None = None):
    """n whole sequences (every one starts blind at its first frame, as a reconstruction does),
    each cut to a random `crop` (rows, cols) of tiles (multiples of 4) when given: (T, N, C, h, w)
    voxels and (T, N, 3, 2h, 2w) sRGB truth in [0, 1]."""
    xs, ys = [], []
    for _ in range(n):
        vox, frames = seqs.load(int(rng.integers(len(seqs))))
        rows, cols = vox.shape[2:]
        ch, cw = crop if crop else (rows, cols)
        ch, cw = min(ch, rows), min(cw, cols)
        r0 = int(rng.integers(0, rows - ch + 1))
        c0 = int(rng.integers(0, cols - cw + 1))
        xs.append(np.asarray(vox[:, :, r0 : r0 + ch, c0 : c0 + cw], dtype=np.float32))
        ys.append(np.asarray(frames[:, 2 * r0 : 2 * (r0 + ch), 2 * c0 : 2 * (c0 + cw)], dtype=np.float32) / 255.0)
    t = min(len(x) for x in xs)
    x = torch.from_numpy(np.stack([a[:t] for a in xs], 1))
    y = torch.from_numpy(np.stack([a[:t] for a in ys], 1)).permute(0, 1, 4, 2, 3)
    return x, y


def run_sequence(net: ChromaNet, x, state=None):
    """Runs (T, N, C, h, w) voxels through the network from `state` (None: zero, a blind start);
    (T, N, 3, 2h, 2w) and the state after the last frame."""
    t, n, _, h, w = x.shape
    h2, h3 = net.initial_state(n, h, w) if state is None else state
    out = []
    for k in range(t):
        y, h2, h3 = net(x[k], h2, h3)
        out.append(depth_to_space(y))
    return torch.stack(out), (h2, h3)


# ----------------------------------------------------------------------------------------------
# Steps
# ----------------------------------------------------------------------------------------------


def step_images(work: Path):
    """The colour and grey sample images of skimage.data (shipped in the wheel) as RGB PNGs."""
    import skimage
    from PIL import Image

    src = Path(skimage.data.__file__).parent
    out = work / "images"
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for p in sorted(src.iterdir()):
        if p.suffix.lower() not in (".png", ".jpg", ".jpeg"):
            continue
        img = Image.open(p)
        if img.mode in ("RGBA", "LA", "P"):
            img = img.convert("RGBA")
            bg = Image.new("RGBA", img.size, (255, 255, 255, 255))
            img = Image.alpha_composite(bg, img)
        img = img.convert("RGB") if img.mode not in ("L",) else img.convert("RGB")
        img.save(out / (p.stem + ".png"))
        names.append(p.name)
    print(f"images: {len(names)} from {src}: {', '.join(names)}")


def step_data(work: Path, args):
    images = work / "images"
    if not images.exists():
        step_images(work)
    sets = (
        ("train", 1, args.train_sequences, args.train_frames, args.train_size),
        ("val", 2, args.val_sequences, args.val_frames, args.val_size),
    )
    if all(len(list((work / name).glob("seq_*/meta.json"))) >= count for name, _, count, _, _ in sets):
        print("data: every sequence is there already")
        return
    subprocess.run(
        ["cargo", "build", "--release", "-p", "chromadvs-datagen"], cwd=REPO, check=True
    )
    exe = REPO / "target/release/chromadvs-datagen"
    for name, seed, count, frames, size in sets:
        cmd = [str(exe), "--images", str(images), "--out", str(work / name), "--sequences", str(count),
               "--frames", str(frames), "--size", size, "--seed", str(seed)]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, check=True)


def evaluate(net: ChromaNet, seqs: Sequences, limit: int | None = None):
    """SSIM of luma and mean CIEDE2000 over every frame of the validation sequences, computed as
    chromadvs eval does (skimage's SSIM with EVREAL's settings and deltaE_ciede2000 on 8-bit
    frames), split by sensor and realism."""
    from skimage.color import deltaE_ciede2000, rgb2lab
    from skimage.metrics import structural_similarity

    net.eval()
    rows = {}
    with torch.no_grad():
        for i in range(len(seqs) if limit is None else min(limit, len(seqs))):
            vox, frames = seqs.load(i)
            meta = seqs.meta(i)
            x = torch.from_numpy(np.asarray(vox, dtype=np.float32))[:, None]
            y = run_sequence(net, x)[0][:, 0].permute(0, 2, 3, 1).numpy()
            h, w = frames.shape[1:3]
            pred8 = np.round(np.clip(y[:, :h, :w], 0, 1) * 255) / 255.0
            truth = np.asarray(frames, dtype=np.float64) / 255.0
            key = f"{meta['sensor']} {meta['realism']}"
            for p, t in zip(pred8, truth):
                lp = 0.299 * p[..., 0] + 0.587 * p[..., 1] + 0.114 * p[..., 2]
                lt = 0.299 * t[..., 0] + 0.587 * t[..., 1] + 0.114 * t[..., 2]
                s = structural_similarity(lp, lt, gaussian_weights=True, sigma=1.5,
                                          use_sample_covariance=False, data_range=1.0)
                de = float(deltaE_ciede2000(rgb2lab(t), rgb2lab(p)).mean())
                rows.setdefault(key, []).append((s, de))
                rows.setdefault("all", []).append((s, de))
    net.train()
    return {k: {"frames": len(v), "ssim": float(np.mean([a for a, _ in v])),
                "ciede2000": float(np.mean([b for _, b in v]))} for k, v in sorted(rows.items())}


def step_train(work: Path, args):
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    seqs = Sequences(work / "train")
    val = Sequences(work / "val")
    net = ChromaNet()
    opt = torch.optim.Adam(net.parameters(), lr=args.lr)
    ckpt = work / "checkpoint.pt"
    step, log, wall = 0, [], 0.0
    if ckpt.exists():
        state = torch.load(ckpt, weights_only=False)
        net.load_state_dict(state["net"])
        opt.load_state_dict(state["opt"])
        step, log, wall = state["step"], state["log"], state["wall_s"]
        print(f"resuming at step {step} ({wall:.0f} s trained so far)", flush=True)
    total = args.steps
    rng = np.random.default_rng([args.seed, step])
    print(f"ChromaNet: {params(net)} parameters, {macs_per_tile()} multiply-adds per 2x2 tile; "
          f"{len(seqs)} training and {len(val)} validation sequences", flush=True)

    def save():
        tmp = ckpt.with_suffix(".partial")
        torch.save({"net": net.state_dict(), "opt": opt.state_dict(), "step": step, "log": log,
                    "wall_s": wall, "total_steps": total, "time_budget_s": args.time_budget}, tmp)
        os.replace(tmp, ckpt)

    t_last = time.time()
    acc = []
    budget = args.time_budget or float("inf")

    def schedule():
        # Progress through the schedule: by steps, or by training time when --time-budget ends it
        # first (on a shared machine the speed varies; the log records the rate of every step).
        progress = max(step / total, wall / budget)
        lr = args.lr * min(1.0, (step + 1) / 30) * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))
        return max(lr, args.lr * 0.01)

    crop = tuple(int(v) for v in args.crop.split("x"))[::-1] if args.crop else None
    while step < total and wall < budget:
        # Truncated backpropagation through time: whole sequences from a blind start, cut into
        # chunks of --length frames, one optimiser step per chunk, the state carried (detached) from
        # chunk to chunk, so the network learns to start blind and to run on from its own state.
        x, y = batch(seqs, rng, args.batch, crop)
        state = None
        for k0 in range(0, x.shape[0], args.length):
            if step >= total or wall >= budget:
                break
            lr = schedule()
            for g in opt.param_groups:
                g["lr"] = lr
            pred, state = run_sequence(net, x[k0 : k0 + args.length], state)
            state = tuple(h.detach() for h in state)
            loss, parts = frame_loss(pred.flatten(0, 1), y[k0 : k0 + args.length].flatten(0, 1))
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
            opt.step()
            step += 1
            acc.append([loss.item(), parts["l1"], parts["ssim"], parts["lab"]])
            now = time.time()
            wall += now - t_last
            t_last = now
            if step % args.log_every == 0:
                m = np.mean(acc, 0)
                acc = []
                entry = {"step": step, "loss": m[0], "l1": m[1], "ssim": m[2], "lab_l1": m[3], "lr": lr,
                         "wall_s": wall}
                log.append(entry)
                print(f"step {step}: loss {m[0]:.4f} (l1 {m[1]:.4f}, ssim {m[2]:.3f}, lab {m[3]:.2f}), "
                      f"lr {lr:.2e}, {wall:.0f} s, {wall / step:.2f} s/step", flush=True)
            last = step == total or wall >= budget
            if step % args.checkpoint_every == 0 or last:
                if args.val_every and (step % args.val_every == 0 or last):
                    v = evaluate(net, val, args.val_limit)
                    log.append({"step": step, "val": v})
                    print(f"validation at step {step}: " + json.dumps(v), flush=True)
                    t_last = time.time()
                save()
    print(f"training done: {step} steps, {wall:.0f} s", flush=True)


def step_export(work: Path, args):
    state = torch.load(work / "checkpoint.pt", weights_only=False)
    net = ChromaNet()
    net.load_state_dict(state["net"])
    net.eval()
    export_onnx(net, Path(args.onnx))
    write_fixture(net, FIXTURE_DIR)
    val = Sequences(work / "val")
    metrics = evaluate(net, val, args.val_limit)
    out = {"steps": state["step"], "total_steps": state.get("total_steps"), "wall_s": state["wall_s"], "parameters": params(net),
           "macs_per_tile": macs_per_tile(), "validation": metrics,
           "log": [e for e in state["log"] if "val" not in e][-5:],
           "val_log": [e for e in state["log"] if "val" in e]}
    (work / "metrics.json").write_text(json.dumps(out, indent=1))
    print(json.dumps(out["validation"], indent=1))


def export_onnx(net: ChromaNet, path: Path):
    """One step of the network as ONNX: inputs voxels, h2, h3; outputs tiles, h2', h3'. The sizes
    are symbolic (the library fixes them for the sensor)."""
    _, c2, c3 = net.widths
    x = torch.zeros(1, INPUT_CHANNELS, 16, 16)
    h2, h3 = net.initial_state(1, 16, 16)
    tmp = path.with_suffix(".partial")
    torch.onnx.export(
        net, (x, h2, h3), str(tmp), dynamo=False, opset_version=13,
        input_names=["voxels", "h2", "h3"], output_names=["tiles", "h2_out", "h3_out"],
        dynamic_axes={"voxels": {2: "rows", 3: "cols"}, "h2": {2: "rows2", 3: "cols2"},
                      "h3": {2: "rows3", 3: "cols3"}},
    )
    os.replace(tmp, path)
    print(f"wrote {path} ({path.stat().st_size} bytes)")


def write_fixture(net: ChromaNet, out: Path):
    """Fixed input (three frames of random voxels at 12 x 8 tiles) and PyTorch's outputs with the
    exported weights: the Rust test runs the embedded model on the same input and compares."""
    out.mkdir(parents=True, exist_ok=True)
    g = torch.Generator().manual_seed(7)
    x = (torch.randn(3, 1, INPUT_CHANNELS, 8, 12, generator=g) * 0.3).float()
    x[:, :, -1] = 1.0  # an RGBW flag plane
    with torch.no_grad():
        h2, h3 = net.initial_state(1, 8, 12)
        ys = []
        for k in range(3):
            y, h2, h3 = net(x[k], h2, h3)
            ys.append(y)
    np.save(out / "fixture_voxels.npy", x.numpy().astype(np.float32))
    np.save(out / "fixture_tiles.npy", torch.stack(ys).numpy().astype(np.float32))
    print(f"wrote the equivalence fixture to {out}")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("step", choices=["images", "data", "train", "export", "all"])
    ap.add_argument("--work", type=Path, default=REPO / "target/learned-training")
    ap.add_argument("--train-sequences", type=int, default=1200)
    ap.add_argument("--train-frames", type=int, default=32)
    ap.add_argument("--train-size", default="96x64")
    ap.add_argument("--val-sequences", type=int, default=12)
    ap.add_argument("--val-frames", type=int, default=96)
    ap.add_argument("--val-size", default="176x144")
    ap.add_argument("--steps", type=int, default=20000, help="most training steps")
    ap.add_argument("--time-budget", type=float, default=None,
                    help="seconds of training (the learning-rate schedule follows the time used when this ends first)")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--crop", default="32x24",
                    help="random crop of each training sequence, COLSxROWS tiles of 2x2 pixels (multiples of 4)")
    ap.add_argument("--length", type=int, default=8,
                    help="frames per backpropagation chunk (the state runs on across chunks)")
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--threads", type=int, default=2, help="PyTorch threads")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--log-every", type=int, default=10)
    ap.add_argument("--checkpoint-every", type=int, default=100)
    ap.add_argument("--val-every", type=int, default=300)
    ap.add_argument("--val-limit", type=int, default=None)
    ap.add_argument("--onnx", default=str(DEFAULT_ONNX))
    args = ap.parse_args()
    work = args.work
    work.mkdir(parents=True, exist_ok=True)
    if args.step in ("images", "all"):
        step_images(work)
    if args.step in ("data", "all"):
        step_data(work, args)
    if args.step in ("train", "all"):
        step_train(work, args)
    if args.step in ("export", "all"):
        step_export(work, args)


if __name__ == "__main__":
    main()
