//! Small file helpers shared by every writer: safe outputs (checked paths, unique temporary names,
//! renames on success, outputs of one run committed together), interruption by signals, files written on
//! a background thread, `.npy` arrays, per-event noise labels and natural sorting of file names.

pub mod atomic;
pub mod background;
pub mod frames_out;
pub mod interrupt;
pub mod labels;
pub mod natsort;
pub mod npy;
pub mod output;
pub mod output_dir;
