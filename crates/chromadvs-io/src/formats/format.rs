//! [`Format`]: every event-file format as one enum, with its name, aliases, description, output
//! extensions, signatures and whether this build reads and writes it. Every `match` over it is
//! exhaustive, so a new variant does not compile until reading, writing, detection and the tables here
//! say what it does.

use super::Compression;
use crate::error::{Error, Result};
use std::fmt;
use std::path::Path;

/// An event-file format (or the two non-file ends of a stream: [`Format::Null`], [`Format::Memory`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Format {
    /// Text, `t x y p` per line (t in seconds), `#` header.
    Txt,
    /// CSV with a header row `t,x,y,p` (t in µs).
    Csv,
    /// jAER AEDAT 2.0.
    Aedat2,
    /// AEDAT 3.1.
    Aedat3,
    /// DV AEDAT 4.0.
    Aedat4,
    /// Prophesee EVT 2.0.
    Evt2,
    /// Prophesee EVT 3.0.
    Evt3,
    /// Prophesee DAT, version 2.
    Dat,
    /// HDF5, chromadvs layout.
    H5,
    /// HDF5, v2e layout.
    H5V2e,
    /// HDF5, DSEC layout.
    H5Dsec,
    /// NumPy structured array (tonic's dtype).
    Npy,
    /// NumPy `.npz` archive with metadata.
    Npz,
    /// ROS 1 bag, version 2.0.
    Bag,
    /// MCAP (ROS 2); written as `event_camera_msgs/EventPacket` `evt3`.
    Mcap,
    /// MCAP written as `dvs_msgs/EventArray` (read as [`Format::Mcap`]).
    McapDvs,
    /// rosbag2 SQLite (`.db3`).
    Db3,
    /// Nothing written: count only.
    Null,
    /// Events already in memory (a source only, never a file).
    Memory,
}

impl Format {
    /// Every format, in the order messages list them.
    pub const ALL: [Format; 19] = [
        Format::Txt,
        Format::Csv,
        Format::Aedat2,
        Format::Aedat3,
        Format::Aedat4,
        Format::Evt2,
        Format::Evt3,
        Format::Dat,
        Format::H5,
        Format::H5V2e,
        Format::H5Dsec,
        Format::Npy,
        Format::Npz,
        Format::Bag,
        Format::Mcap,
        Format::McapDvs,
        Format::Db3,
        Format::Null,
        Format::Memory,
    ];

