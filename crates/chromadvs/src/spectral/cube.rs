//! Hyperspectral frame input: a folder of `.npy` cubes, for users with their own spectra.
//!
//! Layout: `DIR/wavelengths.txt` (the band wavelengths in nm, one per line or comma-separated,
//! increasing, within 300–1100 nm; `#` lines skipped), `DIR/*.npy` in natural order (one cube per
//! frame: float32 or float64, shape H × W × B with B bands, values ≥ 0), and frame times from
//! `DIR/timestamps.txt` or `--fps`. A cube holds radiance (relative; 1 in every band is the
//! full-scale white) or, with `--illuminant`, reflectance lit by that illuminant (1 is a perfect
//! white reflector). Between bands the spectrum is interpolated linearly and beyond the first and
//! last band it is held at their values ([`super::basis::tents`]), the same assumption as for the
//! ColorChecker's reflectances.

use super::basis::{tents, SpectralBasis, SpectralPlane};
use super::{Illuminant, GRID_MAX_NM, GRID_MIN_NM};
use crate::error::{Error, Result, ResultExt};
use crate::frames::folder::parse_timestamps;
use crate::frames::{Frame, FrameSource, Pixels};
use crate::io::natsort::sort_natural;
use crate::io::npy::read_npy_f32;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The file naming the bands.
pub const WAVELENGTHS_FILE: &str = "wavelengths.txt";

/// True when `dir` is a cube folder (it has a [`WAVELENGTHS_FILE`]).
pub fn is_cube_folder(dir: &Path) -> bool {
    dir.join(WAVELENGTHS_FILE).is_file()
}

/// A folder of cubes as a frame source.
pub struct CubeSource {
    dir: PathBuf,
    files: Vec<PathBuf>,
    times: Vec<f64>,
    width: usize,
    height: usize,
    next: usize,
    basis: Arc<SpectralBasis>,
    illuminant: Illuminant,
}

/// Parses the band list.
pub fn parse_wavelengths(path: &Path, text: &str) -> Result<Vec<f64>> {
    let mut out: Vec<f64> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let s = line.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        for cell in s.split(',').map(str::trim).filter(|c| !c.is_empty()) {
            let place = format!("line {}", i + 1);
            let nm: f64 = cell
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| Error::format(path, &place, format!("'{cell}' is not a wavelength in nm")))?;
            if !(GRID_MIN_NM..=GRID_MAX_NM).contains(&nm) {
                return Err(Error::format(
                    path,
                    &place,
                    format!("{nm} nm is outside {GRID_MIN_NM}–{GRID_MAX_NM} nm"),
                ));
            }
            if out.last().is_some_and(|&l| nm <= l) {
                return Err(Error::format(path, &place, "wavelengths must increase"));
            }
            out.push(nm);
        }
    }
    if out.is_empty() {
        return Err(Error::format(path, "file", "no wavelengths"));
    }
    if out.len() > 1024 {
        return Err(Error::format(
            path,
            "file",
            format!("{} bands; at most 1024", out.len()),
        ));
    }
    Ok(out)
}

impl CubeSource {
    /// Opens the cube folder `dir`; `fps` replaces `timestamps.txt`; `illuminant` lights
    /// reflectance cubes (None: the cubes are radiance).
    pub fn open(dir: &Path, fps: Option<f64>, illuminant: Option<Illuminant>) -> Result<CubeSource> {
        let wl_path = dir.join(WAVELENGTHS_FILE);
        let text = std::fs::read_to_string(&wl_path).at(&wl_path)?;
        let bands = parse_wavelengths(&wl_path, &text)?;
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .at(dir)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("npy")))
            .collect();
        sort_natural(&mut files);
        if files.is_empty() {
            return Err(Error::format(
                dir,
                "folder",
                "a cube folder (it has wavelengths.txt) but no .npy cubes",
            ));
        }
        let times = match fps {
            Some(f) if f.is_finite() && f > 0.0 => (0..files.len()).map(|i| i as f64 / f).collect(),
            Some(f) => return Err(Error::param("--fps", format!("must be a positive number, got {f}"))),
            None => {
                let ts = dir.join("timestamps.txt");
                let text = std::fs::read_to_string(&ts).map_err(|_| {
                    Error::param(
                        "frame times",
                        format!("cube folder {} has no timestamps.txt; pass --fps F", dir.display()),
                    )
                })?;
                let t = parse_timestamps(&ts, &text)?;
                if t.len() != files.len() {
                    return Err(Error::format(
                        &ts,
                        "file",
                        format!("has {} times for {} cubes", t.len(), files.len()),
                    ));
                }
                t
            }
        };
        let illum = illuminant.unwrap_or(Illuminant::E);
        let light = illum.spectrum();
        let spectra = tents(&bands).iter().map(|t| t.times(&light)).collect();
        let basis = SpectralBasis::new(
            format!(
                "{}-band cube, {} under {}",
                bands.len(),
                if illuminant.is_some() {
                    "reflectance"
                } else {
                    "radiance"
                },
                illum.name()
            ),
            spectra,
            light,
        );
        let (shape, _) = read_npy_f32(&files[0])?;
        let (width, height) = check_shape(&files[0], &shape, bands.len())?;
        Ok(CubeSource {
            dir: dir.to_path_buf(),
            files,
            times,
            width,
            height,
            next: 0,
            basis: Arc::new(basis),
            illuminant: illum,
        })
    }
}

