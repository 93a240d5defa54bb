//! chromadvs: colour event-camera (colour DVS) simulation, event formats and reconstruction.
//!
//! Data flows one way: an input ([`frames::FrameSource`]) gives timed RGB frames; the
//! [`sensor::Sensor`] model (colour filter array and spectral QE) turns them into per-pixel
//! photocurrents; the [`simulate::Simulator`] turns photocurrents into time-ordered events, which go to an
//! [`formats::EventSink`]. [`spectral`] gives scenes as spectra (illuminants, reflectances,
//! hyperspectral cubes) instead of RGB.
//!
//! The event IO layer (events, stream metadata, the source and sink traits, every format, conversion,
//! the memory budget and the error type) is the `chromadvs-io` crate, usable without the simulator; it
//! is re-exported here at its old paths: [`event`], [`formats`], [`limits`], [`error`], and the file
//! helpers under [`io`].

#![deny(missing_docs)]

pub mod batch;
pub mod config;
pub mod demo;
pub mod denoise;
pub mod evaluate;
pub mod frames;
pub mod io;
pub mod reconstruct;
pub mod rendering;
pub mod sensor;
pub mod simulate;
pub mod spectral;

#[doc(hidden)]
pub use chromadvs_io::test_skips;
pub use chromadvs_io::{error, event, formats, limits};

pub use error::{Error, ErrorKind, Result, ResultExt};
pub use event::{Event, EventBatch, Polarity};
