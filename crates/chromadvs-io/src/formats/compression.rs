//! [`Compression`]: the `--compression` choices of every writer as one enum, parsed once where the
//! option enters (the CLI, the simulate config) with [`Compression::parse`], against the output's
//! [`Format`]; the writers match on the enum, never on a string.
//!
//! Which format takes which value is [`Format::compressions`] (its default first); a value a format
//! does not take is refused by [`Compression::check`] with the same message the parser gives, so a
//! caller that builds [`super::SinkOptions`] by hand gets the error the CLI would print.

use super::Format;
use crate::error::{Error, Result};
use std::fmt;

/// A compression choice for writing an event file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Compression {
    /// Stored as is (every format takes it).
    None,
    /// AEDAT 4: each packet an LZ4 frame (the writer's default).
    Lz4,
    /// AEDAT 4: each packet a Zstandard frame.
    Zstd,
    /// HDF5: the deflate (zlib) filter, after shuffle in our layout; the default of `h5` and `h5-v2e`.
    /// Also accepted as `deflate` and `zlib`.
    Gzip,
    /// HDF5: the Blosc filter with Zstandard inside (the default of `h5-dsec`, as DSEC ships). Also
    /// accepted as `blosc`.
    BloscZstd,
    /// HDF5: the Blosc filter with LZ4 inside.
    BloscLz4,
    /// `.npz`: members deflated, as `numpy.savez_compressed` (a zip method, not HDF5's zlib stream).
    Deflate,
    /// ROS 1 bag: bz2 chunks (also accepted as `bzip2`).
    Bz2,
}

impl Compression {
    /// The name `--compression` takes (and messages print).
    pub const fn name(self) -> &'static str {
        match self {
            Compression::None => "none",
            Compression::Lz4 => "lz4",
            Compression::Zstd => "zstd",
            Compression::Gzip => "gzip",
            Compression::BloscZstd => "blosc-zstd",
            Compression::BloscLz4 => "blosc-lz4",
            Compression::Deflate => "deflate",
            Compression::Bz2 => "bz2",
        }
    }

    /// The `--compression` value `text` for output in `format`, or the parameter error the format's
    /// writer has always given. AEDAT 4, HDF5 and the formats without a choice ignore case; `.npy` and
    /// `.npz` do not (`.npz` also takes `stored` for `none`).
    pub fn parse(text: &str, format: Format) -> Result<Compression> {
        let lower = text.to_ascii_lowercase();
        let c = match format {
            Format::Aedat4 => match lower.as_str() {
                "lz4" => Some(Compression::Lz4),
                "zstd" => Some(Compression::Zstd),
                "none" => Some(Compression::None),
                _ => None,
            },
            Format::H5 | Format::H5V2e | Format::H5Dsec => match lower.as_str() {
                "none" => Some(Compression::None),
                "gzip" | "deflate" | "zlib" => Some(Compression::Gzip),
                "blosc-zstd" | "blosc" => Some(Compression::BloscZstd),
                "blosc-lz4" => Some(Compression::BloscLz4),
                _ => None,
            },
            Format::Npz => match text {
                "none" | "stored" => Some(Compression::None),
                "deflate" => Some(Compression::Deflate),
                _ => None,
            },
            Format::Npy => (text == "none").then_some(Compression::None),
            Format::Txt | Format::Csv | Format::Aedat2 | Format::Aedat3 | Format::Evt2 | Format::Evt3 => {
                lower.eq("none").then_some(Compression::None)
            }
            Format::Dat | Format::Null | Format::Memory | Format::Db3 => lower.eq("none").then_some(Compression::None),
            Format::Bag => match lower.as_str() {
                "none" => Some(Compression::None),
                "lz4" => Some(Compression::Lz4),
                "bz2" | "bzip2" => Some(Compression::Bz2),
                _ => None,
            },
            Format::Mcap | Format::McapDvs => match lower.as_str() {
                "none" => Some(Compression::None),
                "zstd" => Some(Compression::Zstd),
                "lz4" => Some(Compression::Lz4),
                _ => None,
            },
        };
        let shown = match format {
            Format::Aedat4 | Format::H5 | Format::H5V2e | Format::H5Dsec => lower.as_str(),
            Format::Bag | Format::Mcap | Format::McapDvs => lower.as_str(),
            Format::Npz | Format::Npy | Format::Txt | Format::Csv | Format::Aedat2 | Format::Aedat3 => text,
            Format::Evt2 | Format::Evt3 | Format::Dat | Format::Null | Format::Memory | Format::Db3 => text,
        };
        c.ok_or_else(|| refused(shown, format))
    }

    /// `c` (the format's default when `None`) if `format`'s writer takes it, else the error
    /// [`Compression::parse`] gives for its name.
    pub fn check(c: Option<Compression>, format: Format) -> Result<Compression> {
        let c = c.unwrap_or_else(|| Compression::default_for(format));
        if format.compressions().contains(&c) || c == Compression::None {
            Ok(c)
        } else {
            Err(c.refused(format))
        }
    }

    /// The error for a writer of `format` given this value, which it does not take (the words
    /// [`Compression::parse`] gives for the name).
    pub fn refused(self, format: Format) -> Error {
        refused(self.name(), format)
    }

    /// What `format` writes when no compression is asked for (its first in [`Format::compressions`],
    /// `none` for the formats without a choice).
    pub fn default_for(format: Format) -> Compression {
        format.compressions().first().copied().unwrap_or(Compression::None)
    }
}

