"""Tests of the Python package (pytest), run by crates/chromadvs-py/tests/python.rs against the
extension the test build made, or with an installed package: `python -m pytest python/tests`.

Expected values come from the pixel model (log-intensity steps over the threshold), the CFA layout,
the formats' own round trips, the representations' definitions and the real recordings' independent
counts in ../shared/data/real/README.md, not from this package's output.
"""

import math
import os
import sys
import tempfile
import threading
import traceback
from pathlib import Path

import numpy as np

import chromadvs

SHARED = Path(os.environ.get("CHROMADVS_SHARED", Path(__file__).resolve().parents[3] / "shared"))


def step_frames(v0, v1, h=6, w=8, dtype=np.float32):
    """Two uniform grey frames: v0 then v1 (full scale 1.0)."""
    return np.stack([np.full((h, w), v0), np.full((h, w), v1)]).astype(dtype)


def test_step_gives_the_threshold_crossings():
    # Ideal mono pixels, linear input: L = ln(I + eps); a step 0.2 -> 0.8 crosses the ON threshold
    # floor(dL / theta_on) times in every pixel, and nothing else happens.
    theta, eps = 0.25, 1e-3
    n = math.floor(math.log((0.8 + eps) / (0.2 + eps)) / theta)
    ev = chromadvs.simulate(step_frames(0.2, 0.8), [0.0, 0.01], sensor="mono", input_gamma="linear",
                            theta_on=theta, log_eps=eps)
    assert len(ev) == n * 6 * 8, (len(ev), n)
    assert ev.p.dtype == np.uint8 and np.all(ev.p == 1)
    assert ev.t.dtype == np.int64 and np.all(np.diff(ev.t) >= 0)
    assert ev.t.min() > 0 and ev.t.max() <= 10_000
    counts = np.bincount(ev.y.astype(np.int64) * 8 + ev.x, minlength=48)
    assert np.all(counts == n), counts
    # The reverse step gives OFF events, floor(dL / theta_off) per pixel.
    off = chromadvs.simulate(step_frames(0.8, 0.2), [0.0, 0.01], sensor="mono", input_gamma="linear",
                             theta_off=0.2, log_eps=eps)
    m = math.floor(math.log((0.8 + eps) / (0.2 + eps)) / 0.2)
    assert len(off) == m * 48 and np.all(off.p == 0)


def test_dtypes_agree():
    # The same scene as uint8, uint16 and float32 codes gives the same events.
    f8 = (step_frames(0.2, 0.8) * 255).round().astype(np.uint8)
    f16 = f8.astype(np.uint16) * 257
    f32 = f8.astype(np.float32) / 255
    runs = [chromadvs.simulate(f, [0.0, 0.01], sensor="mono", seed=3) for f in (f8, f16, f32)]
    for r in runs[1:]:
        assert np.array_equal(r.t, runs[0].t) and np.array_equal(r.x, runs[0].x)
    # Contiguous frames are read in place, strided ones copied first: the same events either way.
    rgb = np.repeat(f8[..., None], 3, axis=3)
    for f in (rgb, np.asfortranarray(rgb), rgb.astype(np.float32)[:, :, :, ::-1] / 255):
        r = chromadvs.simulate(f, [0.0, 0.01], sensor="mono", seed=3)
        assert np.array_equal(r.t, runs[0].t) and np.array_equal(r.x, runs[0].x) and np.array_equal(r.p, runs[0].p)


def test_streaming_equals_one_call_and_seed_reproduces():
    rng = np.random.default_rng(1)
    frames = rng.integers(0, 256, (6, 20, 24, 3), dtype=np.uint8)
    times = np.arange(6) / 200.0
    opts = dict(sensor="davis346-color", realism="typical", seed=7)
    whole = chromadvs.simulate(frames, times, **opts)
    again = chromadvs.simulate(frames, times, threads=1, **opts)
    sim = chromadvs.Simulator(width=24, height=20, **opts)
    parts = [sim.feed(f, t) for f, t in zip(frames, times)] + [sim.finish()]
    assert sim.frames == 6
    for col in "txyp":
        a = getattr(whole, col)
        assert np.array_equal(a, getattr(again, col)), col
        assert np.array_equal(a, np.concatenate([getattr(p, col) for p in parts])), col
    assert len(whole) > 0


