//! What an event stream records of its sensor, as plain data: the colour filter array ([`Cfa`], [`Channel`]),
//! the largest side a file may claim ([`MAX_SENSOR_SIDE`]) and the names of chromadvs' sensor presets (for
//! messages that tell how to read a file back).
//!
//! The sensor *model* (spectral QE, pixel parameters, presets) stays in `chromadvs::sensor`, which re-exports
//! these items at their old paths (`chromadvs::sensor::Cfa`, `chromadvs::sensor::cfa`,
//! `chromadvs::sensor::MAX_SENSOR_SIDE`, `chromadvs::sensor::presets::PRESET_NAMES`). Where a reader needs
//! something of a model sensor (the CFA and thresholds `--sensor` assumes), it asks through [`SensorMeta`],
//! which `chromadvs::sensor::Sensor` implements: the dependency points from the model to the IO crate.

pub mod cfa;

pub use cfa::{Cfa, Channel};

/// Largest sensor side accepted, pixels (event formats store coordinates in 16 bits).
pub const MAX_SENSOR_SIDE: usize = 65535;

/// Names of the sensor presets of `chromadvs::sensor::presets` (`--sensor NAME`).
pub const PRESET_NAMES: [&str; 3] = ["sdavis192", "davis346-color", "mono"];

/// What a reader assumes of a sensor for a file that records none of it (`--sensor`): see
/// [`crate::formats::SourceOptions::assume_sensor`].
pub trait SensorMeta {
    /// The colour filter array.
    fn cfa(&self) -> &Cfa;
    /// Nominal (θ_ON, θ_OFF), log units.
    fn thresholds(&self) -> (f64, f64);
}
