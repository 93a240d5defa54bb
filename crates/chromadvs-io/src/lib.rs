//! chromadvs-io: the event-camera file formats of chromadvs, without the simulator.
//!
//! What it owns:
//!
//! - [`event`]: events ([`Event`], [`Polarity`]), the column batch every reader and writer moves
//!   ([`EventBatch`]) and APS frames ([`event::ApsFrame`]);
//! - [`formats`]: stream metadata ([`formats::StreamInfo`]), the reader and writer traits
//!   ([`formats::EventSource`], [`formats::EventSink`]), one module per format (text/CSV, AEDAT 2.0/3.1/4,
//!   Prophesee EVT 2.0/3.0 and DAT, HDF5 in three layouts, `.npy`/`.npz`, ROS 1 bags, MCAP and
//!   rosbag2 SQLite), the [`formats::Format`] enum
//!   with content detection ([`formats::detect_format`]), and conversion ([`formats::convert()`],
//!   [`formats::convert_through`]);
//! - [`io`]: what writers need to write safely (temporary files renamed on success, outputs of one run
//!   committed together, interruption by signals, writing on a background thread);
//! - [`limits`]: the memory budget readers and their users reserve from;
//! - [`sensor`]: the plain data a file records of its sensor (colour filter array, size bound), and the
//!   [`sensor::SensorMeta`] trait through which a reader assumes a model sensor's CFA and thresholds;
//! - [`error`]: the one [`Error`] type, shared with `chromadvs`, which re-exports every module above at its
//!   old path (`chromadvs::formats`, `chromadvs::event`, …).
//!
//! It depends on no simulation, sensor model or reconstruction: the dependency points from `chromadvs` to
//! this crate. [`Error`] keeps the two variants only the rest of chromadvs raises (`External`, for ffmpeg,
//! and `Interrupted`, raised by [`io::interrupt`] here) so that both crates share one type and every
//! message stays as it was.
//!
//! # Example
//!
//! Open an event file (its format is told from its content) and read it in batches:
//!
//! ```
//! use chromadvs_io::formats::{open_input, Input, SourceOptions};
//! use chromadvs_io::EventBatch;
//!
//! // A three-event file in chromadvs' text format (`t x y p`, t in seconds) on a 4x2 sensor, read from
//! // memory; `open_source(path, &opts)` does the same for a file.
//! let text = "# width: 4\n# height: 2\n0.000010 0 0 1\n0.000020 3 1 0\n0.000035 1 0 1\n";
//! let input = Input::from_bytes("ev.txt", text.as_bytes().to_vec());
//! let mut source = open_input(input, &SourceOptions::default())?;
//! assert_eq!((source.info().width, source.info().height), (4, 2));
//!
//! let mut batch = EventBatch::default();
//! let mut times = Vec::new();
//! loop {
//!     batch.clear();
//!     let n = source.read_batch(&mut batch, 2)?; // at most 2 events per call
//!     if n == 0 {
//!         break; // the end of the stream
//!     }
//!     times.extend_from_slice(&batch.t);
//! }
//! assert_eq!(times, [10, 20, 35]); // µs
//! # Ok::<(), chromadvs_io::Error>(())
//! ```

#![deny(missing_docs)]

mod bytes;
pub mod error;
pub mod event;
pub mod formats;
pub mod io;
pub mod limits;
pub mod sensor;
#[doc(hidden)]
pub mod test_skips;

pub use error::{Error, ErrorKind, Result, ResultExt};
pub use event::{Event, EventBatch, Polarity};
