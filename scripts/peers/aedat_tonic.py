"""Decode an AEDAT 2.0 or 3.1 file with tonic (the independent peer) and write the events as raw columns.

Usage: aedat_tonic.py MODE FILE OUTDIR [WIDTH HEIGHT]

MODE
  davis346  tonic.io.read_davis_346 (tonic's own DAVIS346 decoder, coordinates flipped to a top-left origin).
  aedat2    tonic.io.read_aedat_header_from_file + get_aer_events_from_file (tonic parses the header and the
            big-endian records), then the jAER address layout named by the file's '# AEChip:' line is applied
            here: DAVIS (y bits 30-22, x bits 21-12, polarity bit 11, DVS only when bits 31 and 10 are clear) or
            DVS128 (y bits 14-8, x bits 7-1, raw polarity 0 = ON, bit 15 special), both flipped to top-left with
            the sensor size given as WIDTH HEIGHT. (tonic 1.7's read_dvs_128 cannot run: it unpacks
            two values from a function that returns three.)
  aedat3    tonic.io.read_aedat_header_from_file + get_aer_events_from_file (little-endian packets), then the
            libcaer polarity layout (valid bit 0, polarity bit 1, y bits 2-16, x bits 17-31); tonic keeps only the
            32-bit timestamps and ignores each packet's overflow counter, so t is the low 31 bits.

Writes OUTDIR/t.i64, x.u16, y.u16, p.u8 (little-endian) and prints "events N version V", then one line
"sha3 T X Y ON" with faery's SHA3-224 digests of the columns (t as u64, x and y as u16, on as u8, little-endian).
"""

import hashlib
import os
import sys

import numpy as np
import tonic.io as tio


DIGESTS = []


def write(outdir, t, x, y, p):
    os.makedirs(outdir, exist_ok=True)
    cols = [
        ("t.i64", np.asarray(t).astype("<i8"), "<u8"),
        ("x.u16", np.asarray(x).astype("<u2"), "<u2"),
        ("y.u16", np.asarray(y).astype("<u2"), "<u2"),
        ("p.u8", np.asarray(p).astype("u1"), "u1"),
    ]
    for name, a, digest_type in cols:
        a.tofile(os.path.join(outdir, name))
        DIGESTS.append(hashlib.sha3_224(a.astype(digest_type).tobytes()).hexdigest())


def chip_class(path):
    with open(path, "rb") as f:
        for line in f:
            if not line.startswith(b"#"):
                break
            if line.startswith(b"# AEChip:"):
                return line.split(b":", 1)[1].strip().decode()
            if line.strip() == b"#End Of ASCII Header":
                break
    return ""


def main():
    mode, path, outdir = sys.argv[1], sys.argv[2], sys.argv[3]
    if mode == "davis346":
        shape, _start, ev = tio.read_davis_346(path)
        assert shape == (346, 260), shape
        write(outdir, ev["t"], ev["x"], ev["y"], ev["p"])
        print(f"events {len(ev)} version 2.0")
        print("sha3 " + " ".join(DIGESTS))
        return
    version, data_start, _start = tio.read_aedat_header_from_file(path)
    raw = tio.get_aer_events_from_file(path, version, data_start)
    a = raw["address"].astype(np.uint32)
    ts = raw["timeStamp"].astype(np.int64)
    if mode == "aedat2":
        w, h = int(sys.argv[4]), int(sys.argv[5])
        if chip_class(path).endswith("DVS128"):
            keep = (a & 0x8000) == 0
            xr, yr = (a >> 1) & 0x7F, (a >> 8) & 0x7F
            on = (a & 1) == 0
        else:
            keep = (a & 0x80000400) == 0
            xr, yr = (a >> 12) & 0x3FF, (a >> 22) & 0x1FF
            on = (a >> 11) & 1 == 1
        write(outdir, ts[keep], (w - 1) - xr[keep], (h - 1) - yr[keep], on[keep])
    elif mode == "aedat3":
        keep = (a & 1) == 1
        write(outdir, ts[keep] & 0x7FFFFFFF, a[keep] >> 17, (a[keep] >> 2) & 0x7FFF, (a[keep] >> 1) & 1)
    else:
        raise SystemExit(f"unknown mode {mode}")
    print(f"events {int(keep.sum())} version {version}")
    print("sha3 " + " ".join(DIGESTS))


if __name__ == "__main__":
    main()
