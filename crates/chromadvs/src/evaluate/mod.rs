//! Reconstruction quality metrics: `chromadvs eval` compares a reconstruction folder with the
//! simulator's ground truth (`simulate --save-frames`), frame by frame, matched by time.
//!
//! Metrics (each in its own file):
//! - [`mse`]: MSE and PSNR (data range 1.0) of the BT.601 luma planes;
//! - [`ssim`]: SSIM of the luma planes as EVREAL computes it (skimage, Gaussian σ = 1.5,
//!   population covariance, data range 1.0);
//! - [`ciede2000`]: mean per-pixel CIEDE2000 with CIELAB relative to D65 ([`colour`]);
//! - [`checker`] (`--checker`): ΔE00 of the 24 ColorChecker patch means;
//! - [`raw`] (`--raw`): max and mean |ΔL| of the mosaic log brightness;
//! - [`fit`] (`--fit-luma`): the luma metrics after a per-frame least-squares gain and offset.
//!
//! [`matching`] pairs frames by time, [`folder`] and [`image`] read the folders, [`run`] drives an
//! evaluation, [`report`] holds the results (the JSON keys) and [`table`] prints them.

pub mod checker;
pub mod ciede2000;
pub mod colour;
pub mod fit;
pub mod folder;
pub mod image;
pub mod matching;
pub mod mse;
pub mod raw;
pub mod report;
pub mod run;
pub mod ssim;
pub mod table;

pub use report::{EvalReport, FrameReport, LumaFit, OverallReport, PatchReport, PatchSummary};
pub use run::{evaluate, EvalOptions};
pub use table::render_table;