def test_metadata_and_channels():
    frames = np.random.default_rng(2).integers(0, 256, (3, 8, 10, 3), dtype=np.uint8)
    ev = chromadvs.simulate(frames, [0, 0.01, 0.02], sensor="davis346-color", theta_on=0.3)
    assert (ev.width, ev.height) == (10, 8)
    assert ev.cfa == "RG/GB", ev.cfa
    assert ev.sensor == "davis346-color" and ev.theta_on == 0.3
    assert ev.params["seed"] == "0"
    # RG/GB: R at even x, even y; B at odd x, odd y; G elsewhere (channel 0 R, 1 G, 2 B).
    expect = np.where((ev.x % 2 == 0) & (ev.y % 2 == 0), 0,
                      np.where((ev.x % 2 == 1) & (ev.y % 2 == 1), 2, 1))
    assert np.array_equal(ev.channel, expect)


def test_indexing_slicing_and_time_windows():
    ev = chromadvs.Events(np.array([0, 5, 5, 9, 20], np.int64), np.array([0, 1, 2, 3, 4], np.uint16),
                          np.zeros(5, np.uint16), np.array([1, 0, 1, 1, 0], np.uint8), width=5, height=1)
    assert len(ev) == 5 and ev[1] == (5, 1, 0, 0) and ev[-1] == (20, 4, 0, 0)
    s = ev[1:4]
    assert len(s) == 3 and np.shares_memory(s.t, ev.t)
    w = ev.between(5, 20)
    assert list(w.t) == [5, 5, 9]
    assert len(ev[ev.p == 1]) == 3
    arr = ev.to_numpy()
    assert arr.dtype.names == ("t", "x", "y", "p") and arr["p"].dtype == np.bool_
    assert list(arr["x"]) == [0, 1, 2, 3, 4]
    for bad in (lambda: ev[5], lambda: ev["x"]):
        try:
            bad()
        except (IndexError, TypeError):
            pass
        else:
            raise AssertionError("bad index accepted")
    try:
        chromadvs.Events(np.array([3, 1], np.int64), np.zeros(2, np.uint16), np.zeros(2, np.uint16),
                         np.zeros(2, np.uint8), width=2, height=2)
    except ValueError as e:
        assert "non-decreasing" in str(e)
    else:
        raise AssertionError("unordered times accepted")


WRITABLE = ["txt", "csv", "aedat2", "aedat3", "aedat4", "evt2", "evt3", "dat", "h5", "h5-v2e", "h5-dsec",
            "npy", "npz"]
EXT = {"h5-v2e": "h5", "h5-dsec": "h5"}


def test_every_format_round_trips():
    frames = np.random.default_rng(3).integers(0, 256, (4, 16, 20, 3), dtype=np.uint8)
    ev = chromadvs.simulate(frames, np.arange(4) / 100.0, sensor="davis346-color", seed=1)
    assert len(ev) > 100
    with tempfile.TemporaryDirectory() as d:
        for f in WRITABLE:
            path = Path(d) / f"e_{f}.{EXT.get(f, f)}"
            chromadvs.write(ev, path, format=f)
            back = chromadvs.read(path, sensor_size=(20, 16))
            for col in "txyp":
                assert np.array_equal(getattr(back, col), getattr(ev, col)), (f, col)
            assert (back.width, back.height) == (20, 16), f
        # An existing file is kept unless overwrite=True.
        p = Path(d) / "e_txt.txt"
        try:
            chromadvs.write(ev, p)
        except (OSError, ValueError) as e:
            assert "e_txt.txt" in str(e), e
        else:
            raise AssertionError("existing file replaced without overwrite")
        chromadvs.write(ev[:10], p, overwrite=True)
        assert len(chromadvs.read(p)) == 10