/// (width, height) of a cube of `shape`, which must be H × W × `bands`.
fn check_shape(path: &Path, shape: &[usize], bands: usize) -> Result<(usize, usize)> {
    match shape {
        [h, w, b] if *b == bands && *h > 0 && *w > 0 => Ok((*w, *h)),
        _ => Err(Error::format(
            path,
            "shape",
            format!("{shape:?}: expected (height, width, {bands}) for the {bands} bands of wavelengths.txt"),
        )),
    }
}

impl FrameSource for CubeSource {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn len_hint(&self) -> Option<usize> {
        Some(self.files.len())
    }

    fn next_frame(&mut self) -> Result<Option<Frame>> {
        let Some(path) = self.files.get(self.next) else {
            return Ok(None);
        };
        let (shape, weights) = read_npy_f32(path)?;
        let (w, h) = check_shape(path, &shape, self.basis.len())?;
        if (w, h) != (self.width, self.height) {
            return Err(Error::format(
                path,
                "shape",
                format!("{w}x{h}, but the first cube is {}x{}", self.width, self.height),
            ));
        }
        if let Some(i) = weights.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            let b = self.basis.len();
            return Err(Error::format(
                path,
                format!("pixel ({}, {}) band {}", (i / b) % w, i / b / w, i % b),
                format!("value {} (must be finite and ≥ 0)", weights[i]),
            ));
        }
        let t_s = self.times[self.next];
        self.next += 1;
        Ok(Some(Frame {
            t_s,
            width: w,
            height: h,
            pixels: Pixels::Spectral(SpectralPlane {
                basis: self.basis.clone(),
                weights,
            }),
        }))
    }

    fn describe(&self) -> String {
        format!(
            "{} ({}, {} cubes of {}x{}, illuminant {})",
            self.dir.display(),
            self.basis.description,
            self.files.len(),
            self.width,
            self.height,
            self.illuminant.name()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::npy::write_npy_f32;

    #[test]
    fn cubes_read_with_their_bands_and_bad_ones_are_named() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(WAVELENGTHS_FILE), "# nm\n450, 550\n650\n").unwrap();
        let cube: Vec<f32> = (0..2 * 3 * 3).map(|i| (i % 3) as f32 * 0.5).collect();
        write_npy_f32(&dir.path().join("000000.npy"), &[2, 3, 3], &cube).unwrap();
        write_npy_f32(&dir.path().join("000001.npy"), &[2, 3, 3], &cube).unwrap();
        assert!(is_cube_folder(dir.path()));
        let mut s = CubeSource::open(dir.path(), Some(10.0), None).unwrap();
        assert_eq!(s.size(), (3, 2));
        let f = s.next_frame().unwrap().unwrap();
        let Pixels::Spectral(p) = &f.pixels else { panic!() };
        assert_eq!(p.basis.len(), 3);
        assert_eq!(p.weights, cube);
        assert_eq!(s.next_frame().unwrap().unwrap().t_s, 0.1);
        assert!(s.next_frame().unwrap().is_none());
        // A cube with the wrong band count.
        write_npy_f32(&dir.path().join("000002.npy"), &[2, 3, 2], &cube[..12]).unwrap();
        let mut s = CubeSource::open(dir.path(), Some(10.0), None).unwrap();
        s.next_frame().unwrap();
        s.next_frame().unwrap();
        let e = s.next_frame().unwrap_err().to_string();
        assert!(
            e.contains("000002.npy") && e.contains("expected (height, width, 3)"),
            "{e}"
        );
        let e = parse_wavelengths(Path::new("w.txt"), "500\n400\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("w.txt") && e.contains("line 2") && e.contains("increase"),
            "{e}"
        );
        let e = parse_wavelengths(Path::new("w.txt"), "200\n").unwrap_err().to_string();
        assert!(e.contains("outside"), "{e}");
    }
}
