//! Small file helpers shared by every writer: atomic output (write to a temporary name, rename on
//! success), files written on a background thread, `.npy` arrays and natural sorting of file names.

pub mod atomic;
pub mod background;
pub mod frames_out;
pub mod natsort;
pub mod npy;