def test_chunked_reading_in_bounded_pieces():
    path = SHARED / "data/real/dvxplorer_sample.aedat4"
    whole = chromadvs.read(path)
    # The README's independent count (faery, dv-processing).
    assert len(whole) == 111_954 and int(whole.p.sum()) == 55_023
    assert (whole.width, whole.height) == (320, 240)
    chunks = list(chromadvs.open(path, n_events=10_000))
    assert all(len(c) <= 10_000 for c in chunks)
    assert np.array_equal(np.concatenate([c.t for c in chunks]), whole.t)
    windows = list(chromadvs.open(path, window_us=50_000))
    t0 = whole.t[0]
    for k, c in enumerate(windows):
        if len(c):
            assert c.t.min() >= t0 + 50_000 * k and c.t.max() < t0 + 50_000 * (k + 1), k
    assert sum(len(c) for c in windows) == len(whole)


def test_real_recordings_read_to_their_counts():
    for name, n, on in [("gen3_evt2.raw", 521_252, 185_861), ("ncars_sample.dat", 2_009, 1_350)]:
        ev = chromadvs.read(SHARED / "data/real" / name)
        assert (len(ev), int(ev.p.sum())) == (n, on), name


def test_bag_topics_are_chosen_as_on_the_command_line():
    # The real ROS 1 bag has one event topic, /event_camera/events (its README): the default and the
    # named topic read the same events; an unknown topic is refused with the topics listed.
    bag = SHARED / "data" / "real" / "ros" / "evt3_640x480.bag"
    whole = chromadvs.read(bag)
    named = chromadvs.read(bag, topic="/event_camera/events", frames_topic="none")
    assert len(whole) == 343_474 and np.array_equal(named.t, whole.t)
    assert sum(len(c) for c in chromadvs.open(bag, n_events=100_000, topic="/event_camera/events")) == 343_474
    try:
        chromadvs.read(bag, topic="/nope")
    except ValueError as e:
        assert "/event_camera/events" in str(e), e
    else:
        raise AssertionError("unknown topic read")


def test_representations_follow_their_definitions():
    ev = chromadvs.Events(np.array([0, 50, 100], np.int64), np.array([0, 1, 1], np.uint16),
                          np.array([0, 0, 1], np.uint16), np.array([1, 0, 1], np.uint8), width=2, height=2,
                          cfa="RG/GB")
    h = chromadvs.histogram(ev, n_time_bins=2)
    assert h.shape == (2, 2, 2, 2) and h.dtype == np.uint32
    assert h[0, 1, 0, 0] == 1 and h[1, 0, 0, 1] == 1 and h[1, 1, 1, 1] == 1 and h.sum() == 3
    v = chromadvs.voxel_grid(ev, n_bins=3)
    # tau = 2 t / 100: 0 -> bin 0; 50 -> bin 1 (tau 1.0); 100 -> bin 2.
    assert v.shape == (3, 2, 2) and v.dtype == np.float32
    assert v[0, 0, 0] == 1 and v[1, 0, 1] == -1 and v[2, 1, 1] == 1 and abs(v.sum() - 1) < 1e-6
    ts = chromadvs.time_surface(ev, tau_us=100.0)
    assert ts.shape == (2, 2, 2)
    assert abs(ts[1, 0, 0] - math.exp(-1.0)) < 1e-6 and ts[1, 1, 1] == 1.0 and ts[0, 0, 1] == np.float32(math.exp(-0.5))
    c = chromadvs.channel_histogram(ev)
    assert c.shape == (4, 2, 2, 2)
    assert c[0, 1, 0, 0] == 1 and c[1, 0, 0, 1] == 1 and c[2, 1, 1, 1] == 1 and c.sum() == 3


