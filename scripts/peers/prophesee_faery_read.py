"""Decode a Prophesee EVT 2.0 / EVT 3.0 (.raw) or DAT (.dat) file with faery and dump its events.

Usage: prophesee_faery_read.py IN OUT.bin [WIDTH HEIGHT]

OUT.bin gets one packed 13-byte record per event, in file order: t (uint64 LE, µs), x, y (uint16 LE),
on (uint8). WIDTH HEIGHT is the size faery falls back on when the header has none. Prints a JSON line
with the event count and the sensor size faery reports. faery adds the header's t0 to every time and
clamps EVT times to be non-decreasing.
"""

import json
import sys

import faery
import numpy as np

PACKED = np.dtype([("t", "<u8"), ("x", "<u2"), ("y", "<u2"), ("on", "u1")])


def main() -> None:
    src, out = sys.argv[1], sys.argv[2]
    kwargs = {}
    if len(sys.argv) > 4:
        kwargs["dimensions_fallback"] = (int(sys.argv[3]), int(sys.argv[4]))
    stream = faery.events_stream_from_file(src, **kwargs)
    parts = [p for p in stream if len(p) > 0]
    events = np.concatenate(parts) if parts else np.zeros(0, dtype=faery.EVENTS_DTYPE)
    packed = np.zeros(len(events), dtype=PACKED)
    for name in ("t", "x", "y", "on"):
        packed[name] = events[name]
    packed.tofile(out)
    width, height = stream.dimensions()
    print(json.dumps({"n": int(len(events)), "width": int(width), "height": int(height)}))


if __name__ == "__main__":
    main()
