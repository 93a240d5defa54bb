"""AEDAT 4 through dv-processing (iniVation's reference implementation): decode a file, or write one.

Usage:
  aedat4_dv.py read FILE OUTDIR
      Decodes FILE with dv.io.MonoCameraRecording: every event batch (getNextEventBatch) and every frame
      (getNextFrame). Writes OUTDIR/t.i64, x.u16, y.u16, p.u8 (little-endian event columns), OUTDIR/frames.u8
      (the frames' pixel bytes, concatenated, as dv-processing returns them) and prints one JSON line:
      {"camera", "resolution", "streams", "events_metadata", "events", "frames": [{"t", "exposure_us",
      "width", "height", "channels", "x", "y"}]}.
  aedat4_dv.py write FILE COMPRESSION OUTDIR
      Writes FILE with dv.io.MonoCameraWriter (DAVISConfig "DAVIS346_peer", 346x260, COMPRESSION one of NONE,
      LZ4, LZ4_HIGH, ZSTD, ZSTD_HIGH): 30 000 pseudo-random time-ordered events in batches of varying size
      (pixels include the sensor edges), two grey frames and one BGR frame between them, 5 IMU samples and
      3 triggers. Writes what it wrote to OUTDIR (event columns as above, frames.u8, the frames' list in the
      printed JSON line {"events", "frames", "imu", "triggers"}).
"""

import json
import os
import sys
from datetime import timedelta

import dv_processing as dv
import numpy as np

W, H = 346, 260


def write_columns(outdir, t, x, y, p):
    os.makedirs(outdir, exist_ok=True)
    np.asarray(t).astype("<i8").tofile(os.path.join(outdir, "t.i64"))
    np.asarray(x).astype("<u2").tofile(os.path.join(outdir, "x.u16"))
    np.asarray(y).astype("<u2").tofile(os.path.join(outdir, "y.u16"))
    np.asarray(p).astype("u1").tofile(os.path.join(outdir, "p.u8"))


def frame_meta(f):
    img = f.image
    return {
        "t": int(f.timestamp),
        "exposure_us": int(f.exposure / timedelta(microseconds=1)),
        "width": int(img.shape[1]),
        "height": int(img.shape[0]),
        "channels": 1 if img.ndim == 2 else int(img.shape[2]),
        "x": int(f.positionX),
        "y": int(f.positionY),
    }


def read(path, outdir):
    r = dv.io.MonoCameraRecording(path)
    cols = []
    if r.isEventStreamAvailable():
        while True:
            b = r.getNextEventBatch()
            if b is None:
                break
            if len(b) > 0:
                cols.append(b.numpy())
    ev = np.concatenate(cols) if cols else np.zeros(0, dtype=[("timestamp", "<i8"), ("x", "<i2"), ("y", "<i2"), ("polarity", "i1")])
    write_columns(outdir, ev["timestamp"], ev["x"], ev["y"], ev["polarity"])
    frames = []
    with open(os.path.join(outdir, "frames.u8"), "wb") as out:
        if r.isFrameStreamAvailable():
            while True:
                f = r.getNextFrame()
                if f is None:
                    break
                frames.append(frame_meta(f))
                out.write(np.ascontiguousarray(f.image).tobytes())
    meta = r.getStreamMetadata("events") if r.isEventStreamAvailable() else {}
    print(
        json.dumps(
            {
                "camera": r.getCameraName(),
                "resolution": list(r.getEventResolution()) if r.isEventStreamAvailable() else None,
                "streams": list(r.getStreamNames()),
                "events_metadata": {str(k): str(v) for k, v in meta.items()},
                "events": int(len(ev)),
                "frames": frames,
            }
        )
    )


def write(path, compression, outdir):
    rng = np.random.default_rng(7)
    n = 30_000
    t = 1_700_000_000_000_000 + np.cumsum(rng.integers(0, 5, n))
    x = rng.integers(0, W, n)
    y = rng.integers(0, H, n)
    x[::97] = W - 1
    y[::89] = H - 1
    x[::101] = 0
    p = rng.integers(0, 2, n)
    cfg = dv.io.MonoCameraWriter.DAVISConfig("DAVIS346_peer", (W, H), getattr(dv.CompressionType, compression))
    w = dv.io.MonoCameraWriter(path, cfg)
    frames = []
    frame_bytes = []
    cut_points = [0, 1000, 9000, 9500, 17000, 30_000]
    for k in range(len(cut_points) - 1):
        s = dv.EventStore()
        for i in range(cut_points[k], cut_points[k + 1]):
            s.push_back(int(t[i]), int(x[i]), int(y[i]), bool(p[i]))
        w.writeEvents(s)
        ft = int(t[cut_points[k + 1] - 1]) + 1
        if k == 1:
            img = (np.arange(W * H) * 7 % 256).astype(np.uint8).reshape(H, W)
            f = dv.Frame(ft, 4000, 0, 0, img, dv.FrameSource.SENSOR)
        elif k == 2:
            img = rng.integers(0, 256, (H, W, 3)).astype(np.uint8)
            f = dv.Frame(ft, 2500, 0, 0, img, dv.FrameSource.SENSOR)
        elif k == 3:
            img = np.full((H, W), 201, np.uint8)
            f = dv.Frame(ft, img)
        else:
            continue
        w.writeFrame(f)
        frames.append(frame_meta(f))
        frame_bytes.append(np.ascontiguousarray(img).tobytes())
    for i in range(5):
        w.writeImu(dv.IMU(int(t[0]) + 10 * i, 25.0, 0.1 * i, 0.2, 9.8, 0.0, 0.01, 0.02, 0.0, 0.0, 0.0))
    for i in range(3):
        w.writeTrigger(dv.Trigger(int(t[0]) + 7 * i, dv.TriggerType.EXTERNAL_SIGNAL_RISING_EDGE))
    del w
    write_columns(outdir, t, x, y, p)
    with open(os.path.join(outdir, "frames.u8"), "wb") as out:
        for b in frame_bytes:
            out.write(b)
    print(json.dumps({"events": n, "frames": frames, "imu": 5, "triggers": 3}))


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