def test_errors_name_the_file_and_place():
    with tempfile.TemporaryDirectory() as d:
        missing = Path(d) / "nope.aedat4"
        try:
            chromadvs.read(missing)
        except OSError as e:
            assert "nope.aedat4" in str(e)
        else:
            raise AssertionError("missing file read")
        bad = Path(d) / "bad.txt"
        bad.write_text("0.1 1 2 1\nnot an event\n")
        try:
            chromadvs.read(bad, sensor_size=(4, 4))
        except ValueError as e:
            assert "bad.txt" in str(e) and "line 2" in str(e), e
        else:
            raise AssertionError("corrupt file read")
    for call in (lambda: chromadvs.simulate(step_frames(0.1, 0.2), [0, 1], theta_onn=0.2),
                 lambda: chromadvs.simulate(step_frames(0.1, 0.2), [0, 1], theta_on=-1),
                 lambda: chromadvs.simulate(step_frames(0.1, 0.2), [0, 1, 2]),
                 lambda: chromadvs.simulate(step_frames(0.1, 0.2), [0, 1], output="x.txt"),
                 lambda: chromadvs.simulate(step_frames(0.1, 0.2), [1, 0])):
        try:
            call()
        except ValueError:
            pass
        else:
            raise AssertionError("bad option accepted")
    try:
        chromadvs.simulate(step_frames(0.1, 0.2).astype(np.float64), [0, 1])
    except TypeError as e:
        assert "float64" in str(e)
    else:
        raise AssertionError("float64 frames accepted")


def test_options_follow_the_cli_flags():
    # `--ir-cut NM` is `ir_cut` here as on the command line (and `ir_cut_nm` in config files).
    frames = (np.stack([np.full((8, 8, 3), 0.2), np.full((8, 8, 3), 0.8)]) * 255).astype(np.uint8)
    base = chromadvs.simulate(frames, [0.0, 0.01], sensor="sdavis192", seed=1)
    cut = chromadvs.simulate(frames, [0.0, 0.01], sensor="sdavis192", seed=1, ir_cut=600)
    same = chromadvs.simulate(frames, [0.0, 0.01], sensor="sdavis192", seed=1, ir_cut_nm=600)
    assert np.array_equal(cut.t, same.t) and np.array_equal(cut.x, same.x)
    assert "IR cut at 600 nm" in cut.params["qe_source"], cut.params
    assert "IR cut" not in base.params["qe_source"], base.params
    # A choice for another method is refused by its keyword, as the CLI refuses its flag.
    ev = chromadvs.simulate(frames, [0.0, 0.01], sensor="sdavis192", seed=1)
    for kw, method, named in ((dict(cutoff_hz=2.0), "naive", "method='complementary'"),
                              (dict(support_ms=0.0), "complementary", "method='poisson'"),
                              (dict(init="gray"), "learned", "learned starts blind")):
        try:
            chromadvs.reconstruct(ev, method=method, **kw)
        except ValueError as e:
            assert list(kw)[0] in str(e) and named in str(e), e
        else:
            raise AssertionError(f"{kw} accepted with method={method}")


def test_stimulus_input_equals_the_cli():
    opts = dict(duration=0.1, fps=200, seed=1, realism="typical")
    ev = chromadvs.simulate("stimulus:checker", sensor="sdavis192", **opts)
    assert (ev.width, ev.height) == (32, 32) and ev.cfa == "RG/BW" and len(ev) > 0
    cli = os.environ.get("CHROMADVS_CLI")
    if not cli:
        print("  (no CHROMADVS_CLI: the comparison with the command line was not run)")
        return
    import subprocess
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "cli.npz"
        subprocess.run([cli, "simulate", "stimulus:checker", "--sensor", "sdavis192", "--duration", "0.1",
                        "--fps", "200", "--seed", "1", "--realism", "typical", "--quiet", "-o", str(out)],
                       check=True)
        back = chromadvs.read(out)
    for col in "txyp":
        assert np.array_equal(getattr(back, col), getattr(ev, col)), col
    assert back.params == ev.params