impl fmt::Display for Compression {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The error for a `--compression` value (`shown` as the user gave it, or lowercased where the format
/// ignores case) that `format`'s writer does not take.
fn refused(shown: &str, format: Format) -> Error {
    let problem = match format {
        Format::Aedat4 => format!("'{shown}' for AEDAT 4 (choose lz4, zstd or none)"),
        Format::H5 | Format::H5V2e | Format::H5Dsec => {
            format!("'{shown}' for HDF5 (choose gzip, none, blosc-zstd or blosc-lz4)")
        }
        Format::Npz => format!("'{shown}' for .npz (choose none or deflate)"),
        Format::Npy => format!("'{shown}': .npy is uncompressed (use .npz with --compression deflate)"),
        Format::Txt | Format::Csv | Format::Aedat2 | Format::Aedat3 | Format::Evt2 | Format::Evt3 => {
            never_compressed(shown, format)
        }
        Format::Dat | Format::Null | Format::Memory | Format::Db3 => never_compressed(shown, format),
        Format::Bag => format!("'{shown}': bag chunks are none, lz4 or bz2"),
        Format::Mcap | Format::McapDvs => format!("'{shown}': MCAP chunks are none, zstd or lz4"),
    };
    Error::param("--compression", problem)
}

fn never_compressed(shown: &str, format: Format) -> String {
    let choices: Vec<String> = Format::ALL
        .iter()
        .filter(|f| f.compressions().len() > 1)
        .map(|f| {
            let names: Vec<&str> = f.compressions().iter().map(|c| c.name()).collect();
            format!("{f} ({})", names.join(", "))
        })
        .collect();
    format!(
        "'{shown}': {format} output is never compressed; --compression applies to {}",
        choices.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_choice_parses_to_itself_and_passes_the_check() {
        for f in Format::ALL.iter().copied() {
            for &c in f.compressions() {
                assert_eq!(Compression::parse(c.name(), f).unwrap(), c, "{f} {c}");
                assert_eq!(Compression::check(Some(c), f).unwrap(), c, "{f} {c}");
            }
            // `none` is always accepted, and nothing asked means the listed default.
            assert_eq!(Compression::parse("none", f).unwrap(), Compression::None, "{f}");
            assert_eq!(Compression::check(None, f).unwrap(), Compression::default_for(f), "{f}");
        }
    }

    #[test]
    fn aliases_and_case_follow_each_writer() {
        use Compression as C;
        assert_eq!(C::parse("ZSTD", Format::Aedat4).unwrap(), C::Zstd);
        assert_eq!(C::parse("zlib", Format::H5).unwrap(), C::Gzip);
        assert_eq!(C::parse("Deflate", Format::H5Dsec).unwrap(), C::Gzip);
        assert_eq!(C::parse("blosc", Format::H5V2e).unwrap(), C::BloscZstd);
        assert_eq!(C::parse("stored", Format::Npz).unwrap(), C::None);
        assert_eq!(C::parse("NONE", Format::Dat).unwrap(), C::None);
        // .npy and .npz compare exactly; HDF5 has no `stored`, .npz no `gzip`.
        assert!(C::parse("DEFLATE", Format::Npz).is_err());
        assert!(C::parse("NONE", Format::Npy).is_err());
        assert!(C::parse("stored", Format::H5).is_err());
        assert!(C::parse("gzip", Format::Npz).is_err());
        assert_eq!(C::default_for(Format::H5Dsec), C::BloscZstd);
        assert_eq!(C::default_for(Format::Aedat4), C::Lz4);
        assert_eq!(C::default_for(Format::Npz), C::None);
    }

    #[test]
    fn refusals_name_the_value_and_the_choices() {
        let msg = |t: &str, f| Compression::parse(t, f).unwrap_err().to_string();
        let m = msg("LZMA", Format::H5);
        assert!(m.contains("--compression") && m.contains("'lzma' for HDF5"), "{m}");
        assert!(m.contains("gzip, none, blosc-zstd or blosc-lz4"), "{m}");
        let m = msg("Bogus", Format::Aedat4);
        assert!(m.contains("'bogus' for AEDAT 4 (choose lz4, zstd or none)"), "{m}");
        let m = msg("LZ4", Format::Npz);
        assert!(m.contains("'LZ4' for .npz (choose none or deflate)"), "{m}");
        let m = msg("deflate", Format::Npy);
        assert!(m.contains("'deflate': .npy is uncompressed"), "{m}");
        let m = msg("zstd", Format::Evt3);
        assert!(m.contains("'zstd': evt3 output is never compressed"), "{m}");
        assert!(m.contains("aedat4 (lz4, zstd, none)"), "{m}");
        assert!(m.contains("h5-dsec (blosc-zstd, gzip, none, blosc-lz4)"), "{m}");
        assert!(m.contains("npz (none, deflate)"), "{m}");
        // A typed value a format does not take gets the same words as its name would.
        let m = Compression::check(Some(Compression::Gzip), Format::Aedat4)
            .unwrap_err()
            .to_string();
        assert!(m.contains("'gzip' for AEDAT 4"), "{m}");
        let m = Compression::check(Some(Compression::Lz4), Format::Npy)
            .unwrap_err()
            .to_string();
        assert!(m.contains("'lz4': .npy is uncompressed"), "{m}");
    }
}
