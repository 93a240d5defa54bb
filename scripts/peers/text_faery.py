"""faery 0.7.1 as the independent peer for our CSV files.

Usage:
  text_faery.py read FILE W H OUTDIR
      faery.events_stream_from_file(FILE, dimensions_fallback=(W, H)) with faery's default CSV properties
      (header row, columns t, x, y, on, t in µs, on 1 / off 0) and writes the events as OUTDIR/t.i64,
      x.u16, y.u16, p.u8. Prints "events N".
  text_faery.py write OUTDIR
      Writes a seeded stream (1280x720, time-ordered) as OUTDIR/faery.csv with faery's CSV encoder
      (events_stream_from_array(...).to_file), and the expected columns in OUTDIR/expected/.
"""

import os
import sys

import faery
import numpy as np


def write_columns(outdir, t, x, y, p):
    os.makedirs(outdir, exist_ok=True)
    np.asarray(t).astype("<i8").tofile(os.path.join(outdir, "t.i64"))
    np.asarray(x).astype("<u2").tofile(os.path.join(outdir, "x.u16"))
    np.asarray(y).astype("<u2").tofile(os.path.join(outdir, "y.u16"))
    np.asarray(p).astype("u1").tofile(os.path.join(outdir, "p.u8"))


def read(path, w, h, outdir):
    chunks = list(faery.events_stream_from_file(path, dimensions_fallback=(w, h)))
    ev = np.concatenate(chunks) if chunks else np.zeros(0, dtype=faery.EVENTS_DTYPE)
    write_columns(outdir, ev["t"], ev["x"], ev["y"], ev["on"])
    print(f"events {len(ev)}")


def write(outdir):
    os.makedirs(outdir, exist_ok=True)
    rng = np.random.default_rng(11)
    n, w, h = 30000, 1280, 720
    ev = np.zeros(n, dtype=faery.EVENTS_DTYPE)
    ev["t"] = np.cumsum(rng.integers(0, 5, n)) + 913_716_224
    ev["x"] = rng.integers(0, w, n)
    ev["y"] = rng.integers(0, h, n)
    ev["x"][::101] = w - 1
    ev["y"][::103] = h - 1
    ev["on"] = rng.integers(0, 2, n).astype(bool)
    faery.events_stream_from_array(ev, dimensions=(w, h)).to_file(os.path.join(outdir, "faery.csv"))
    write_columns(os.path.join(outdir, "expected"), ev["t"], ev["x"], ev["y"], ev["on"])
    print("faery.csv")


if __name__ == "__main__":
    if len(sys.argv) == 6 and sys.argv[1] == "read":
        read(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5])
    elif len(sys.argv) == 3 and sys.argv[1] == "write":
        write(sys.argv[2])
    else:
        sys.exit(__doc__)
