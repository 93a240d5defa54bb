"""NumPy (and tonic's dtype) as the independent peer for our .npy and .npz files.

Usage:
  npy_numpy.py read FILE OUTDIR
      numpy.load FILE (.npy, or .npz: its events.npy); checks that the event dtype is exactly
      tonic.io.events_struct (fields, types, order, 13-byte packing) and writes the events as
      OUTDIR/t.i64, x.u16, y.u16, p.u8 (little-endian). For an .npz prints one JSON line with the
      metadata arrays as numpy gives them (sensor_size, cfa, sensor_name, tool, theta_on, theta_off,
      params) and the member names.
  npy_numpy.py write OUTDIR
      Writes, with numpy alone, one seeded stream (346x260, time-ordered) in dtypes and layouts other
      than ours: OUTDIR/<name>.npy for each entry of VARIANTS, a np.savez and a np.savez_compressed
      archive (events.npy plus sensor_size, and an arr_0 archive), and the expected columns
      OUTDIR/expected/{t.i64,x.u16,y.u16,p.u8}. Prints the file names, one a line.
"""

import json
import os
import sys

import numpy as np
import tonic.io as tio


def write_columns(outdir, t, x, y, p):
    os.makedirs(outdir, exist_ok=True)
    np.asarray(t).astype("<i8").tofile(os.path.join(outdir, "t.i64"))
    np.asarray(x).astype("<u2").tofile(os.path.join(outdir, "x.u16"))
    np.asarray(y).astype("<u2").tofile(os.path.join(outdir, "y.u16"))
    np.asarray(p).astype("u1").tofile(os.path.join(outdir, "p.u8"))


def check_tonic_dtype(arr):
    want = tio.events_struct
    if arr.dtype != want or arr.dtype.descr != want.descr or arr.dtype.itemsize != 13:
        sys.exit(f"dtype {arr.dtype.descr} (itemsize {arr.dtype.itemsize}) is not tonic's {want.descr}")
    if arr.ndim != 1:
        sys.exit(f"shape {arr.shape} is not one-dimensional")


def read(path, outdir):
    if path.endswith(".npz"):
        with np.load(path) as z:
            names = sorted(z.files)
            ev = z["events"]
            meta = {
                "files": names,
                "sensor_size": [int(v) for v in z["sensor_size"]],
                "sensor_size_dtype": str(z["sensor_size"].dtype),
                "cfa": str(z["cfa"][()]),
                "sensor_name": str(z["sensor_name"][()]),
                "tool": str(z["tool"][()]),
                "theta_on": float(z["theta_on"][()]),
                "theta_off": float(z["theta_off"][()]),
                "params": [[str(k), str(v)] for k, v in z["params"]],
            }
    else:
        ev = np.load(path)
        meta = None
    check_tonic_dtype(ev)
    write_columns(outdir, ev["t"], ev["x"], ev["y"], ev["p"])
    if meta is not None:
        print(json.dumps(meta))
    print(f"events {len(ev)}")


# name -> (dtype, how each field is stored from t_us, x, y, on)
VARIANTS = {
    # tonic's own constructor, the dtype we write.
    "tonic": None,
    # faery's EVENTS_DTYPE: t u8 first, titled polarity field ('p', 'on').
    "faery": np.dtype([("t", "<u8"), ("x", "<u2"), ("y", "<u2"), (("p", "on"), "?")]),
    # Big-endian everything, fields in another order.
    "big_endian": np.dtype([("p", ">i2"), ("t", ">i8"), ("y", ">u4"), ("x", ">i4")]),
    # Aligned (padding between and after fields).
    "aligned": np.dtype([("x", "<u2"), ("y", "<u2"), ("t", "<i8"), ("p", "?")], align=True),
    # Seconds as float64, polarity -1/1 as int8, float coordinates, an unrelated extra field.
    "float_seconds": np.dtype([("t_s", "<f8"), ("x", "<f4"), ("y", "<f8"), ("polarity", "i1"), ("w", "<f4", (2,))]),
    # A timedelta64 in ns.
    "timedelta_ns": np.dtype([("x", "<u2"), ("y", "<u2"), ("t", "<m8[ns]"), ("on", "u1")]),
}


def stream(n=20000, w=346, h=260, seed=5):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.integers(0, 7, n)).astype(np.int64) + 1_600_000_000_000_000
    x = rng.integers(0, w, n)
    y = rng.integers(0, h, n)
    x[::97] = w - 1
    y[::89] = h - 1
    on = rng.integers(0, 2, n).astype(bool)
    return t, x, y, on


def fill(dtype, t, x, y, on):
    a = np.zeros(len(t), dtype=dtype)
    names = dtype.names
    for name in names:
        if name in ("t",):
            a[name] = t * 1000 if dtype[name].kind == "m" else t
        elif name == "t_s":
            a[name] = t / 1e6
        elif name in ("x", "y"):
            a[name] = x if name == "x" else y
        elif name in ("p", "on", "polarity"):
            if dtype[name].kind == "b":
                a[name] = on
            elif name == "polarity":
                a[name] = np.where(on, 1, -1)
            else:
                a[name] = on.astype(int)
        else:
            a[name] = 3.5
    return a


def write(outdir):
    os.makedirs(outdir, exist_ok=True)
    t, x, y, on = stream()
    # float64 seconds hold 1.6e15 µs to well under half a µs, so rounding gives t back exactly.
    for name, dtype in VARIANTS.items():
        if dtype is None:
            a = tio.make_structured_array(x, y, t, on)
        else:
            a = fill(dtype, t, x, y, on)
        np.save(os.path.join(outdir, f"{name}.npy"), a)
        print(f"{name}.npy")
    ev = tio.make_structured_array(x, y, t, on)
    np.savez(os.path.join(outdir, "savez.npz"), events=ev, sensor_size=np.array([346, 260]))
    np.savez_compressed(os.path.join(outdir, "savez_compressed.npz"), events=ev, sensor_size=np.array([346, 260]))
    np.savez_compressed(os.path.join(outdir, "arr0.npz"), ev)
    print("savez.npz\nsavez_compressed.npz\narr0.npz")
    write_columns(os.path.join(outdir, "expected"), t, x, y, on)


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "read":
        read(sys.argv[2], sys.argv[3])
    elif len(sys.argv) == 3 and sys.argv[1] == "write":
        write(sys.argv[2])
    else:
        sys.exit(__doc__)
