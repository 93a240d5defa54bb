//! Small file helpers shared by every writer: safe outputs (checked paths, unique temporary names,
//! renames on success, outputs of one run committed together), interruption by signals, files written on
//! a background thread, `.npy` arrays, per-event noise labels and natural sorting of file names.
//!
//! The helpers the event formats need ([`atomic`], [`background`], [`interrupt`], [`output`],
//! [`output_dir`]) live in the `chromadvs-io` crate and are re-exported here at their old paths.

pub use chromadvs_io::io::{atomic, background, interrupt, output, output_dir};
pub mod frames_out;
pub mod labels;
pub mod natsort;
pub mod npy;
