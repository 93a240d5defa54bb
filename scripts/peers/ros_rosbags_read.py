"""Read a ROS 1 bag or an MCAP file with the pure-Python rosbags package and dump its events.

Usage: ros_rosbags_read.py IN OUT.bin [FRAMES.bin]

IN is a ROS 1 bag (.bag, read with rosbags.rosbag1) or an MCAP file (.mcap, read with rosbags.rosbag2;
its metadata records are read with the mcap package). The one topic's messages are decoded with rosbags'
typestore from the definitions the file carries: dvs_msgs/EventArray directly, and
event_camera_msgs/EventPacket with encoding evt3 by handing the packets' payloads, one stream, to faery's
EVT 3.0 reader (the evt3 times are the sensor's; chromadvs' time offset, its `evt3_t0_us` metadata entry,
is added when the file has it).

OUT.bin gets one packed 13-byte record per event, in file order: t (uint64 LE, µs), x, y (uint16 LE),
on (uint8). Prints a JSON line: n, width, height, topic, msgtype, messages, and meta (the `chromadvs`
metadata record of an MCAP file, else {}); with a `sensor_msgs/Image` topic also images, image_topic,
image_msgtype and encodings.

FRAMES.bin, when given, gets each image of the one image topic, in file order, decoded here from the
message fields (rows `step` bytes apart, 16-bit samples in the byte order `is_bigendian` gives): stamp
(uint64 LE, ns), log time (uint64 LE, ns), width, height (uint32 LE), then one uint16 LE sample per pixel
of the first channel, row-major (mono and Bayer images have one).
"""

import json
import os
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

PACKED = np.dtype([("t", "<u8"), ("x", "<u2"), ("y", "<u2"), ("on", "u1")])
SEPARATOR = re.compile(r"\n=+\n")


def register(typestore, msgtype: str, msgdef: str) -> None:
    """Registers the message types a definition carries that the store lacks."""
    from rosbags.typesys import get_types_from_msg

    parts = SEPARATOR.split(msgdef)
    types = dict(get_types_from_msg(parts[0], msgtype))
    for part in parts[1:]:
        head, _, body = part.partition("\n")
        name = head.replace("MSG:", "").strip()
        if "/msg/" not in name:
            name = name.replace("/", "/msg/", 1)
        if name not in typestore.types:
            types.update(get_types_from_msg(body, name))
    typestore.register({k: v for k, v in types.items() if k not in typestore.types})


def mcap_meta(path: str) -> dict:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        for record in make_reader(f).iter_metadata():
            if record.name == "chromadvs":
                return dict(record.metadata)
    return {}


def image_record(m, log_time: int) -> bytes:
    """One FRAMES.bin record from a sensor_msgs/Image."""
    wide = m.encoding.endswith("16")
    size = 2 if wide else 1
    channels = 3 if m.encoding.startswith(("rgb", "bgr")) else 1
    if m.encoding.startswith(("rgba", "bgra")):
        channels = 4
    data = np.asarray(m.data, dtype=np.uint8)
    rows = np.stack([data[y * m.step : y * m.step + m.width * channels * size] for y in range(m.height)])
    if wide:
        rows = rows.view(">u2" if m.is_bigendian else "<u2")
    samples = rows.reshape(m.height, m.width, channels)[:, :, 0].astype("<u2")
    stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
    head = np.array([stamp, log_time], dtype="<u8").tobytes() + np.array([m.width, m.height], dtype="<u4").tobytes()
    return head + samples.tobytes()


def main() -> None:
    from rosbags.typesys import Stores, get_typestore

    src, out = sys.argv[1], sys.argv[2]
    if src.endswith(".bag"):
        from rosbags.rosbag1 import Reader

        store = get_typestore(Stores.ROS1_NOETIC)
        meta = {}
        deserialize = store.deserialize_ros1
    else:
        from rosbags.rosbag2 import Reader

        store = get_typestore(Stores.ROS2_HUMBLE)
        meta = mcap_meta(src)
        deserialize = store.deserialize_cdr
    ts, xs, ys, ps = [], [], [], []
    payload = bytearray()
    width = height = 0
    frames = bytearray()
    images = 0
    encodings = set()
    with Reader(Path(src)) as reader:
        (conn,) = [c for c in reader.connections if not c.msgtype.endswith("/Image")]
        register(store, conn.msgtype, conn.msgdef.data)
        image_conns = [c for c in reader.connections if c.msgtype.endswith("/Image")]
        messages = 0
        for c, log_time, raw in reader.messages():
            m = deserialize(raw, c.msgtype)
            if c.msgtype.endswith("/Image"):
                images += 1
                encodings.add(m.encoding)
                frames += image_record(m, log_time)
                continue
            messages += 1
            width, height = m.width, m.height
            if c.msgtype.endswith("EventArray"):
                for e in m.events:
                    ts.append(e.ts.sec * 1_000_000 + e.ts.nanosec // 1000)
                    xs.append(e.x)
                    ys.append(e.y)
                    ps.append(int(bool(e.polarity)))
            else:
                assert m.encoding == "evt3", m.encoding
                payload += bytes(m.events)
    packed = np.zeros(len(ts), dtype=PACKED)
    if ts:
        packed["t"], packed["x"], packed["y"], packed["on"] = ts, xs, ys, ps
    if payload:
        import faery

        with tempfile.TemporaryDirectory() as d:
            raw_path = os.path.join(d, "payload.raw")
            with open(raw_path, "wb") as f:
                f.write(f"% evt 3.0\n% format EVT3;height={height};width={width}\n% end\n".encode())
                f.write(payload)
            stream = faery.events_stream_from_file(raw_path)
            parts = [p for p in stream if len(p) > 0]
        events = np.concatenate(parts)
        packed = np.zeros(len(events), dtype=PACKED)
        for name in ("t", "x", "y", "on"):
            packed[name] = events[name]
        packed["t"] += int(meta.get("evt3_t0_us", "0"))
    packed.tofile(out)
    extra = {}
    if len(sys.argv) > 3:
        Path(sys.argv[3]).write_bytes(bytes(frames))
    if image_conns:
        extra = {
            "images": images,
            "image_topic": image_conns[0].topic,
            "image_msgtype": image_conns[0].msgtype,
            "encodings": sorted(encodings),
        }
    print(json.dumps({
        "n": int(len(packed)),
        "width": int(width),
        "height": int(height),
        "topic": conn.topic,
        "msgtype": conn.msgtype,
        "messages": messages,
        "meta": meta,
        **extra,
    }))


if __name__ == "__main__":
    main()
