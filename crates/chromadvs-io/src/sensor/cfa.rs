//! Colour filter arrays: a rectangular tile of channel letters repeated over the sensor.

use crate::error::{Error, Result};
use std::fmt;

/// A colour channel of the sensor: a filter colour, or W for an unfiltered pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub enum Channel {
    /// Red filter.
    R,
    /// Green filter.
    G,
    /// Blue filter.
    B,
    /// No filter (white): the whole spectrum the pixel responds to.
    W,
}

impl Channel {
    /// All channels in a fixed order (R, G, B, W): the index used by per-channel tables.
    pub const ALL: [Channel; 4] = [Channel::R, Channel::G, Channel::B, Channel::W];

    /// Position in [`Channel::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The channel's letter.
    pub fn letter(self) -> char {
        match self {
            Channel::R => 'R',
            Channel::G => 'G',
            Channel::B => 'B',
            Channel::W => 'W',
        }
    }

    /// Parses one letter (case-insensitive).
    pub fn from_letter(c: char) -> Option<Channel> {
        match c.to_ascii_uppercase() {
            'R' => Some(Channel::R),
            'G' => Some(Channel::G),
            'B' => Some(Channel::B),
            'W' => Some(Channel::W),
            _ => None,
        }
    }
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.letter())
    }
}

/// Largest tile side accepted.
pub const MAX_TILE: usize = 8;

/// A colour filter array: a `width × height` tile of channels, given row by row, repeated over the
/// sensor from the top-left pixel. Pixel (x, y) has channel `tile[y % h][x % w]`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Cfa {
    width: usize,
    height: usize,
    tile: Vec<Channel>,
}

impl Cfa {
    /// Parses a tile written row by row with `/` between rows, e.g. `RG/BW` or `RG/GB`.
    pub fn parse(text: &str) -> Result<Cfa> {
        let bad = |why: String| Error::param("CFA", format!("'{text}': {why}"));
        let rows: Vec<&str> = text.trim().split('/').collect();
        if rows.len() > MAX_TILE {
            return Err(bad(format!("{} rows, at most {MAX_TILE} allowed", rows.len())));
        }
        let width = rows[0].chars().count();
        if width == 0 {
            return Err(bad("empty row".into()));
        }
        if width > MAX_TILE {
            return Err(bad(format!("{width} columns, at most {MAX_TILE} allowed")));
        }
        let mut tile = Vec::with_capacity(width * rows.len());
        for (r, row) in rows.iter().enumerate() {
            if row.chars().count() != width {
                return Err(bad(format!(
                    "row {} has {} letters but row 1 has {width}; the tile must be rectangular",
                    r + 1,
                    row.chars().count()
                )));
            }
            for c in row.chars() {
                tile.push(
                    Channel::from_letter(c)
                        .ok_or_else(|| bad(format!("'{c}' is not a channel letter (use R, G, B or W)")))?,
                );
            }
        }
        Ok(Cfa {
            width,
            height: rows.len(),
            tile,
        })
    }

    /// A sensor without colour filters: every pixel is W.
    pub fn mono() -> Cfa {
        Cfa {
            width: 1,
            height: 1,
            tile: vec![Channel::W],
        }
    }

    /// Tile width in pixels.
    pub fn tile_width(&self) -> usize {
        self.width
    }

    /// Tile height in pixels.
    pub fn tile_height(&self) -> usize {
        self.height
    }

    /// The channel of pixel (x, y), origin top-left.
    #[inline]
    pub fn channel_at(&self, x: usize, y: usize) -> Channel {
        self.tile[(y % self.height) * self.width + x % self.width]
    }

    /// True when every pixel is W (no colour filters).
    pub fn is_mono(&self) -> bool {
        self.tile.iter().all(|&c| c == Channel::W)
    }

    /// Channels present in the tile, in [`Channel::ALL`] order.
    pub fn channels(&self) -> Vec<Channel> {
        Channel::ALL.into_iter().filter(|c| self.tile.contains(c)).collect()
    }
}

impl fmt::Display for Cfa {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for r in 0..self.height {
            if r > 0 {
                write!(f, "/")?;
            }
            for c in 0..self.width {
                write!(f, "{}", self.tile[r * self.width + c])?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_rgbw_and_bayer() {
        let c = Cfa::parse("RG/BW").unwrap();
        assert_eq!(c.channel_at(0, 0), Channel::R);
        assert_eq!(c.channel_at(1, 0), Channel::G);
        assert_eq!(c.channel_at(0, 1), Channel::B);
        assert_eq!(c.channel_at(1, 1), Channel::W);
        assert_eq!(c.channel_at(2, 3), Channel::B);
        assert_eq!(c.to_string(), "RG/BW");
        let bayer = Cfa::parse("rg/gb").unwrap();
        assert_eq!(bayer.channels(), vec![Channel::R, Channel::G, Channel::B]);
    }

    #[test]
    fn accepts_big_tiles_and_rejects_bad_ones() {
        let row = "RGBWRGBW";
        let eight = [row; 8].join("/");
        assert!(Cfa::parse(&eight).is_ok());
        assert!(Cfa::parse("RGBWRGBWR").is_err());
        assert!(Cfa::parse(&["R"; 9].join("/")).is_err());
        assert!(Cfa::parse("RG/B").is_err());
        assert!(Cfa::parse("RX").is_err());
        assert!(Cfa::parse("").is_err());
        let msg = Cfa::parse("RG/B").unwrap_err().to_string();
        assert!(msg.contains("rectangular"), "{msg}");
    }

    #[test]
    fn mono_is_all_white() {
        assert!(Cfa::mono().is_mono());
        assert_eq!(Cfa::mono().channel_at(17, 5), Channel::W);
    }
}
