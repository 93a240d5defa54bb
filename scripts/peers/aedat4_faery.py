"""AEDAT 4 through faery 0.7.1 (an independent Rust-backed implementation): decode a file, or write one.

Usage:
  aedat4_faery.py read FILE OUTDIR
      Decodes the first event stream of FILE with faery.events_stream_from_file and writes OUTDIR/t.i64,
      x.u16, y.u16, p.u8 (little-endian columns); prints one JSON line {"events", "dimensions"}.
  aedat4_faery.py write FILE COMPRESSION OUTDIR
      Writes FILE with faery.events_stream_from_array(...).to_file (COMPRESSION lz4, zstd or none):
      40 000 pseudo-random time-ordered events on 640x480 with pixels on the sensor edges, Unix-time
      timestamps. Writes the same columns to OUTDIR and prints {"events", "dimensions"}.
"""

import json
import os
import sys

import faery
import numpy as np

W, H = 640, 480


def write_columns(outdir, t, x, y, p):
    os.makedirs(outdir, exist_ok=True)
    np.asarray(t).astype("<i8").tofile(os.path.join(outdir, "t.i64"))
    np.asarray(x).astype("<u2").tofile(os.path.join(outdir, "x.u16"))
    np.asarray(y).astype("<u2").tofile(os.path.join(outdir, "y.u16"))
    np.asarray(p).astype("u1").tofile(os.path.join(outdir, "p.u8"))


def read(path, outdir):
    s = faery.events_stream_from_file(path)
    chunks = [a for a in s if len(a) > 0]
    ev = np.concatenate(chunks) if chunks else np.zeros(0, dtype=faery.EVENTS_DTYPE)
    write_columns(outdir, ev["t"], ev["x"], ev["y"], ev["on"])
    print(json.dumps({"events": int(len(ev)), "dimensions": list(s.dimensions())}))


def write(path, compression, outdir):
    rng = np.random.default_rng(11)
    n = 40_000
    a = np.zeros(n, dtype=faery.EVENTS_DTYPE)
    a["t"] = 1_650_000_000_000_000 + np.cumsum(rng.integers(0, 4, n))
    a["x"] = rng.integers(0, W, n)
    a["y"] = rng.integers(0, H, n)
    a["x"][::53] = W - 1
    a["y"][::59] = H - 1
    a["on"] = rng.integers(0, 2, n).astype(bool)
    c = {"lz4": ("lz4", 1), "zstd": ("zstd", 3), "none": None}[compression]
    faery.events_stream_from_array(a, dimensions=(W, H)).to_file(path, compression=c)
    write_columns(outdir, a["t"], a["x"], a["y"], a["on"])
    print(json.dumps({"events": n, "dimensions": [W, H]}))


def main():
    mode = sys.argv[1]
    if mode == "read":
        read(sys.argv[2], sys.argv[3])
    elif mode == "write":
        write(sys.argv[2], sys.argv[3], sys.argv[4])
    else:
        sys.exit(f"unknown mode {mode!r}")


if __name__ == "__main__":
    main()
