"""tonic 1.7's DSEC loader (tonic.datasets.DSEC) as a peer for our h5-dsec files.

Usage:
  hdf5_tonic.py FILE OUTDIR
      Lays FILE out as a DSEC recording (OUTDIR/root/DSEC/zurich_city_00_a/events_left/events.h5, so
      that tonic finds it and downloads nothing; the imageio/freeimage set-up and the PIL import tonic
      does for images are replaced by stand-ins when absent; hdf5plugin is imported first, as DSEC users
      must), loads sample 0 with data_selection='events_left' and writes the events
      tonic returns (its dtype x, y int16, t int64 with t_offset added, p bool) as OUTDIR/t.i64, x.u16,
      y.u16, p.u8. Prints one JSON line: the event count and the length of the ms_to_idx tonic returns.
"""

import json
import os
import shutil
import sys

import types

import numpy as np

# tonic's DSEC constructor imports imageio and downloads its freeimage plugin, for the PNG targets only;
# the peer venv has no imageio (and no network), so a stand-in with a no-op download takes its place.
if "imageio" not in sys.modules:
    try:
        import imageio  # noqa: F401
    except ImportError:
        stub = types.ModuleType("imageio")
        stub.plugins = types.SimpleNamespace(freeimage=types.SimpleNamespace(download=lambda *a, **k: None))
        sys.modules["imageio"] = stub
import imageio  # noqa: E402

# __getitem__ imports PIL.Image for image samples; events need none, so a stand-in does if it is absent.
try:
    import PIL.Image  # noqa: F401
except ImportError:
    pil = types.ModuleType("PIL")
    pil.Image = types.ModuleType("PIL.Image")
    sys.modules["PIL"] = pil
    sys.modules["PIL.Image"] = pil.Image

imageio.plugins.freeimage.download = lambda *a, **k: None

import hdf5plugin  # noqa: E402,F401  (tonic's DSEC needs it for Blosc, as its users import it themselves)
import tonic  # noqa: E402


def main(path, outdir):
    root = os.path.join(outdir, "root")
    folder = os.path.join(root, "DSEC", "zurich_city_00_a", "events_left")
    os.makedirs(folder, exist_ok=True)
    shutil.copyfile(path, os.path.join(folder, "events.h5"))
    ds = tonic.datasets.DSEC(save_to=root, split=["zurich_city_00_a"], data_selection="events_left")
    sample = ds[0]
    data = sample[0] if isinstance(sample, tuple) else sample
    if isinstance(data, (list, tuple)):
        data = data[0]
    ev = data["events_left"]
    os.makedirs(outdir, exist_ok=True)
    ev["t"].astype("<i8").tofile(os.path.join(outdir, "t.i64"))
    ev["x"].astype("<u2").tofile(os.path.join(outdir, "x.u16"))
    ev["y"].astype("<u2").tofile(os.path.join(outdir, "y.u16"))
    ev["p"].astype("u1").tofile(os.path.join(outdir, "p.u8"))
    print(json.dumps({"events": int(len(ev)), "ms_to_idx": int(len(data["ms_to_idx"]))}))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
