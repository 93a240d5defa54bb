//! Colour reconstruction from colour events: the founding paper's naive method (Sec. III.A), its
//! computational Poisson method (Sec. III.B), a per-pixel complementary filter (Scheerlinck et al.
//! 2018), a recurrent network trained on chromadvs' own simulated events, and colour calibration.
//!
//! Every method keeps per-pixel state only, so memory does not depend on the recording's length:
//!
//! | file | stage |
//! |---|---|
//! | [`model`] | what is known about the sensor: CFA, thresholds, spectral weights, ε |
//! | [`binning`] | step 1: bins of `--bin-ms` on a fixed time grid |
//! | [`thresholds`] | step 2: θ_ON/θ_OFF per pixel, given or balanced (`--auto-thresholds`, `--balance`) |
//! | [`integrate`] | step 3: the initial frame (`--init`), log integration, exponentiation, attenuation |
//! | [`demosaic`] | step 4: bilinear, Malvar–He–Cutler (Bayer), gradient-corrected RGBW |
//! | [`colour`] | steps 5–7: monochromatic primaries, grey world Eq. (2), W scaling Eq. (3), CCM, sRGB |
//! | [`robust`] | robust frame statistics: winsorised channel means, hot-pixel masking |
//! | [`timesurface`] | per-pixel event times and the spatio-temporal support of each event |
//! | [`poisson`] | the computational method: DCT Poisson solves per CFA sub-lattice |
//! | [`complementary`] | the per-pixel complementary (high-pass) filter |
//! | [`learned`] | a recurrent network trained on chromadvs' own events (blind start, colour out) |
//! | [`calibrate`](mod@calibrate) | fitting and storing a 3 × 3 colour-correction matrix from a ColorChecker |
//! | [`pipeline`] | the run: options checked, sensor, thresholds and initial frame resolved, then streamed |
//! | `state` | the per-pixel state of the chosen method, one variant per method |
//! | `stream` | the streaming loop: events through the bins into the state, one frame written per bin |
//! | `report` | the run's summary ([`ReconstructReport`]) |
//! | `memory` | events in memory as a source ([`MemorySource`]) |
//!
//! The command line is `chromadvs reconstruct` and `chromadvs calibrate-color`.

pub mod binning;
pub mod calibrate;
mod choices;
pub mod colour;
pub mod complementary;
pub mod demosaic;
pub mod integrate;
pub mod learned;
mod memory;
pub mod model;
pub mod pipeline;
pub mod poisson;
mod report;
pub mod robust;
mod simd;
mod state;
mod stream;
pub mod thresholds;
pub mod timesurface;

#[cfg(test)]
mod tests;

pub use calibrate::{calibrate, CalibrateOptions, CalibrationReport};
pub use choices::{ReconstructChoices, Spelling};
pub use colour::{Ccm, WhiteBalance};
pub use demosaic::DemosaicMethod;
pub use integrate::InitSpec;
pub use model::{ReconSensor, SensorFallback};
pub use pipeline::{reconstruct, MemorySource, Progress, ReconstructOptions, ReconstructReport};

use crate::error::{Error, Result};

/// A reconstruction method (`--method`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// The paper's direct integration (Sec. III.A).
    Naive,
    /// The paper's computational approach (Sec. III.B): gradient-domain Poisson reconstruction.
    Poisson,
    /// Scheerlinck et al.'s per-pixel complementary filter.
    Complementary,
    /// The recurrent network trained on chromadvs' own events ([`learned`]).
    Learned,
}

impl Method {
    /// Parses `naive`, `poisson`, `complementary` or `learned`.
    pub fn parse(s: &str) -> Result<Method> {
        match s.trim().to_ascii_lowercase().as_str() {
            "naive" => Ok(Method::Naive),
            "poisson" => Ok(Method::Poisson),
            "complementary" | "cf" => Ok(Method::Complementary),
            "learned" => Ok(Method::Learned),
            _ => Err(Error::param(
                "--method",
                format!("'{s}' (use naive, poisson, complementary or learned)"),
            )),
        }
    }

    /// The method used when none is named: the best events-only method measured (QUALITY.md,
    /// natural video from a blind start). The learned network takes this place once it exists.
    pub fn blind_default() -> Method {
        Method::Complementary
    }

    /// The name as written on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Naive => "naive",
            Method::Poisson => "poisson",
            Method::Complementary => "complementary",
            Method::Learned => "learned",
        }
    }
}
