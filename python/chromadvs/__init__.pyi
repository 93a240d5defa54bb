# Type stubs of the chromadvs Python package (the extension `chromadvs._chromadvs` and its wrappers).
import os
from typing import Any, Iterator, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, os.PathLike]

class Events:
    """Events in memory: NumPy columns and the stream's metadata."""

    def __init__(
        self,
        t: npt.NDArray[np.int64],
        x: npt.NDArray[np.uint16],
        y: npt.NDArray[np.uint16],
        p: npt.ArrayLike,
        width: int,
        height: int,
        cfa: str = "W",
        theta_on: Optional[float] = None,
        theta_off: Optional[float] = None,
        sensor: str = "",
    ) -> None: ...
    @property
    def t(self) -> npt.NDArray[np.int64]:
        """Times, µs, non-decreasing."""
    @property
    def x(self) -> npt.NDArray[np.uint16]:
        """Columns, 0 = left."""
    @property
    def y(self) -> npt.NDArray[np.uint16]:
        """Rows, 0 = top."""
    @property
    def p(self) -> npt.NDArray[np.uint8]:
        """Polarities, 1 = ON, 0 = OFF."""
    @property
    def channel(self) -> npt.NDArray[np.uint8]:
        """CFA channel of each event: 0 R, 1 G, 2 B, 3 W."""
    @property
    def aps_frames(self) -> npt.NDArray[np.uint16]:
        """APS frames (N, H, W), raw mosaic digital numbers 0 .. 2**aps_bits - 1 (a copy); N = 0
        without frames. Every selection keeps them; ``between`` keeps those whose exposure ends
        in its window."""
    @property
    def aps_times_us(self) -> npt.NDArray[np.int64]:
        """APS exposure (N, 2): start and end of each frame's exposure, µs."""
    @property
    def aps_bits(self) -> int:
        """ADC bits of the APS values (0 without frames)."""
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def cfa(self) -> str:
        """Colour filter array, rows separated by '/', e.g. 'RG/GB'."""
    @property
    def theta_on(self) -> float:
        """Nominal ON threshold, log units."""
    @property
    def theta_off(self) -> float:
        """Nominal OFF threshold, log units."""
    @property
    def sensor(self) -> str: ...
    @property
    def params(self) -> dict[str, str]: ...
    def __len__(self) -> int: ...
    def __getitem__(self, key: Any) -> Any: ...
    def between(self, t0_us: int, t1_us: int) -> "Events":
        """The events with t0_us <= t < t1_us (views)."""
    def to_numpy(self) -> np.ndarray:
        """Structured array with fields t (int64 µs), x, y (int16), p (bool)."""

class Reader:
    """Iterates a file's events in chunks (from chromadvs.open)."""

    def __iter__(self) -> Iterator[Events]: ...
    def __next__(self) -> Events: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def format(self) -> str: ...

class Simulator:
    """A streaming simulator: frames in one by one, events out."""

    def __init__(self, sensor: PathLike = "sdavis192", *, width: int, height: int, **options: Any) -> None: ...
    def feed(self, frame: np.ndarray, t_s: float) -> Events: ...
    def finish(self) -> Events: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def frames(self) -> int: ...

def simulate(
    frames: Union[np.ndarray, PathLike],
    times_s: Optional[Sequence[float]] = None,
    sensor: PathLike = "sdavis192",
    *,
    progress: bool = False,
    **options: Any,
) -> Events: ...
def read(
    path: PathLike,
    *,
    format: Optional[str] = None,
    sensor_size: Optional[Tuple[int, int]] = None,
    cfa: Optional[str] = None,
    topic: Optional[str] = None,
    frames_topic: Optional[str] = None,
) -> Events: ...
def open(
    path: PathLike,
    *,
    n_events: Optional[int] = None,
    window_us: Optional[int] = None,
    format: Optional[str] = None,
    sensor_size: Optional[Tuple[int, int]] = None,
    cfa: Optional[str] = None,
    topic: Optional[str] = None,
    frames_topic: Optional[str] = None,
) -> Reader: ...
def write(
    events: Events,
    path: PathLike,
    format: Optional[str] = None,
    *,
    compression: Optional[str] = None,
    overwrite: bool = False,
) -> None: ...
def histogram(events: Events, n_time_bins: int = 1) -> npt.NDArray[np.uint32]:
    """(n_time_bins, 2, H, W) counts; polarity 0 OFF, 1 ON."""
def channel_histogram(events: Events) -> npt.NDArray[np.uint32]:
    """(4, 2, H, W) counts per CFA channel (0 R, 1 G, 2 B, 3 W) and polarity."""
def voxel_grid(events: Events, n_bins: int = 5) -> npt.NDArray[np.float32]:
    """(n_bins, H, W) E2VID voxel grid, bilinear in time, +1 ON / -1 OFF."""
def time_surface(events: Events, tau_us: float = 50000.0, t_ref_us: Optional[int] = None) -> npt.NDArray[np.float32]:
    """(2, H, W) exp(-(t_ref - t_last) / tau) per polarity."""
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
    sensor: Optional[PathLike] = None,
    theta_on: Optional[float] = None,
    theta_off: Optional[float] = None,
    dtype: Any = ...,
    return_log: bool = False,
) -> Any:
    """(frames (N, H, W, 3) float32 sRGB in [0, 1] (or uint8), times_s (N,) float64) [, log, summary]."""
def evaluate(
    recon: Union[np.ndarray, PathLike],
    truth: Union[np.ndarray, PathLike],
    *,
    recon_times_s: Optional[Sequence[float]] = None,
    truth_times_s: Optional[Sequence[float]] = None,
    checker: Optional[str] = None,
    raw: bool = False,
    fit_luma: bool = False,
    tolerance_ms: float = 1.0,
) -> dict[str, Any]:
    """The report of `chromadvs eval --json`: {'overall': {...}, 'frames': [...], ...}."""