    /// Canonical name, as given to `--format`.
    pub const fn name(self) -> &'static str {
        match self {
            Format::Txt => "txt",
            Format::Csv => "csv",
            Format::Aedat2 => "aedat2",
            Format::Aedat3 => "aedat3",
            Format::Aedat4 => "aedat4",
            Format::Evt2 => "evt2",
            Format::Evt3 => "evt3",
            Format::Dat => "dat",
            Format::H5 => "h5",
            Format::H5V2e => "h5-v2e",
            Format::H5Dsec => "h5-dsec",
            Format::Npy => "npy",
            Format::Npz => "npz",
            Format::Bag => "bag",
            Format::Mcap => "mcap",
            Format::McapDvs => "mcap-dvs",
            Format::Db3 => "db3",
            Format::Null => "null",
            Format::Memory => "memory",
        }
    }

    /// One-line description.
    pub const fn description(self) -> &'static str {
        match self {
            Format::Txt => "text, `t x y p` per line (t in seconds), `#` header",
            Format::Csv => "CSV with a header row `t,x,y,p` (t in microseconds)",
            Format::Aedat2 => "jAER AEDAT 2.0 (.aedat)",
            Format::Aedat3 => "AEDAT 3.1 (.aedat)",
            Format::Aedat4 => "DV AEDAT 4.0 (.aedat4)",
            Format::Evt2 => "Prophesee EVT 2.0 (.raw)",
            Format::Evt3 => "Prophesee EVT 3.0 (.raw)",
            Format::Dat => "Prophesee DAT, version 2 (.dat)",
            Format::H5 => "HDF5, chromadvs layout: /events/{t,x,y,p} with sensor attributes",
            Format::H5V2e => "HDF5, v2e layout: /events (N,4) uint32 [t,x,y,p]",
            Format::H5Dsec => "HDF5, DSEC layout: /events/{p,t,x,y}, /ms_to_idx, /t_offset",
            Format::Npy => "NumPy structured array x, y, t, p (tonic's dtype)",
            Format::Npz => "NumPy .npz archive holding the events array and sensor metadata",
            Format::Bag => "ROS 1 bag v2.0 (.bag): dvs_msgs, prophesee_event_msgs, event_camera_msgs events",
            Format::Mcap => "MCAP (.mcap), ROS 2 profile: the same event messages in CDR (written as EventPacket evt3)",
            Format::McapDvs => "MCAP written as dvs_msgs/EventArray (CDR)",
            Format::Db3 => "rosbag2 SQLite (.db3, or a rosbag2 folder): the same event messages in CDR",
            Format::Null => "nothing written: count only (benchmarks, dry runs)",
            Format::Memory => "events in memory (a library source, not a file)",
        }
    }

    /// Whether this build reads files of this format.
    pub const fn can_read(self) -> bool {
        !matches!(self, Format::Null | Format::Memory)
    }

    /// Whether this build writes it.
    pub const fn can_write(self) -> bool {
        !matches!(self, Format::Memory | Format::Db3)
    }

    /// Output extensions that choose this format without `--format` (`.raw` means EVT 3.0,
    /// Metavision's current default; `.aedat` is ambiguous and chooses none).
    pub const fn extensions(self) -> &'static [&'static str] {
        match self {
            Format::Txt => &["txt"],
            Format::Csv => &["csv"],
            Format::Aedat4 => &["aedat4"],
            Format::Evt3 => &["raw"],
            Format::Dat => &["dat"],
            Format::H5 => &["h5", "hdf5"],
            Format::Npy => &["npy"],
            Format::Npz => &["npz"],
            Format::Aedat2 | Format::Aedat3 | Format::Evt2 | Format::H5V2e | Format::H5Dsec => &[],
            Format::Bag => &["bag"],
            Format::Mcap => &["mcap"],
            Format::McapDvs | Format::Db3 => &[],
            Format::Null | Format::Memory => &[],
        }
    }

    /// The signatures a file of this format starts with, with a name for messages (the HDF5 layouts
    /// share HDF5's, told apart by the reader).
    pub const fn signatures(self) -> &'static [(&'static [u8], &'static str)] {
        match self {
            Format::Aedat2 => &[(b"#!AER-DAT2", "AEDAT 2.0")],
            Format::Aedat3 => &[(b"#!AER-DAT3", "AEDAT 3.1")],
            Format::Aedat4 => &[(b"#!AER-DAT4", "AEDAT 4")],
            Format::H5 => &[(b"\x89HDF\r\n\x1a\n", "HDF5")],
            Format::Npy => &[(b"\x93NUMPY", ".npy")],
            Format::Npz => &[(b"PK\x03\x04", ".npz (zip)"), (b"PK\x05\x06", ".npz (zip)")],
            Format::Bag => &[(b"#ROSBAG V2.0\n", "ROS 1 bag")],
            Format::Mcap => &[(b"\x89MCAP0\r\n", "MCAP")],
            Format::McapDvs => &[],
            Format::Db3 => &[(b"SQLite format 3\0", "SQLite (rosbag2)")],
            // Prophesee files start with a `%` header, told apart by prophesee::detect; text has none.
            Format::Txt | Format::Csv | Format::Evt2 | Format::Evt3 | Format::Dat => &[],
            Format::H5V2e | Format::H5Dsec | Format::Null | Format::Memory => &[],
        }
    }

    /// The `--compression` values the format's writer accepts, its default first; empty when output
    /// is never compressed (then only `none` is accepted).
    pub const fn compressions(self) -> &'static [Compression] {
        use Compression as C;
        match self {
            Format::Aedat4 => &[C::Lz4, C::Zstd, C::None],
            Format::H5 | Format::H5V2e => &[C::Gzip, C::None, C::BloscZstd, C::BloscLz4],
            Format::H5Dsec => &[C::BloscZstd, C::Gzip, C::None, C::BloscLz4],
            Format::Npz => &[C::None, C::Deflate],
            Format::Npy => &[C::None],
            Format::Txt | Format::Csv | Format::Aedat2 | Format::Aedat3 | Format::Evt2 | Format::Evt3 => &[],
            Format::Dat | Format::Null | Format::Memory => &[],
            Format::Bag => &[C::None, C::Lz4, C::Bz2],
            Format::Mcap | Format::McapDvs => &[C::None, C::Zstd, C::Lz4],
            Format::Db3 => &[],
        }
    }

    /// Whether the format's records hold the stream's CFA and thresholds (`csv` and `npy` hold only
    /// t, x, y and p).
    pub const fn records_sensor(self) -> bool {
        !matches!(self, Format::Csv | Format::Npy)
    }

    /// The format a `--format` value names (a few aliases accepted), or an error listing the choices.
    pub fn parse(name: &str) -> Result<Format> {
        let n = name.to_ascii_lowercase();
        let alias = match n.as_str() {
            "text" => "txt",
            "hdf5" => "h5",
            "v2e" => "h5-v2e",
            "dsec" => "h5-dsec",
            "evt2.0" => "evt2",
            "evt3.0" => "evt3",
            "aedat3.1" => "aedat3",
            "rosbag" | "ros1" => "bag",
            "sqlite" | "rosbag2" => "db3",
            other => other,
        };
        Format::ALL
            .into_iter()
            .filter(|f| *f != Format::Memory)
            .find(|f| f.name() == alias)
            .ok_or_else(|| Error::param("--format", format!("'{name}' (known: {})", names(|_| true))))
    }

    /// The format to write `path` in: `format` if given, else from the extension.
    pub fn for_output(path: &Path, format: Option<Format>) -> Result<Format> {
        if path.is_dir() {
            // Said first: "is a folder" says more than "cannot tell the format" from a folder's name.
            return Err(Error::io(path, std::io::Error::other("is a folder; give a file name")));
        }
        if let Some(f) = format {
            if !f.can_write() {
                return Err(Error::param("--format", format!("'{f}' cannot be written")));
            }
            return Ok(f);
        }
        let ext = extension(path);
        if ext.as_deref() == Some("aedat") {
            return Err(Error::param(
                "output",
                format!(
                    "{}: .aedat is either AEDAT 2.0 or 3.1; pass --format aedat2 or --format aedat3",
                    path.display()
                ),
            ));
        }
        let by_ext = ext
            .as_deref()
            .and_then(|e| Format::ALL.into_iter().find(|f| f.extensions().contains(&e)));
        by_ext.ok_or_else(|| {
            let exts: Vec<String> = Format::ALL
                .iter()
                .filter_map(|f| f.extensions().first().map(|e| format!(".{e}")))
                .collect();
            Error::param(
                "output",
                format!(
                    "{}: cannot tell the format from the extension; use {}, or pass --format ({})",
                    path.display(),
                    exts.join(", "),
                    names(Format::can_write)
                ),
            )
        })
    }
}

