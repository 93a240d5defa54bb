//! File helpers shared by every writer: safe outputs (checked paths, unique temporary names, renames on
//! success, outputs of one run committed together), interruption by signals and files written on a
//! background thread, and the buffered writer every streaming sink encodes into
//! ([`buffered::SinkFile`]).

pub mod atomic;
pub mod background;
pub mod buffered;
pub mod interrupt;
pub mod output;
pub mod output_dir;
