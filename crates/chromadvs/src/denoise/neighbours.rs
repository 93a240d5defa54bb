//! Which pixels count as a pixel's neighbours, for the correlation filter and the hot-pixel test.
//!
//! On a colour sensor the pixels next to a red pixel are green and blue; a change that only red
//! sees (a red object moving over black) makes no event there. So by default a pixel's neighbours
//! are the nearest pixels of its own CFA channel: those of the same channel within one CFA tile in
//! x and in y ([`Neighbourhood::SameChannel`]). On a Bayer sensor an R or B pixel has 8 (two pixels
//! away), a G pixel 12 (its 4 diagonal G pixels and 8 two pixels away); on an RGBW 2 × 2 tile every
//! pixel has 8, two pixels away; on a mono sensor the 8 adjacent pixels.
//! [`Neighbourhood::Adjacent`] is the classic choice of jAER's background-activity filter: the 8
//! adjacent pixels, whatever their channel.

use crate::error::{Error, Result};
use crate::sensor::Cfa;

/// The neighbourhood of a pixel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Neighbourhood {
    /// The pixels of the same CFA channel within one CFA tile in x and y.
    SameChannel,
    /// The 8 adjacent pixels, any channel.
    Adjacent,
}

impl Neighbourhood {
    /// Parses `same-channel` or `adjacent`.
    pub fn parse(s: &str) -> Result<Neighbourhood> {
        match s.trim().to_ascii_lowercase().as_str() {
            "same-channel" | "same" | "channel" => Ok(Neighbourhood::SameChannel),
            "adjacent" | "any" => Ok(Neighbourhood::Adjacent),
            _ => Err(Error::param(
                "--ba-neighbours",
                format!("'{s}' (use same-channel or adjacent)"),
            )),
        }
    }

    /// The name as written on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Neighbourhood::SameChannel => "same-channel",
            Neighbourhood::Adjacent => "adjacent",
        }
    }
}

/// The neighbour offsets (dx, dy) of each CFA tile position, for one neighbourhood and CFA.
#[derive(Clone, Debug)]
pub struct Offsets {
    /// Tile size.
    pub tile: (usize, usize),
    /// Per tile position (row-major within the tile): the offsets of its neighbours.
    pub by_phase: Vec<Vec<(isize, isize)>>,
    /// Largest |dx| and |dy| of any offset.
    pub reach: (usize, usize),
}

impl Offsets {
    /// The offsets of `n` on `cfa`.
    pub fn new(n: Neighbourhood, cfa: &Cfa) -> Offsets {
        let (tw, th) = (cfa.tile_width(), cfa.tile_height());
        let mut by_phase = Vec::with_capacity(tw * th);
        for py in 0..th {
            for px in 0..tw {
                let mut v = Vec::new();
                match n {
                    Neighbourhood::Adjacent => {
                        for dy in -1isize..=1 {
                            for dx in -1isize..=1 {
                                if (dx, dy) != (0, 0) {
                                    v.push((dx, dy));
                                }
                            }
                        }
                    }
                    Neighbourhood::SameChannel => {
                        // The tile is periodic: compare channels at positions taken modulo it.
                        let own = cfa.channel_at(px, py);
                        let (rx, ry) = (tw as isize, th as isize);
                        for dy in -ry..=ry {
                            for dx in -rx..=rx {
                                let qx = (px as isize + dx).rem_euclid(rx) as usize;
                                let qy = (py as isize + dy).rem_euclid(ry) as usize;
                                if (dx, dy) != (0, 0) && cfa.channel_at(qx, qy) == own {
                                    v.push((dx, dy));
                                }
                            }
                        }
                    }
                }
                by_phase.push(v);
            }
        }
        let reach = by_phase.iter().flatten().fold((0, 0), |(a, b), &(dx, dy)| {
            (a.max(dx.unsigned_abs()), b.max(dy.unsigned_abs()))
        });
        Offsets {
            tile: (tw, th),
            by_phase,
            reach,
        }
    }

    /// The offsets of pixel (x, y).
    #[inline]
    pub fn of(&self, x: usize, y: usize) -> &[(isize, isize)] {
        &self.by_phase[(y % self.tile.1) * self.tile.0 + x % self.tile.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_channel_neighbours_of_a_bayer_tile() {
        let cfa = Cfa::parse("RG/GB").unwrap();
        let o = Offsets::new(Neighbourhood::SameChannel, &cfa);
        // R at (0, 0): 8 R pixels two apart.
        let r = o.of(0, 0);
        assert_eq!(r.len(), 8);
        assert!(r.iter().all(|&(dx, dy)| dx % 2 == 0 && dy % 2 == 0));
        // G at (1, 0): its 4 diagonal G pixels and 8 two apart.
        let g = o.of(1, 0);
        assert_eq!(g.len(), 12);
        assert!(g.contains(&(1, 1)) && g.contains(&(-1, -1)) && g.contains(&(2, 0)) && g.contains(&(2, 2)));
        assert!(!g.contains(&(1, 0)) && !g.contains(&(0, 1)));
        // Every offset lands on the same channel, wherever the pixel is.
        for (x, y) in [(4usize, 6usize), (5, 6), (4, 7), (5, 7)] {
            for &(dx, dy) in o.of(x, y) {
                let (qx, qy) = ((x as isize + dx) as usize, (y as isize + dy) as usize);
                assert_eq!(cfa.channel_at(qx, qy), cfa.channel_at(x, y));
            }
        }
        assert_eq!(o.reach, (2, 2));
        let mono = Offsets::new(Neighbourhood::SameChannel, &Cfa::mono());
        assert_eq!(mono.of(3, 3).len(), 8);
        assert_eq!(mono.reach, (1, 1));
        let adj = Offsets::new(Neighbourhood::Adjacent, &cfa);
        assert_eq!(adj.of(0, 0).len(), 8);
        assert_eq!(adj.reach, (1, 1));
    }

    #[test]
    fn names_parse() {
        for n in [Neighbourhood::SameChannel, Neighbourhood::Adjacent] {
            assert_eq!(Neighbourhood::parse(n.name()).unwrap(), n);
        }
        assert!(Neighbourhood::parse("diagonal").is_err());
    }
}