def test_reconstruct_equals_the_cli():
    ev = chromadvs.simulate("stimulus:checker-wave", sensor="sdavis192", duration=0.2, fps=200, seed=1)
    frames, times, log, summary = chromadvs.reconstruct(ev, "naive", init="white", bin_ms=5, start_s=0.0,
                                                        return_log=True)
    assert frames.dtype == np.float32 and frames.shape[1:] == (32, 32, 3) and log.shape == frames.shape[:3]
    codes, _ = chromadvs.reconstruct(ev, "naive", init="white", bin_ms=5, start_s=0.0, dtype=np.uint8)
    assert codes.dtype == np.uint8 and np.array_equal(codes.astype(np.float32) / 255, frames)
    # One frame per 5 ms bin from 0 to the last event: frame k at 5k ms.
    assert np.allclose(times, np.arange(len(times)) * 0.005) and len(times) >= 40, times
    assert summary["method"] == "naive" and summary["frames"] == len(times)
    cli = os.environ.get("CHROMADVS_CLI")
    if not cli:
        print("  (no CHROMADVS_CLI: the comparison with the command line was not run)")
        return
    import subprocess
    with tempfile.TemporaryDirectory() as d:
        src, out = Path(d) / "ev.aedat4", Path(d) / "rec"
        chromadvs.write(ev, src)
        subprocess.run([cli, "reconstruct", str(src), "--method", "naive", "--init", "white", "--bin-ms", "5",
                        "--start", "0", "--quiet", "-o", str(out)], check=True)
        cli_times = np.loadtxt(out / "timestamps.txt", ndmin=1)
        assert np.allclose(cli_times, times, atol=1e-9)
        logs = sorted((out / "log").glob("*.npy"))
        assert len(logs) == len(times)
        for k, f in enumerate(logs):
            assert np.array_equal(np.load(f), log[k]), f.name
        # Poisson with its options and the default denoising, against the CLI's.
        p_frames, p_times, p_log, _ = chromadvs.reconstruct(ev, "poisson", init="white", bin_ms=5, start_s=0.0,
                                                            iterations=2, support_ms=0, denoise="default",
                                                            return_log=True)
        out2 = Path(d) / "rec2"
        subprocess.run([cli, "reconstruct", str(src), "--method", "poisson", "--init", "white", "--bin-ms", "5",
                        "--start", "0", "--iterations", "2", "--support-ms", "0", "--denoise", "default",
                        "--quiet", "-o", str(out2)], check=True)
        logs2 = sorted((out2 / "log").glob("*.npy"))
        assert len(logs2) == len(p_times)
        for k, f in enumerate(logs2):
            assert np.array_equal(np.load(f), p_log[k]), f.name


def test_tonic_transforms_take_to_numpy():
    import tonic

    ev = chromadvs.read(SHARED / "data/real/dvxplorer_sample.aedat4")
    frame = tonic.transforms.ToFrame(sensor_size=(ev.width, ev.height, 2), n_time_bins=1)(ev.to_numpy())
    ours = chromadvs.histogram(ev)
    assert frame.shape == ours.shape == (1, 2, 240, 320)
    # tonic's time slicing leaves out the last event (its last bin is open); every other count agrees.
    diff = ours.astype(np.int64) - frame
    assert diff.sum() == 1 and diff[0, ev.p[-1], ev.y[-1], ev.x[-1]] == 1


def test_gil_is_released_during_simulation():
    frames = np.random.default_rng(4).integers(0, 256, (40, 120, 160, 3), dtype=np.uint8)
    ticks = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(1)
            stop.wait(0.001)

    th = threading.Thread(target=tick)
    th.start()
    n0 = len(ticks)
    chromadvs.simulate(frames, np.arange(40) / 100.0, sensor="davis346-color", threads=1)
    ran = len(ticks) - n0
    stop.set()
    th.join()
    assert ran > 5, f"the other thread ran only {ran} times during simulate"


def test_iterating_a_large_file_keeps_memory_flat():
    import subprocess

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "big.raw"
        ev = chromadvs.simulate("stimulus:blobs", size="320x240", fps=2000, duration=1.0, theta_on=0.05,
                                theta_off=0.05, seed=1)
        chromadvs.write(ev, path)
        n = len(ev)
        del ev
        assert n > 5_000_000, n  # 13 bytes per event in memory: at least 65 MB if read whole
        code = (
            "import resource, sys, chromadvs\n"
            "rss = lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024\n"
            "r0 = rss(); n = 0\n"
            "for c in chromadvs.open(sys.argv[1], n_events=65536):\n"
            "    n += len(c)\n"
            "print(n, rss() - r0)\n"
        )
        out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True,
                             env=dict(os.environ))
        count, grew_mb = out.stdout.split()
        assert int(count) == n
        assert float(grew_mb) < 20, f"peak memory grew by {grew_mb} MB while iterating {n} events"


