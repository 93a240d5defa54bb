//! Small file helpers shared by every writer: atomic output (write to a temporary name, rename on
//! success), `.npy` arrays and natural sorting of file names.

pub mod atomic;
pub mod frames_out;
pub mod natsort;
pub mod npy;
