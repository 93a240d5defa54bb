//! chromadvs: colour event-camera (colour DVS) simulation, event formats and reconstruction.
//!
//! Data flows one way: an input ([`frames::FrameSource`]) gives timed RGB frames; the
//! [`sensor::Sensor`] model (colour filter array and spectral QE) turns them into per-pixel
//! photocurrents; the [`simulate::Simulator`] turns photocurrents into time-ordered events, which go to an
//! [`formats::EventSink`]. [`spectral`] gives scenes as spectra (illuminants, reflectances,
//! hyperspectral cubes) instead of RGB.

pub mod config;
pub mod demo;
pub mod denoise;
pub mod error;
pub mod evaluate;
pub mod event;
pub mod formats;
pub mod frames;
pub mod io;
pub mod limits;
pub mod reconstruct;
pub mod rendering;
pub mod sensor;
pub mod simulate;
pub mod spectral;
#[doc(hidden)]
pub mod test_skips;

pub use error::{Error, Result};
pub use event::{Event, EventBatch, Polarity};