def test_the_example_runs():
    import subprocess

    example = Path(__file__).resolve().parents[2] / "examples/python/simulate_and_reconstruct.py"
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "rec.npz"
        subprocess.run([sys.executable, str(example), str(out)], check=True, capture_output=True,
                       env=dict(os.environ))
        rec = np.load(out)
        assert rec["frames"].shape == (50, 48, 64, 3) or rec["frames"].shape[1:] == (48, 64, 3)
        # The disc is red: in the last frame, the reconstruction is redder where the disc is.
        f = rec["frames"][-1].astype(float)
        disc = f[20:28, 44:52]
        back = f[20:28, 5:13]
        assert (disc[..., 0] - disc[..., 2]).mean() > (back[..., 0] - back[..., 2]).mean()


def test_evaluate_gives_the_cli_numbers():
    # Identical frames score perfectly (SSIM 1, ΔE00 0, MSE 0) by the metrics' definitions.
    rng = np.random.default_rng(5)
    truth = rng.integers(0, 256, (3, 24, 32, 3), dtype=np.uint8)
    t = [0.0, 0.01, 0.02]
    r = chromadvs.evaluate(truth, truth, recon_times_s=t, truth_times_s=t)
    assert abs(r["overall"]["ssim"] - 1) < 1e-12 and r["overall"]["delta_e00_mean"] == 0, r["overall"]
    cli = os.environ.get("CHROMADVS_CLI")
    if not cli:
        print("  (no CHROMADVS_CLI: the comparison with the command line was not run)")
        return
    import json
    import subprocess
    with tempfile.TemporaryDirectory() as d:
        tdir, rdir = Path(d) / "truth", Path(d) / "rec"
        subprocess.run([cli, "simulate", "stimulus:checker", "--size", "48x48", "--duration", "0.1", "--fps", "200",
                        "--save-frames", str(tdir), "--quiet", "-o", str(Path(d) / "e.aedat4")], check=True)
        ev = chromadvs.read(Path(d) / "e.aedat4")
        frames, times = chromadvs.reconstruct(ev, "naive", init="white", bin_ms=5, start_s=0.0, dtype=np.uint8)
        ours = chromadvs.evaluate(frames, tdir, recon_times_s=times, checker="checker")
        subprocess.run([cli, "reconstruct", str(Path(d) / "e.aedat4"), "--method", "naive", "--init", "white",
                        "--bin-ms", "5", "--start", "0", "--quiet", "-o", str(rdir)], check=True)
        out = subprocess.run([cli, "eval", "--truth", str(tdir), "--recon", str(rdir), "--checker", "--json"],
                             check=True, capture_output=True, text=True).stdout
        theirs = json.loads(out)
    for k in ("ssim", "delta_e00_mean", "mse", "frames_matched", "patches_delta_e00_mean"):
        assert ours["overall"][k] == theirs["overall"][k], (k, ours["overall"][k], theirs["overall"][k])