impl std::str::FromStr for Format {
    type Err = Error;

    /// [`Format::parse`].
    fn from_str(name: &str) -> Result<Format> {
        Format::parse(name)
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Compares with a canonical name, so `source.format() == "evt3"` reads as it says.
impl PartialEq<&str> for Format {
    fn eq(&self, other: &&str) -> bool {
        self.name() == *other
    }
}

impl serde::Serialize for Format {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

/// The names of the formats `keep` selects, comma-separated, for messages.
pub fn names(keep: impl Fn(Format) -> bool) -> String {
    Format::ALL
        .into_iter()
        .filter(|&f| f != Format::Memory && keep(f))
        .map(Format::name)
        .collect::<Vec<_>>()
        .join(", ")
}

/// A path's extension, lower case.
pub(super) fn extension(path: &Path) -> Option<String> {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every name parses back to its format, and the CLI's aliases to theirs.
    #[test]
    fn names_and_aliases_round_trip() {
        for f in Format::ALL.into_iter().filter(|&f| f != Format::Memory) {
            assert_eq!(Format::parse(f.name()).unwrap(), f);
            assert_eq!(Format::parse(&f.name().to_uppercase()).unwrap(), f);
        }
        for (alias, f) in [("text", Format::Txt), ("hdf5", Format::H5), ("dsec", Format::H5Dsec)] {
            assert_eq!(Format::parse(alias).unwrap(), f);
        }
        let e = Format::parse("memory").unwrap_err().to_string();
        assert!(e.contains("known: txt, csv"), "{e}");
    }

    /// Output extensions: each names one format; `.aedat` is refused as ambiguous; `.raw` is EVT 3.0.
    #[test]
    fn output_formats_from_extensions() {
        let mut seen = std::collections::HashSet::new();
        for f in Format::ALL {
            for e in f.extensions() {
                assert!(seen.insert(*e), "{e} names two formats");
                assert_eq!(Format::for_output(Path::new(&format!("x.{e}")), None).unwrap(), f);
            }
        }
        assert_eq!(Format::for_output(Path::new("x.RAW"), None).unwrap(), Format::Evt3);
        let e = Format::for_output(Path::new("x.aedat"), None).unwrap_err().to_string();
        assert!(e.contains("--format aedat2"), "{e}");
        let e = Format::for_output(Path::new("x.bin"), None).unwrap_err().to_string();
        assert!(
            e.contains(".txt, .csv, .aedat4, .raw, .dat, .h5, .npy, .npz, .bag"),
            "{e}"
        );
        let e = Format::for_output(Path::new("x.txt"), Some(Format::Memory))
            .unwrap_err()
            .to_string();
        assert!(e.contains("'memory'"), "{e}");
    }

    /// No two formats share a signature, except the HDF5 layouts, which list HDF5's once.
    #[test]
    fn signatures_are_unique() {
        let mut seen = std::collections::HashSet::new();
        for f in Format::ALL {
            for (magic, _) in f.signatures() {
                assert!(seen.insert(*magic), "{f}: {magic:?} twice");
            }
        }
    }
}
