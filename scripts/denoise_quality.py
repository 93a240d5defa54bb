#!/usr/bin/env python3
"""Denoising measured against the simulator's labels: signal kept and noise removed per filter.

Usage: scripts/denoise_quality.py [--chromadvs PATH] [--work DIR] [--duration S] [--seed N] [--markdown]
Needs only the Python standard library and a built chromadvs (`cargo build --release`).

The scene is a moving ColorChecker (stimulus:checker) on davis346-color at 346x260 with
`--realism typical` pixels, mixed with the noise of a static scene (the chart's first frame held
still, simulated with the same pixels and another seed, so every one of its events is noise):

    chromadvs simulate stimulus:checker --sensor davis346-color --size 346x260 --realism typical \
        --seed N --duration D --save-frames truth/ --noise-labels moving.labels.npy -o moving.txt
    chromadvs simulate still/ --fps 100 --sensor davis346-color --realism typical --seed N+1 \
        --noise-labels still.labels.npy -o still.txt          (still/: truth/frames/000000.png, repeated)

The two streams are merged by time (labels alongside), and each filter runs on the mixture:

    chromadvs filter mixed.txt -o out.txt --method M --labels mixed.labels.npy --json

Signal kept = kept signal events / signal events; noise removed = removed noise events (shot noise,
leak, hot pixel, of both streams) / noise events. Everything is seeded: a rerun gives the same table.
"""

import argparse
import heapq
import json
import pathlib
import shutil
import subprocess
import sys

METHODS = [
    ("hot", []),
    ("refractory", []),
    ("activity", []),
    ("activity", ["--ba-polarity", "any"]),
    ("activity", ["--ba-neighbours", "adjacent"]),
    ("activity", ["--ba-support", "2"]),
    ("activity", ["--ba-window-ms", "10"]),
    ("default", []),
    ("all", []),
]
SIZE = "346x260"


def run(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"denoise_quality.py: failed ({p.returncode}): {' '.join(map(str, cmd))}\n{p.stderr.strip()}")
    return p.stdout


def read_labels(path):
    data = path.read_bytes()
    header_len = int.from_bytes(data[8:10], "little")
    return data[10 + header_len :]


def write_labels(path, labels):
    d = "{'descr': '|u1', 'fortran_order': False, 'shape': (%d,), }" % len(labels)
    pad = 64 - (10 + len(d) + 1) % 64
    d = d + " " * pad + "\n"
    path.write_bytes(b"\x93NUMPY\x01\x00" + len(d).to_bytes(2, "little") + d.encode() + bytes(labels))


def events(path, labels):
    """(t, source, line) per event line, with its label."""
    i = 0
    with open(path) as f:
        for line in f:
            if line.startswith("#"):
                continue
            yield float(line.split(None, 1)[0]), line, labels[i]
            i += 1


def merge(moving, still, out):
    header = [l for l in open(moving) if l.startswith("#")]
    a = events(moving, read_labels(moving.with_suffix(".labels.npy")))
    b = events(still, read_labels(still.with_suffix(".labels.npy")))
    labels = bytearray()
    with open(out, "w") as f:
        f.writelines(header)
        for _, line, label in heapq.merge(a, b, key=lambda e: e[0]):
            f.write(line)
            labels.append(label)
    write_labels(out.with_suffix(".labels.npy"), labels)
    return labels


