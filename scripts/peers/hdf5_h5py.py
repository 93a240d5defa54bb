"""h5py 3.16 (libhdf5 2.0) with hdf5plugin 7.1 as the independent peer for our HDF5 event files.

Usage:
  hdf5_h5py.py read LAYOUT FILE OUTDIR
      Opens FILE with h5py (after `import hdf5plugin`, so Blosc decodes) and reads the events of LAYOUT
      (h5, h5-v2e or h5-dsec) the way a user of that layout would: h5 from /events/{t,x,y,p}; h5-v2e
      from the (N, 4) /events rows (plus the attribute t_offset when present); h5-dsec from
      /events/{p,t,x,y} plus /t_offset, after checking the ms_to_idx invariants. Checks the dtypes,
      shapes and filters the layout promises, writes the events as OUTDIR/t.i64, x.u16, y.u16, p.u8
      (little-endian) and prints one JSON line: the root attributes, each dataset's dtype, shape,
      chunks, maxshape and filters, and the file's superblock version.
  hdf5_h5py.py write OUTDIR
      Writes one seeded stream (346x260 for h5/v2e, 640x480 for DSEC, time-ordered) with h5py alone in
      every variant of VARIANTS (layouts, compressions, dtypes, libver), as OUTDIR/<name>.h5, and the
      expected events as OUTDIR/expected_<sensor>/{t.i64,x.u16,y.u16,p.u8}. Prints "<name> <layout>
      <sensor>" per file.
"""

import json
import os
import sys

import h5py
import hdf5plugin  # noqa: F401  (registers the Blosc filter with libhdf5)
import numpy as np


def write_columns(outdir, t, x, y, p):
    os.makedirs(outdir, exist_ok=True)
    np.asarray(t).astype("<i8").tofile(os.path.join(outdir, "t.i64"))
    np.asarray(x).astype("<u2").tofile(os.path.join(outdir, "x.u16"))
    np.asarray(y).astype("<u2").tofile(os.path.join(outdir, "y.u16"))
    np.asarray(p).astype("u1").tofile(os.path.join(outdir, "p.u8"))


def plain(v):
    """An attribute value as JSON: bytes decoded, arrays as lists."""
    if isinstance(v, bytes):
        return v.decode("utf-8")
    if isinstance(v, np.ndarray):
        return [plain(x) for x in v.tolist()]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return float(v)
    if isinstance(v, list):
        return [plain(x) for x in v]
    return v


def describe(ds):
    return {
        "dtype": ds.dtype.str,
        "shape": list(ds.shape),
        "chunks": list(ds.chunks) if ds.chunks else None,
        "maxshape": [m if m is not None else -1 for m in ds.maxshape] if ds.maxshape else None,
        "filters": sorted(ds._filters.keys()),
    }


def fail(msg):
    sys.exit(msg)


