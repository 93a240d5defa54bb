#!/usr/bin/env python3
"""Decode and encode speed of chromadvs against faery on the same files (EVT 2.0, EVT 3.0, DAT, AEDAT 4).

Usage: scripts/bench_formats_vs_faery.py [--events N] [--repeat R] [--chromadvs PATH]
Needs faery and numpy (the .venv-peers environment made by .ci/run). Prints a Markdown table.

A synthetic stream of N events (default 10 M) on a 1280x720 sensor, time-ordered, 0-3 µs apart, random pixels
and polarities, is written once by faery in each format. Then, per format and repeat (median reported):
  - faery decode: iterate faery.events_stream_from_file(path) to the end (events are materialised as numpy chunks);
  - chromadvs decode: `chromadvs convert FILE /dev/null --format null` (decode and count, nothing written);
  - faery encode: faery.events_stream_from_array(events).to_file(path);
  - chromadvs encode: `chromadvs convert in.npy out.FORMAT` (includes reading the uncompressed .npy input).
Wall-clock times include process start-up for chromadvs (a few ms) and Python overhead for faery.
"""

import argparse
import pathlib
import statistics
import subprocess
import tempfile
import time

import faery
import numpy as np


def timed(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--events", type=int, default=10_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    root = pathlib.Path(__file__).resolve().parent.parent
    ap.add_argument("--chromadvs", default=str(root / "target/release/chromadvs"))
    a = ap.parse_args()

    rng = np.random.default_rng(7)
    n = a.events
    ev = np.zeros(n, dtype=faery.EVENTS_DTYPE)
    ev["t"] = 1_000_000 + np.cumsum(rng.integers(0, 4, n, dtype=np.uint64))
    ev["x"] = rng.integers(0, 1280, n, dtype=np.uint16)
    ev["y"] = rng.integers(0, 720, n, dtype=np.uint16)
    ev["on"] = rng.integers(0, 2, n).astype(bool)

    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        npy = tmp / "in.npy"
        # tonic-style structured array for our reader.
        ours = np.zeros(n, dtype=[("x", "<i8"), ("y", "<i8"), ("t", "<i8"), ("p", "<i8")])
        for k in ("x", "y", "t"):
            ours[k] = ev[k]
        ours["p"] = ev["on"]
        np.save(npy, ours)
        rows = []
        for fmt, ext, kwargs in [
            ("evt2", "raw", {"version": "evt2"}),
            ("evt3", "raw", {"version": "evt3"}),
            ("dat", "dat", {"version": "dat2"}),
            ("aedat4", "aedat4", {}),
        ]:
            path = tmp / f"faery_{fmt}.{ext}"
            kw = dict(kwargs)
            if fmt != "aedat4":
                kw["zero_t0"] = False
            faery_enc = timed(lambda: faery.events_stream_from_array(ev, dimensions=(1280, 720)).to_file(path, **kw), a.repeat)

            def faery_decode():
                total = 0
                for chunk in faery.events_stream_from_file(path, dimensions_fallback=(1280, 720)):
                    total += len(chunk)
                assert total == n, (fmt, total)

            faery_dec = timed(faery_decode, a.repeat)
            ours_dec = timed(
                lambda: subprocess.run(
                    [a.chromadvs, "convert", str(path), "/dev/null", "--format", "null", "--quiet",
                     "--sensor-size", "1280x720"],
                    check=True,
                ),
                a.repeat,
            )
            out = tmp / f"ours_{fmt}.{ext}"
            ours_enc = timed(
                lambda: subprocess.run(
                    [a.chromadvs, "convert", str(npy), str(out), "--format", fmt, "--quiet", "--sensor-size", "1280x720"],
                    check=True,
                ),
                a.repeat,
            )
            rows.append((fmt, n / faery_dec / 1e6, n / ours_dec / 1e6, n / faery_enc / 1e6, n / ours_enc / 1e6))
        print(f"{n} events, median of {a.repeat} runs, M events/s (wall clock)\n")
        print("| format | faery decode | chromadvs decode | faery encode | chromadvs encode (from .npy) |")
        print("|---|---|---|---|---|")
        for fmt, fd, od, fe, oe in rows:
            print(f"| {fmt} | {fd:.1f} | {od:.1f} | {fe:.1f} | {oe:.1f} |")


if __name__ == "__main__":
    main()
