"""Encode events with faery as EVT 2.0, EVT 3.0 or DAT.

Usage: prophesee_faery_write.py IN.bin WIDTH HEIGHT VERSION ZERO_T0 OUT

IN.bin holds packed 13-byte records (t uint64 LE µs, x, y uint16 LE, on uint8); VERSION is evt2, evt3 or
dat2; ZERO_T0 is 1 (faery's default: subtract the first time and store it in a `% t0` / `% T0` header
line) or 0. Prints a JSON line with the event count.
"""

import json
import sys

import faery
import numpy as np

PACKED = np.dtype([("t", "<u8"), ("x", "<u2"), ("y", "<u2"), ("on", "u1")])


def main() -> None:
    src, width, height, version, zero_t0, out = sys.argv[1:7]
    packed = np.fromfile(src, dtype=PACKED)
    events = np.zeros(len(packed), dtype=faery.EVENTS_DTYPE)
    for name in ("t", "x", "y", "on"):
        events[name] = packed[name]
    events["on"] = packed["on"] != 0
    stream = faery.events_stream_from_array(events, dimensions=(int(width), int(height)))
    stream.to_file(out, version=version, zero_t0=zero_t0 == "1")
    print(json.dumps({"n": int(len(events))}))


if __name__ == "__main__":
    main()
