"""chromadvs: colour event cameras (colour DVS) from Python, NumPy in and out.

Simulate colour events from frames held in memory or from any input the command line reads, read and
write every event format chromadvs knows, and turn events into the arrays learning pipelines use::

    import numpy as np, chromadvs
    frames = np.random.default_rng(0).integers(0, 256, (10, 48, 64, 3), dtype=np.uint8)
    ev = chromadvs.simulate(frames, np.arange(10) / 100.0, sensor="davis346-color", seed=1)
    ev.t, ev.x, ev.y, ev.p          # int64 µs, uint16, uint16, uint8 (1 = ON)
    ev.channel                      # CFA channel of each event (0 R, 1 G, 2 B, 3 W)
    chromadvs.write(ev, "events.aedat4")
    grid = chromadvs.voxel_grid(chromadvs.read("events.aedat4"), n_bins=5)

Times are in microseconds (int64) in events and seconds (float) for frames. Every long call releases
the GIL and can be stopped with Ctrl-C; errors are ``ValueError`` (bad input or parameter, with the
file and place) or ``OSError`` (a file that cannot be read or written).
"""

from __future__ import annotations

import json
import os
import warnings
import sys
from typing import Any, Optional, Sequence, Union

import numpy as np

from . import _chromadvs as _native
from ._chromadvs import Events, Reader, channel_histogram, histogram, time_surface, voxel_grid

__version__: str = _native.__version__

__all__ = [
    "Events",
    "Reader",
    "Simulator",
    "simulate",
    "read",
    "open",
    "write",
    "reconstruct",
    "evaluate",
    "histogram",
    "channel_histogram",
    "voxel_grid",
    "time_surface",
]

# Options of `chromadvs simulate` that name output files: in Python the events come back in memory.
_FILE_OPTIONS = frozenset(
    {"input", "output", "format", "compression", "save_frames", "noise_labels", "aps_dir", "quiet",
     "summary_json", "overwrite"}
)
# Options that only apply when the input is a path or a stimulus.
_INPUT_OPTIONS = frozenset({"fps", "size", "resize", "resize_fit", "duration", "illuminant"})


def _options_json(sensor: str, options: dict, array_input: bool) -> str:
    bad = sorted(set(options) & _FILE_OPTIONS)
    if bad:
        raise ValueError(
            f"option(s) {', '.join(bad)} name output files; in Python the events are returned "
            "(write them with chromadvs.write)"
        )
    if array_input:
        bad = sorted(set(options) & _INPUT_OPTIONS)
        if bad:
            raise ValueError(f"option(s) {', '.join(bad)} apply to a path or stimulus input, not to arrays")
    d = {"sensor": os.fspath(sensor)}
    for k, v in options.items():
        if v is None:
            continue
        if isinstance(v, os.PathLike):
            v = os.fspath(v)
        elif isinstance(v, np.generic):
            v = v.item()
        d[k] = v
    return json.dumps(d)


class _Progress:
    """A progress bar on stderr: ``simulate [#####-----] 12/30 frames, 3.1 s, about 4.6 s left``."""

    def __init__(self, what: str):
        import time

        self.what, self.clock, self.start = what, time.monotonic, time.monotonic()

    def __call__(self, done: int, total: Optional[int]) -> None:
        spent = self.clock() - self.start
        if total:
            fill = int(20 * done / total)
            left = spent / done * (total - done) if done else 0.0
            line = f"{self.what} [{'#' * fill}{'-' * (20 - fill)}] {done}/{total} frames, {spent:.1f} s, about {left:.1f} s left"
        else:
            line = f"{self.what}: {done} frames, {spent:.1f} s"
        sys.stderr.write("\r" + line)
        if total and done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def simulate(
    frames: Union[np.ndarray, str, os.PathLike],
    times_s: Optional[Sequence[float]] = None,
    sensor: Union[str, os.PathLike] = "sdavis192",
    *,
    progress: bool = False,
    **options: Any,
) -> Events:
    """Simulates the colour events of a video.

    Parameters
    ----------
    frames
        A NumPy array ``(T, H, W, 3)`` (RGB) or ``(T, H, W)`` (grey), ``uint8``, ``uint16`` or
        ``float32`` (1.0 = full scale), sRGB-encoded unless ``input_gamma="linear"``; or any input of
        ``chromadvs simulate``: a video file, an image folder, a GIF, ``"stimulus:checker"``.
    times_s
        Time of each frame, seconds, increasing (arrays only). Default: ``k / fps`` with ``fps``
        (default 1000).
    sensor
        A preset (``"sdavis192"``, ``"davis346-color"``, ``"mono"``) or a sensor TOML file. The sensor
        takes the frames' size.
    progress
        Show a frame counter on stderr.
    **options
        Every option of ``chromadvs simulate`` under its flag's name, with the same default:
        ``theta_on``, ``theta_off`` (log units), ``sigma_theta``, ``refractory_us`` (µs), ``cutoff_hz``,
        ``leak_hz``, ``shot_hz``, ``hot_pixel_fraction``, ``hot_pixel_hz``, ``realism``
        (``"ideal"``/``"typical"``), ``seed``, ``input_gamma`` (``"srgb"``/``"linear"``), ``log_eps``,
        ``qe``, ``ir_cut`` (nm; also ``ir_cut_nm``, its config-file name), ``primaries_nm``, ``threads``; for path inputs also ``fps``, ``size``,
        ``resize``, ``resize_fit``, ``duration``, ``illuminant``.

    Returns
    -------
    Events
        Every event, time-ordered, with the sensor's metadata and, with ``aps_fps``, the APS frames
        (``Events.aps_frames``).
    """
    cb = _Progress("simulate") if progress else None
    if isinstance(frames, (str, os.PathLike)):
        if times_s is not None:
            raise ValueError("times_s applies to arrays; a path or stimulus input has its own frame times")
        return _native.simulate_input(os.fspath(frames), _options_json(sensor, options, False), cb)
    arr = np.asarray(frames)
    if times_s is None:
        fps = options.pop("fps", None) or 1000.0
        times_s = np.arange(arr.shape[0]) / float(fps)
    times = [float(t) for t in np.asarray(times_s, dtype=np.float64).ravel()]
    return _native.simulate_array(arr, times, _options_json(sensor, options, True), cb)