def read(layout, path, outdir):
    with h5py.File(path, "r") as f:
        info = {
            "attrs": {k: plain(v) for k, v in f.attrs.items()},
            "datasets": {},
            "superblock": int(f.id.get_create_plist().get_version()[0]),
        }

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                info["datasets"][name] = describe(obj)

        f.visititems(visit)
        if layout == "h5":
            g = f["events"]
            t, x, y, p = (g[n][()] for n in ("t", "x", "y", "p"))
            for n, want in (("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "|u1")):
                if g[n].dtype.str != want:
                    fail(f"/events/{n} is {g[n].dtype.str}, expected {want}")
        elif layout == "h5-v2e":
            ev = f["events"]
            if ev.dtype.str != "<u4" or ev.ndim != 2 or ev.shape[1] != 4:
                fail(f"/events is {ev.dtype.str} {ev.shape}, expected uint32 (N, 4)")
            if ev.maxshape[0] is not None:
                fail("/events rows are not unlimited")
            rows = ev[()]
            off = int(ev.attrs.get("t_offset", 0))
            t = rows[:, 0].astype(np.int64) + off
            x, y, p = rows[:, 1], rows[:, 2], rows[:, 3]
        elif layout == "h5-dsec":
            g = f["events"]
            p, t, x, y = (g[n][()] for n in ("p", "t", "x", "y"))
            for n, want in (("p", "|u1"), ("t", "<u4"), ("x", "<u2"), ("y", "<u2")):
                if g[n].dtype.str != want:
                    fail(f"/events/{n} is {g[n].dtype.str}, expected {want}")
            ms = f["ms_to_idx"][()]
            off = int(f["t_offset"][()])
            if f["t_offset"].shape != ():
                fail("t_offset is not a scalar")
            if len(t):
                if ms[0] != 0:
                    fail(f"ms_to_idx[0] = {ms[0]}")
                if len(ms) != int(t[-1]) // 1000 + 1:
                    fail(f"ms_to_idx has {len(ms)} entries for a last t of {t[-1]}")
                for m, i in enumerate(ms):
                    if i < len(t) and t[i] < m * 1000:
                        fail(f"t[ms_to_idx[{m}]] = {t[i]} < {m * 1000}")
                    if i > 0 and t[i - 1] >= m * 1000:
                        fail(f"t[ms_to_idx[{m}] - 1] = {t[i - 1]} >= {m * 1000}")
            t = t.astype(np.int64) + off
        else:
            fail(f"unknown layout {layout}")
    write_columns(outdir, t, x, y, p)
    print(json.dumps(info, sort_keys=True))


def stream(n, w, h, t0, seed):
    rng = np.random.default_rng(seed)
    t = t0 + np.cumsum(rng.integers(0, 7, n))
    x = rng.integers(0, w, n)
    y = rng.integers(0, h, n)
    edge = rng.integers(0, 10, n)
    x[edge == 0] = w - 1
    y[edge == 1] = h - 1
    x[edge == 2] = 0
    p = rng.integers(0, 2, n)
    return t.astype(np.int64), x.astype(np.uint16), y.astype(np.uint16), p.astype(np.uint8)


N = 150_000
SMALL = (346, 260, 1_000_000, 11)
DSEC = (640, 480, 47_000_123_456, 12)


def write_ours(f, t, x, y, p, dt=("<i8", "<u2", "<u2", "u1"), **kw):
    g = f.create_group("events")
    kw.setdefault("maxshape", (None,))
    for n, v, d in zip("txyp", (t, x, y, p), dt):
        g.create_dataset(n, data=v.astype(d), **kw)
    f.attrs["width"] = 346
    f.attrs["height"] = 260
    f.attrs["cfa"] = "RG/BW"  # a variable-length string, as h5py writes Python str
    f.attrs["sensor"] = np.bytes_("davis346-color")
    f.attrs["theta_on"] = 0.25
    f.attrs["theta_off"] = np.float32(0.5)
    f.attrs["tool"] = "h5py"


def write_ours_dense(f, t, x, y, p):
    # More attributes and links than fit compactly: with libver='latest' they go to dense storage
    # (fractal heap + v2 B-tree), and a 24 KiB attribute becomes a "huge" heap object.
    write_ours(f, t, x, y, p, compression="gzip", chunks=(2000,))
    for i in range(20):
        f.attrs[f"extra_{i:02d}"] = "value " * i
    f.attrs["big"] = np.arange(3000, dtype=np.int64)
    for i in range(12):
        f.create_group(f"other_{i:02d}")


def write_v2e(f, t, x, y, p, **kw):
    # As v2e's emulator does: an empty resizable (0, 4) uint32 gzip dataset, appended batch by batch.
    kw = kw or {"compression": "gzip"}
    d = f.create_dataset("events", shape=(0, 4), maxshape=(None, 4), dtype="uint32", **kw)
    rows = np.stack([t, x, y, p], axis=1).astype(np.uint32)
    for i in range(0, len(rows), 40_000):
        b = rows[i : i + 40_000]
        d.resize(d.shape[0] + len(b), axis=0)
        d[-len(b) :] = b


def write_dsec(f, t, x, y, p, comp, tdtype="u4"):
    off = int(t[0]) - 123
    rel = (t - off).astype(tdtype)
    g = f.create_group("events")
    g.create_dataset("p", data=p.astype("u1"), chunks=True, **comp)
    g.create_dataset("t", data=rel, chunks=True, **comp)
    g.create_dataset("x", data=x.astype("u2"), chunks=True, **comp)
    g.create_dataset("y", data=y.astype("u2"), chunks=True, **comp)
    ms = np.searchsorted(rel, np.arange(0, int(rel[-1]) // 1000 + 1) * 1000, side="left").astype("u8")
    f.create_dataset("ms_to_idx", data=ms, chunks=True, **comp)
    f.create_dataset("t_offset", data=np.int64(off))


VARIANTS = {
    # name: (layout, sensor, libver, writer)
    "ours_gzip": ("h5", SMALL, "earliest", lambda f, *e: write_ours(f, *e, compression="gzip", chunks=(4096,))),
    "ours_plain": ("h5", SMALL, "earliest", lambda f, *e: write_ours(f, *e, chunks=(1000,))),
    "ours_contiguous": ("h5", SMALL, "earliest", lambda f, *e: write_ours(f, *e, maxshape=None)),
    "ours_types": (
        "h5",
        SMALL,
        "earliest",
        lambda f, *e: write_ours(f, *e, dt=(">i8", "<i4", ">u2", "|i1"), compression="gzip", chunks=(3000,)),
    ),
    "ours_lzf_fletcher": (
        "h5",
        SMALL,
        "earliest",
        lambda f, *e: write_ours(f, *e, compression="lzf", shuffle=True, fletcher32=True, chunks=(5000,)),
    ),
    "ours_latest": ("h5", SMALL, "latest", lambda f, *e: write_ours(f, *e, compression="gzip", chunks=(1000,))),
    "ours_latest_plain": ("h5", SMALL, "latest", lambda f, *e: write_ours(f, *e, chunks=(100,))),
    "ours_latest_dense": ("h5", SMALL, "latest", write_ours_dense),
    "v2e_gzip": ("h5-v2e", SMALL, "earliest", write_v2e),
    "v2e_latest": ("h5-v2e", SMALL, "latest", write_v2e),
    "v2e_split_columns": ("h5-v2e", SMALL, "earliest", lambda f, *e: write_v2e(f, *e, chunks=(700, 3))),
    "dsec_zstd": ("h5-dsec", DSEC, "earliest", lambda f, *e: write_dsec(f, *e, hdf5plugin.Blosc(cname="zstd", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))),
    "dsec_lz4": ("h5-dsec", DSEC, "earliest", lambda f, *e: write_dsec(f, *e, hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))),
    "dsec_lz4hc_bitshuffle": ("h5-dsec", DSEC, "earliest", lambda f, *e: write_dsec(f, *e, hdf5plugin.Blosc(cname="lz4hc", clevel=9, shuffle=hdf5plugin.Blosc.BITSHUFFLE))),
    "dsec_blosclz": ("h5-dsec", DSEC, "earliest", lambda f, *e: write_dsec(f, *e, hdf5plugin.Blosc(cname="blosclz", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))),
    "dsec_blosclz_noshuffle": ("h5-dsec", DSEC, "earliest", lambda f, *e: write_dsec(f, *e, hdf5plugin.Blosc(cname="blosclz", clevel=9, shuffle=hdf5plugin.Blosc.NOSHUFFLE))),
    "dsec_zlib": ("h5-dsec", DSEC, "earliest", lambda f, *e: write_dsec(f, *e, hdf5plugin.Blosc(cname="zlib", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))),
    "dsec_int64_gzip": ("h5-dsec", DSEC, "earliest", lambda f, *e: write_dsec(f, *e, {"compression": "gzip"}, tdtype="i8")),
    "dsec_latest": ("h5-dsec", DSEC, "latest", lambda f, *e: write_dsec(f, *e, hdf5plugin.Blosc(cname="zstd", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))),
}


def write(outdir):
    os.makedirs(outdir, exist_ok=True)
    for sensor in (SMALL, DSEC):
        w, h, t0, seed = sensor
        write_columns(os.path.join(outdir, f"expected_{w}x{h}"), *stream(N, w, h, t0, seed))
    for name, (layout, sensor, libver, fn) in VARIANTS.items():
        w, h, t0, seed = sensor
        events = stream(N, w, h, t0, seed)
        with h5py.File(os.path.join(outdir, name + ".h5"), "w", libver=libver) as f:
            fn(f, *events)
        print(name, layout, f"{w}x{h}")


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "read":
        read(sys.argv[2], sys.argv[3], sys.argv[4])
    elif len(sys.argv) == 3 and sys.argv[1] == "write":
        write(sys.argv[2])
    else:
        sys.exit(__doc__)
