"""numpy.loadtxt as the independent peer for our text files.

Usage: text_loadtxt.py FILE OUTDIR

Loads FILE with numpy.loadtxt (the `#` header lines are comments to it), converts t from seconds to µs by
rounding, and writes OUTDIR/t.i64, x.u16, y.u16, p.u8 (little-endian). Prints "events N" and the header's
`key: value` lines as numpy never sees them (as "header KEY=VALUE"), so the caller can compare them.
"""

import os
import sys

import numpy as np


def main(path, outdir):
    a = np.loadtxt(path, comments="#", dtype=np.float64, ndmin=2)
    if a.shape[1] != 4:
        sys.exit(f"expected 4 columns, got {a.shape}")
    t = np.rint(a[:, 0] * 1e6).astype("<i8")
    os.makedirs(outdir, exist_ok=True)
    t.tofile(os.path.join(outdir, "t.i64"))
    a[:, 1].astype("<u2").tofile(os.path.join(outdir, "x.u16"))
    a[:, 2].astype("<u2").tofile(os.path.join(outdir, "y.u16"))
    a[:, 3].astype("u1").tofile(os.path.join(outdir, "p.u8"))
    print(f"events {len(a)}")
    with open(path, encoding="utf-8") as f:
        for line in f:
            if not line.startswith("#"):
                break
            key, sep, value = line[1:].strip().partition(":")
            if sep:
                print(f"header {key.strip()}={value.strip()}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