class Simulator:
    """A streaming simulator for frames produced one by one (a data loader)::

        sim = chromadvs.Simulator("davis346-color", width=346, height=260, seed=1)
        for t, frame in video:
            events = sim.feed(frame, t)
        events = sim.finish()

    Feeding the frames of one ``simulate`` call gives the same events (concatenated).
    """

    def __init__(self, sensor: Union[str, os.PathLike] = "sdavis192", *, width: int, height: int, **options: Any):
        self._native = _native.Simulator(_options_json(sensor, options, True), int(width), int(height))

    def feed(self, frame: np.ndarray, t_s: float) -> Events:
        """Simulates ``frame`` (``(H, W, 3)`` or ``(H, W)``, ``uint8``/``uint16``/``float32``) at
        ``t_s`` seconds (after the previous frame's); returns the events this frame completed."""
        return self._native.feed(np.asarray(frame), float(t_s))

    def finish(self) -> Events:
        """Ends the stream and returns the events still held back for time ordering."""
        return self._native.finish()

    @property
    def width(self) -> int:
        """Sensor width, pixels."""
        return self._native.width

    @property
    def height(self) -> int:
        """Sensor height, pixels."""
        return self._native.height

    @property
    def frames(self) -> int:
        """Frames simulated so far."""
        return self._native.frames


def read(
    path: Union[str, os.PathLike],
    *,
    format: Optional[str] = None,
    sensor_size: Optional[tuple] = None,
    cfa: Optional[str] = None,
    topic: Optional[str] = None,
    frames_topic: Optional[str] = None,
) -> Events:
    """Reads every event of ``path`` (any format ``chromadvs info`` reads; ``format`` overrides
    detection, ``sensor_size=(w, h)`` and ``cfa`` (e.g. ``"RG/GB"``) where the file records none).
    ROS bags and MCAP: ``topic`` (default: the one event topic) and ``frames_topic`` (default: the
    one ``sensor_msgs/Image`` topic; ``"none"``: no frames), as ``--topic`` / ``--frames-topic``."""
    return _native.read(os.fspath(path), format, sensor_size, cfa, topic, frames_topic)


def open(
    path: Union[str, os.PathLike],
    *,
    n_events: Optional[int] = None,
    window_us: Optional[int] = None,
    format: Optional[str] = None,
    sensor_size: Optional[tuple] = None,
    cfa: Optional[str] = None,
    topic: Optional[str] = None,
    frames_topic: Optional[str] = None,
) -> Reader:
    """Opens ``path`` for reading in bounded memory: iterating gives ``Events`` chunks of
    ``n_events`` events (default 2**20) or of ``window_us`` µs time windows, each with the APS
    frames decoded while reading it; other keywords as for ``read``."""
    return Reader(os.fspath(path), n_events, window_us, format, sensor_size, cfa, topic, frames_topic)


def write(
    events: Events,
    path: Union[str, os.PathLike],
    format: Optional[str] = None,
    *,
    compression: Optional[str] = None,
    overwrite: bool = False,
) -> None:
    """Writes ``events`` to ``path`` in ``format`` (default: from the extension; every format
    ``chromadvs convert`` writes). The file appears under its name only once complete; an existing
    file is an error unless ``overwrite``. APS frames are written with the events where the format
    holds frames (AEDAT 4, in 8 bits as DV stores them); elsewhere a ``UserWarning`` says how many were left out."""
    left_out = _native.write(events, os.fspath(path), format, compression, overwrite)
    if left_out:
        warnings.warn(f"{os.fspath(path)}: {left_out} APS frames not written (the format holds no frames)",
                      stacklevel=2)