def measure(exe, work, duration, seed):
    """Simulates, mixes and filters; returns the label counts and one row per filter."""
    work = pathlib.Path(work)
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    common = ["--sensor", "davis346-color", "--realism", "typical", "-q"]
    # The stimulus at the sensor's own size; the still frames are its first truth frame, same size.
    moving, still = work / "moving.txt", work / "still.txt"
    run([exe, "simulate", "stimulus:checker", *common, "--size", SIZE, "--seed", str(seed), "--duration", str(duration),
         "--save-frames", str(work / "truth"), "--noise-labels", str(moving.with_suffix(".labels.npy")),
         "-o", str(moving)])
    frames = work / "still"
    frames.mkdir()
    first = work / "truth" / "frames" / "000000.png"
    for k in range(int(round(duration * 100)) + 1):
        shutil.copy(first, frames / f"{k:06d}.png")
    run([exe, "simulate", str(frames), "--fps", "100", *common, "--seed", str(seed + 1),
         "--noise-labels", str(still.with_suffix(".labels.npy")), "-o", str(still)])
    still_labels = read_labels(still.with_suffix(".labels.npy"))
    if still_labels.count(0):
        sys.exit(f"denoise_quality.py: the still scene has {still_labels.count(0)} signal events")
    mixed = work / "mixed.txt"
    labels = merge(moving, still, mixed)
    counts = [labels.count(v) for v in range(4)]
    rows = []
    for method, extra in METHODS:
        # One scratch output, replaced by each method (filter keeps an existing file without --overwrite).
        out = run([exe, "filter", str(mixed), "-o", str(work / "out.txt"), "--overwrite", "--method", method,
                   *extra, "--labels", str(mixed.with_suffix(".labels.npy")), "--json", "-q"])
        r = json.loads(out)
        sc = r["labels"]
        removed = {}
        for c in sc["classes"][1:]:
            removed[c["label"]] = f"{100 * (1 - c['kept'] / c['events']):.1f} %" if c["events"] else "–"
        rows.append({
            "method": method + (" " + " ".join(extra) if extra else ""),
            "filters": r["denoise"]["filters"],
            "signal_kept": sc["signal_kept_fraction"],
            "noise_removed": sc["noise_removed_fraction"],
            "removed": removed,
            "hot_pixels": r["denoise"]["hot_pixels"],
        })
    return counts, rows


def markdown(counts, rows, duration, seed):
    """The QUALITY.md section, as lines."""
    L = ["## Denoising: signal kept and noise removed, against the simulator's labels\n",
         f"Produced by `scripts/denoise_quality.py --duration {duration} --seed {seed} --markdown` (also run by "
         "`scripts/quality.py`). A moving ColorChecker (`stimulus:checker`, davis346-color at 346×260, "
         f"`--realism typical`, {duration} s) mixed with the noise of the same pixels watching the chart held "
         "still (its first frame repeated at 100 frames/s, another seed); every event labelled by `simulate --noise-labels` (signal, shot noise, leak, hot "
         "pixel), then `chromadvs filter mixed.txt --method M --labels mixed.labels.npy`. Signal kept = kept "
         "signal events / signal events; noise removed = removed noise events / noise events, all kinds and "
         "both streams together.\n",
         f"Events: {sum(counts)}: signal {counts[0]}, shot noise {counts[1]}, leak {counts[2]}, "
         f"hot pixel {counts[3]}.\n",
         "| `--method` | filters | signal kept | noise removed | shot noise removed | leak removed | "
         "hot-pixel events removed | hot pixels found |",
         "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        rm = r["removed"]
        L.append(f"| `{r['method']}` | {r['filters']} | {100 * r['signal_kept']:.2f} % | "
                 f"{100 * r['noise_removed']:.2f} % | {rm['shot noise']} | {rm['leak']} | {rm['hot pixel']} | "
                 f"{r['hot_pixels']} |")
    L.append("")
    d = next(r for r in rows if r["method"] == "default")
    met = d["signal_kept"] >= 0.95 and d["noise_removed"] >= 0.80
    L.append(f"Target (issue 13): the default filters keep ≥ 95 % of the signal and remove ≥ 80 % of the noise "
             f"here. Measured: {100 * d['signal_kept']:.2f} % kept, {100 * d['noise_removed']:.2f} % removed: "
             f"{'met' if met else '**not met**'}.\n")
    return L


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--chromadvs", default="target/release/chromadvs")
    ap.add_argument("--work", default="target/denoise-quality")
    ap.add_argument("--duration", type=float, default=1.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--markdown", action="store_true", help="print the QUALITY.md section")
    a = ap.parse_args()
    counts, rows = measure(a.chromadvs, a.work, a.duration, a.seed)
    if a.markdown:
        print("\n".join(markdown(counts, rows, a.duration, a.seed)))
        return
    print(f"events: {sum(counts)} (signal {counts[0]}, shot noise {counts[1]}, leak {counts[2]}, "
          f"hot pixel {counts[3]})")
    for r in rows:
        print(f"{r['method']:36s} signal kept {100 * r['signal_kept']:6.2f} %  noise removed "
              f"{100 * r['noise_removed']:6.2f} %  removed: {r['removed']}; {r['hot_pixels']} hot pixels")


if __name__ == "__main__":
    main()