def test_ctrl_c_stops_a_long_simulation_promptly():
    import signal
    import subprocess
    import time

    code = (
        "import numpy as np, chromadvs, sys\n"
        "f = np.random.default_rng(0).integers(0, 256, (2000, 240, 320, 3), dtype=np.uint8)\n"
        "print('start', flush=True)\n"
        "try:\n"
        "    chromadvs.simulate(f, np.arange(2000) / 1000.0, threads=1, progress=True)\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted', flush=True); sys.exit(3)\n"
        "print('finished', flush=True)\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=dict(os.environ))
    assert p.stdout.readline().strip() == "start"
    time.sleep(1.0)
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    waited = time.monotonic() - sent
    assert p.returncode == 3 and "interrupted" in out, (p.returncode, out, err[-500:])
    assert waited < 2.0, f"took {waited:.2f} s to stop"
    assert "frames" in err and "[" in err, "no progress bar on stderr"


def test_events_written_equal_the_cli_file_byte_for_byte():
    cli = os.environ.get("CHROMADVS_CLI")
    if not cli:
        print("  (no CHROMADVS_CLI: the comparison with the command line was not run)")
        return
    import subprocess
    with tempfile.TemporaryDirectory() as d:
        for ext in ("txt", "aedat4", "h5"):
            ours, theirs = Path(d) / f"py.{ext}", Path(d) / f"cli.{ext}"
            ev = chromadvs.simulate("stimulus:blobs", sensor="davis346-color", size="40x30", duration=0.2, fps=500,
                                    seed=9, realism="typical")
            chromadvs.write(ev, ours)
            subprocess.run([cli, "simulate", "stimulus:blobs", "--sensor", "davis346-color", "--size", "40x30",
                            "--duration", "0.2", "--fps", "500", "--seed", "9", "--realism", "typical", "--quiet",
                            "-o", str(theirs)], check=True)
            assert ours.read_bytes() == theirs.read_bytes(), ext


def test_aps_frames_travel_with_the_events():
    # `aps_fps` frames: one per 1/aps_fps s of the 0.2 s input, raw mosaic values on the sensor,
    # kept through write/read (AEDAT 4 holds frames), equal to the CLI's, and usable as --init aps.
    opts = dict(sensor="davis346-color", size="64x48", duration=0.2, fps=200, seed=1, aps_fps=25)
    ev = chromadvs.simulate("stimulus:checker-wave", **opts)
    n = len(ev.aps_frames)
    assert 4 <= n <= 5, n
    assert ev.aps_frames.shape == (n, 48, 64) and ev.aps_frames.dtype == np.uint16
    assert ev.aps_bits > 0 and ev.aps_frames.max() < 2 ** ev.aps_bits and ev.aps_frames.max() > 0
    start, end = ev.aps_times_us[:, 0], ev.aps_times_us[:, 1]
    assert np.all(end > start) and np.all(np.diff(start) == 40_000), ev.aps_times_us
    assert len(ev.between(0, int(end[1]) + 1).aps_frames) == 2 and len(ev[:10].aps_frames) == n
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "aps.aedat4"
        chromadvs.write(ev, path)
        back = chromadvs.read(path)
        # AEDAT 4 frames hold 8 bits (DV's format): the values scaled to 255, rounded.
        full = 2 ** ev.aps_bits - 1
        assert back.aps_bits == 8
        assert np.array_equal(back.aps_frames, (ev.aps_frames.astype(np.int64) * 255 + full // 2) // full)
        assert np.array_equal(back.aps_times_us, ev.aps_times_us) and np.array_equal(back.t, ev.t)
        chunks = list(chromadvs.open(path, n_events=5000))
        assert np.array_equal(np.concatenate([c.aps_frames for c in chunks]), back.aps_frames)
        import warnings
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            chromadvs.write(ev, Path(d) / "aps.txt")
        assert any(f"{n} APS frames not written" in str(w.message) for w in caught), caught
        frames, _, log = chromadvs.reconstruct(back, "naive", init="aps", bin_ms=10, return_log=True)[:3]
        assert len(frames) > 0
        cli = os.environ.get("CHROMADVS_CLI")
        if not cli:
            print("  (no CHROMADVS_CLI: the comparison with the command line was not run)")
            return
        import subprocess
        out = Path(d) / "cli.aedat4"
        subprocess.run([cli, "simulate", "stimulus:checker-wave", "--sensor", "davis346-color", "--size", "64x48",
                        "--duration", "0.2", "--fps", "200", "--seed", "1", "--aps-fps", "25", "--quiet", "-o",
                        str(out)], check=True)
        theirs = chromadvs.read(out)
        for col in ("t", "x", "y", "p", "aps_frames", "aps_times_us"):
            assert np.array_equal(getattr(theirs, col), getattr(back, col)), col
        rec = Path(d) / "rec"
        subprocess.run([cli, "reconstruct", str(out), "--method", "naive", "--init", "aps", "--bin-ms", "10",
                        "--quiet", "-o", str(rec)], check=True)
        logs = sorted((rec / "log").glob("*.npy"))
        assert len(logs) == len(log)
        for k, f in enumerate(logs):
            assert np.array_equal(np.load(f), log[k]), f.name
