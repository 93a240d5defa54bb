"""Write packed events as dvs_msgs/EventArray messages with the pure-Python rosbags package.

Usage: ros_rosbags_write.py IN.bin WIDTH HEIGHT STORAGE OUT [FRAMES.bin ENCODING]

IN.bin holds packed 13-byte records: t (uint64 LE, µs), x, y (uint16 LE), on (uint8). STORAGE is `bag`,
`bag-lz4` or `bag-bz2` (a ROS 1 bag at OUT, rosbags.rosbag1, chunks uncompressed or compressed) or `db3`
or `mcap` (a rosbag2 folder at OUT, rosbags.rosbag2, SQLite or MCAP storage, CDR). Messages of 1000
events each go to /dvs/events, stamped with their last event's time, with the types registered from the
dvs_msgs definitions (as ESIM and rpg_dvs_ros publish them).

With FRAMES.bin (records: stamp uint64 LE µs, width, height uint32 LE, then one uint8 value per pixel,
row-major) the images also go to /dvs/image_raw as sensor_msgs/Image, each after the event messages
stamped before it, in ENCODING: `mono8`, `bayer_grbg8` (the values as they are), `mono16` (value · 257,
big-endian, `is_bigendian` 1) or `rgb8` / `bgr8` (R = v, G = 255 − v, B = v / 2 rounded down), every
row padded with 3 bytes (so `step` is more than a row).
"""

import sys
from pathlib import Path

import numpy as np

PACKED = np.dtype([("t", "<u8"), ("x", "<u2"), ("y", "<u2"), ("on", "u1")])
EVENT_ROS1 = "uint16 x\nuint16 y\ntime ts\nbool polarity\n"
EVENT_ROS2 = "uint16 x\nuint16 y\nbuiltin_interfaces/Time ts\nbool polarity\n"
ARRAY = "std_msgs/Header header\nuint32 height\nuint32 width\ndvs_msgs/Event[] events\n"
PER_MESSAGE = 1000


def main() -> None:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    src, width, height, storage, out = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4], sys.argv[5]
    ev = np.fromfile(src, dtype=PACKED)
    ros1 = storage.startswith("bag")
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    types = dict(get_types_from_msg(EVENT_ROS1 if ros1 else EVENT_ROS2, "dvs_msgs/msg/Event"))
    types.update(get_types_from_msg(ARRAY, "dvs_msgs/msg/EventArray"))
    store.register(types)
    Event = store.types["dvs_msgs/msg/Event"]
    EventArray = store.types["dvs_msgs/msg/EventArray"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]

    def time(us: int):
        return Time(sec=int(us // 1_000_000), nanosec=int(us % 1_000_000) * 1000)

    Image = store.types["sensor_msgs/msg/Image"]
    frames = []
    if len(sys.argv) > 6:
        raw, encoding = Path(sys.argv[6]).read_bytes(), sys.argv[7]
        at = 0
        while at < len(raw):
            t = int(np.frombuffer(raw, "<u8", 1, at)[0])
            fw, fh = (int(v) for v in np.frombuffer(raw, "<u4", 2, at + 8))
            v = np.frombuffer(raw, np.uint8, fw * fh, at + 16).reshape(fh, fw)
            at += 16 + fw * fh
            if encoding == "mono16":
                px = (v.astype(np.uint16) * 257).astype(">u2").view(np.uint8).reshape(fh, fw * 2)
            elif encoding in ("rgb8", "bgr8"):
                r, g, b = v, 255 - v, v // 2
                px = np.stack([r, g, b] if encoding == "rgb8" else [b, g, r], axis=2).reshape(fh, fw * 3)
            else:
                px = v
            step = px.shape[1] + 3
            data = np.zeros((fh, step), np.uint8)
            data[:, : px.shape[1]] = px
            stamp = time(t)
            header = Header(seq=len(frames), stamp=stamp, frame_id="") if ros1 else Header(stamp=stamp, frame_id="")
            frames.append((t, Image(
                header=header, height=fh, width=fw, encoding=encoding, is_bigendian=int(encoding == "mono16"),
                step=step, data=data.reshape(-1),
            )))

    def messages():
        for k, i in enumerate(range(0, len(ev), PER_MESSAGE)):
            part = ev[i : i + PER_MESSAGE]
            events = [Event(x=int(e["x"]), y=int(e["y"]), ts=time(int(e["t"])), polarity=bool(e["on"])) for e in part]
            stamp = time(int(part["t"][-1]))
            header = Header(seq=k, stamp=stamp, frame_id="") if ros1 else Header(stamp=stamp, frame_id="")
            msg = EventArray(header=header, height=height, width=width, events=events)
            while frames and frames[0][0] < int(part["t"][0]):
                t, image = frames.pop(0)
                yield t * 1000, image
            yield int(part["t"][-1]) * 1000, msg
        for t, image in frames:
            yield t * 1000, image

    if ros1:
        from rosbags.rosbag1 import Writer

        w = Writer(Path(out))
        if storage != "bag":
            w.set_compression(Writer.CompressionFormat.LZ4 if storage == "bag-lz4" else Writer.CompressionFormat.BZ2)
        with w:
            conn = w.add_connection("/dvs/events", "dvs_msgs/msg/EventArray", typestore=store)
            image = w.add_connection("/dvs/image_raw", "sensor_msgs/msg/Image", typestore=store) if frames else None
            for t, msg in messages():
                ty = msg.__msgtype__
                w.write(image if ty.endswith("Image") else conn, t, store.serialize_ros1(msg, ty))
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.SQLITE3 if storage == "db3" else StoragePlugin.MCAP
        with Writer(Path(out), version=9, storage_plugin=plugin) as w:
            conn = w.add_connection("/dvs/events", "dvs_msgs/msg/EventArray", typestore=store)
            image = w.add_connection("/dvs/image_raw", "sensor_msgs/msg/Image", typestore=store) if frames else None
            for t, msg in messages():
                ty = msg.__msgtype__
                w.write(image if ty.endswith("Image") else conn, t, store.serialize_cdr(msg, ty))


if __name__ == "__main__":
    main()