def reconstruct(
    events: Events,
    method: Optional[str] = None,
    *,
    bin_ms: Optional[float] = None,
    frame_times_s: Optional[Sequence[float]] = None,
    start_s: Optional[float] = None,
    end_s: Optional[float] = None,
    init: Optional[str] = None,
    white_balance: Optional[str] = None,
    demosaic: Optional[str] = None,
    crosstalk: Optional[str] = None,
    cutoff_hz: Optional[float] = None,
    anchor: Optional[str] = None,
    denoise: Optional[str] = None,
    iterations: Optional[int] = None,
    blend: Optional[float] = None,
    screen: Optional[float] = None,
    shrink: Optional[float] = None,
    support_ms: Optional[float] = None,
    auto_thresholds: bool = False,
    balance: Optional[float] = None,
    sensor: Optional[Union[str, os.PathLike]] = None,
    theta_on: Optional[float] = None,
    theta_off: Optional[float] = None,
    dtype: Any = np.float32,
    return_log: bool = False,
):
    """Reconstructs colour frames from ``events`` with ``chromadvs reconstruct``'s pipeline.

    ``method`` is ``"naive"``, ``"poisson"``, ``"complementary"`` or ``"learned"`` (default: the best
    events-only method, as the CLI). Frames every ``bin_ms`` ms (default 2) from ``start_s`` to
    ``end_s``, or at ``frame_times_s`` (seconds); ``init`` is ``"white"``, ``"gray"``, a frame file, or
    ``"aps"``; ``sensor`` (a preset or TOML) and ``theta_on``/``theta_off`` (log units) fill in what the
    events do not record. The other keywords are the CLI's flags of the same names: ``white_balance``,
    ``demosaic``, ``crosstalk`` (``"undo"``/``"keep"``), ``cutoff_hz`` and ``anchor`` (complementary),
    ``iterations``, ``blend``, ``screen``, ``shrink``, ``support_ms`` (Poisson), ``denoise``
    (``"default"``, ``"all"`` or filter names), ``auto_thresholds``, ``balance``.

    Returns ``(frames, times_s)``: ``frames`` ``(N, H, W, 3)`` display sRGB, ``float32`` in [0, 1]
    (the pipeline's 8-bit output divided by 255; ``dtype=np.uint8`` gives the codes themselves),
    ``times_s`` ``(N,)`` float64 seconds; with ``return_log=True`` also the ``(N, H, W)`` float32 mosaic
    log brightness before demosaicking (natural log of the photocurrent) and the run's summary dict.
    """
    frames, times, log, summary = _native.reconstruct(
        events, method, bin_ms, None if frame_times_s is None else [float(t) for t in frame_times_s], start_s,
        end_s, init, white_balance, demosaic, crosstalk, cutoff_hz, anchor, denoise, iterations, blend, screen,
        shrink, support_ms, auto_thresholds, balance, None if sensor is None else os.fspath(sensor), theta_on,
        theta_off,
    )
    if np.dtype(dtype) == np.uint8:
        pass
    elif np.dtype(dtype) == np.float32:
        frames = frames.astype(np.float32) / np.float32(255.0)
    else:
        raise ValueError(f"dtype {np.dtype(dtype)}: use numpy.float32 or numpy.uint8")
    if return_log:
        return frames, times, log, summary
    return frames, times


def evaluate(
    recon: Union[np.ndarray, str, os.PathLike],
    truth: Union[np.ndarray, str, os.PathLike],
    *,
    recon_times_s: Optional[Sequence[float]] = None,
    truth_times_s: Optional[Sequence[float]] = None,
    checker: Optional[str] = None,
    raw: bool = False,
    fit_luma: bool = False,
    tolerance_ms: float = 1.0,
) -> dict:
    """Scores a reconstruction against the truth, as ``chromadvs eval --json`` does: frames matched by
    time (within ``tolerance_ms``), SSIM and MSE/PSNR of BT.601 luma, mean CIEDE2000, and with
    ``checker="checker"``/``"checker-wave"`` the 24 ColorChecker patches, ``raw`` the log mosaics,
    ``fit_luma`` the luma after a per-frame gain and offset.

    ``recon`` and ``truth`` are folders (``reconstruct -o DIR``, ``simulate --save-frames DIR``) or
    ``(N, H, W, 3)`` ``uint8`` sRGB arrays with their times in seconds. Returns the report as a dict
    (keys as in the JSON: ``overall`` and one entry per frame in ``frames``).
    """
    import json as _json

    def arg(x):
        return os.fspath(x) if isinstance(x, (str, os.PathLike)) else np.ascontiguousarray(x, dtype=np.uint8)

    def times(t):
        return None if t is None else [float(v) for v in t]

    text = _native.evaluate(arg(recon), arg(truth), times(recon_times_s), times(truth_times_s), checker, raw,
                            fit_luma, tolerance_ms)
    return _json.loads(text)
