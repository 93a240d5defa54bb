//! NumPy `.npy` structured event arrays and `.npz` archives: readers and writers.
//!
//! **Writing `.npy`**: a 1-D structured array with tonic 1.7's dtype, exactly
//! `[('x', '<i2'), ('y', '<i2'), ('t', '<i8'), ('p', '|b1')]` (13 bytes per event, packed, t in µs,
//! p True = ON), so `numpy.load` gives what tonic users expect. The header (format 1.0) is written first
//! with room for the largest shape and patched with the real event count at finish. `.npy` has no room
//! for metadata (numpy rejects extra header keys), so nothing but the events is recorded; x and y being
//! `int16`, sensors wider or taller than 32768 pixels cannot be written.
//!
//! **Reading `.npy`**: any 1-D structured dtype with fields for x, y, t and p: t may be called `t`, `ts`,
//! `timestamp`, `t_us` (µs, as are `m8[us]` and `M8[us]`; `m8`/`M8` in s, ms or ns are converted) or
//! `t_s` (seconds); p may be called `p`, `on`, `polarity` or `pol` (true / 1 = ON, false / 0 / -1 = OFF).
//! Field types may be any integer, bool or float (float coordinates must be whole numbers; float times
//! are rounded to the nearest µs), either byte order, in any field order with any padding or other
//! fields; versions 1.0 to 3.0. The header's shape is checked against the file's length before anything
//! else is read. Geometry: `SourceOptions::sensor_size`, else a first pass over the file for the largest
//! x and y (width = max x + 1, height = max y + 1; 1×1 without events), after which reading restarts.
//!
//! **`.npz`**: a zip archive (what `numpy.savez` writes) holding `events.npy` (the structured array above)
//! and small metadata arrays that `numpy.load` opens: `sensor_size` (`int64` `[width, height]`), `cfa`,
//! `sensor_name` and `tool` (0-d unicode strings), `theta_on` and `theta_off` (0-d `float64`, log units)
//! and `params` (`(n, 2)` unicode, key and value). The writer spools the event records to a temporary
//! file next to the output (removed on every path) and builds the zip at finish, so events never sit in
//! memory; `--compression deflate` deflates the members (as `numpy.savez_compressed`), the default
//! `none` stores them (as `numpy.savez`). The reader takes stored and deflated members, streaming
//! (nothing is inflated whole), with the inflated size bounded by the member's header values and its
//! CRC checked; it reads `events.npy`, else the first member holding an event array. Geometry:
//! options, else `sensor_size`, else a scan as for `.npy`.
//!
//! | file | owns |
//! |---|---|
//! | `header.rs` | the `.npy` header: magic, version, length and dict literal, parsed and formatted (one parser, public as [`read_npy_header`]) |
//! | `dtype.rs` | `descr` to the layout of x, y, t and p in a record; shape against data length |
//! | `reader.rs` | record decoding and [`NpySource`]; [`open_npy`] |
//! | `unzip.rs` | the zip reader under `.npz`: central directory, local headers, streamed members |
//! | `npz.rs` | [`open_npz`]: the metadata arrays and the event member of an `.npz` |
//! | `writer.rs` | [`NpySink`] and [`NpzSink`] |
//! | `tests.rs` | tests of all of the above, through the public open and create functions |

mod dtype;
mod header;
mod npz;
mod reader;
#[cfg(test)]
mod tests;
mod unzip;
mod writer;

pub use header::{npy_header_v1, read_npy_header, Header, Lit};
pub use npz::open_npz;
pub use reader::{open_npy, NpySource};
pub use writer::{create_npy, create_npz, NpySink, NpzSink};
