//! Colour calibration: a 3 × 3 colour-correction matrix (CCM) fitted by least squares from a
//! reconstruction of the ColorChecker, the "standard color calibration" the paper leaves for
//! future work (Sec. IV.B, V).
//!
//! Input: a reconstruction folder (`frames/NNNNNN.png`, `timestamps.txt`) of `stimulus:checker`, or of
//! a recording of a real chart with the patch rectangles given in a file. For each frame at time t,
//! the 24 patch rectangles are [`checker_patch_rect`]`(width, height, t)` (the stimulus's own layout
//! at that time) or the fixed rectangles of `--patches FILE`; each is shrunk by
//! [`EDGE_MARGIN`] pixels so that demosaicking's bleed across patch edges is left out. The mean of
//! the reconstruction's linear RGB (decoded from sRGB) over each patch is paired with the patch's
//! reference colour: the stimulus's own sRGB values ([`patch_rgb`]), linearised. Patches with clipped
//! pixels (a channel at 0 or 255 in more than 1 % of the patch) are left out, since clipping breaks
//! the linear relation the matrix models.
//!
//! The matrix M minimises Σ ‖M x − y‖² over all (reconstructed x, reference y) pairs:
//! M = (Σ y xᵀ)(Σ x xᵀ)⁻¹, from sums accumulated frame by frame (bounded memory). Apply it with
//! `reconstruct --ccm FILE` and the same `--white-balance` as the calibration run: it acts on linear
//! RGB after white balance, before sRGB encoding.
//!
//! File format (TOML): `matrix = [[m00, m01, m02], [m10, m11, m12], [m20, m21, m22]]`, rows
//! producing R, G, B, plus informational keys written by [`write_ccm`].

// 3 × 3 matrix algebra reads best with explicit row and column indices.
#![allow(clippy::needless_range_loop)]

use super::colour::Ccm;
use crate::error::{Error, Result, ResultExt};
use crate::frames::folder::{decode_image, parse_timestamps};
use crate::frames::stimulus::checker::{checker_patch_rect, patch_rgb, NAMES};
use crate::io::atomic::write_atomic;
use crate::io::natsort::sort_natural;
use crate::sensor::srgb_to_linear;
use std::path::{Path, PathBuf};

/// Pixels removed from each side of a patch rectangle before averaging.
pub const EDGE_MARGIN: usize = 1;
/// Fewest pixels a patch needs in a frame to be used.
pub const MIN_PATCH_PIXELS: usize = 4;
/// Largest fraction of clipped pixels a patch may have.
pub const MAX_CLIPPED_FRACTION: f64 = 0.01;

/// Settings of a calibration.
#[derive(Clone, Debug, Default)]
pub struct CalibrateOptions {
    /// Ignore frames before this time, s (a reconstruction from a white start needs time to build up).
    pub skip_s: f64,
    /// Fixed patch rectangles (24 lines `x0 y0 x1 y1`, end-exclusive pixels) instead of the moving
    /// stimulus layout.
    pub patches: Option<PathBuf>,
}

/// One patch's fit statistics.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PatchFit {
    /// Patch name.
    pub name: &'static str,
    /// Frames in which the patch was used.
    pub samples: u64,
    /// RMS linear-RGB error of the patch means before correction.
    pub rms_before: f64,
    /// After correction.
    pub rms_after: f64,
}

/// The result of a calibration.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CalibrationReport {
    /// The fitted matrix (rows give R, G, B).
    #[serde(skip)]
    pub ccm: Ccm,
    /// The matrix as rows, for JSON.
    pub matrix: [[f64; 3]; 3],
    /// Frames read.
    pub frames: u64,
    /// (patch, frame) pairs fitted.
    pub samples: u64,
    /// RMS linear-RGB error over all pairs before correction.
    pub rms_before: f64,
    /// After correction.
    pub rms_after: f64,
    /// Per patch.
    pub patches: Vec<PatchFit>,
}

/// Normal-equation sums of a set of pairs.
#[derive(Clone, Copy, Debug, Default)]
struct Sums {
    n: u64,
    xx: [[f64; 3]; 3],
    yx: [[f64; 3]; 3],
    yy: f64,
    /// Σ ‖x − y‖² (the uncorrected error).
    d2: f64,
}

impl Sums {
    fn add(&mut self, x: [f64; 3], y: [f64; 3]) {
        self.n += 1;
        for r in 0..3 {
            for c in 0..3 {
                self.xx[r][c] += x[r] * x[c];
                self.yx[r][c] += y[r] * x[c];
            }
            self.yy += y[r] * y[r];
            self.d2 += (x[r] - y[r]).powi(2);
        }
    }

    fn merge(&mut self, o: &Sums) {
        self.n += o.n;
        for r in 0..3 {
            for c in 0..3 {
                self.xx[r][c] += o.xx[r][c];
                self.yx[r][c] += o.yx[r][c];
            }
        }
        self.yy += o.yy;
        self.d2 += o.d2;
    }

    /// Σ ‖M x − y‖² = tr(M Sxx Mᵀ) − 2 tr(M Syxᵀ) + Σ yᵀy.
    fn residual(&self, m: &Ccm) -> f64 {
        let m = &m.0;
        let mut s = self.yy;
        for r in 0..3 {
            for a in 0..3 {
                for b in 0..3 {
                    s += m[r][a] * self.xx[a][b] * m[r][b];
                }
                s -= 2.0 * m[r][a] * self.yx[r][a];
            }
        }
        s.max(0.0)
    }
}

/// The inverse of a 3 × 3 matrix, or `None` when it is (numerically) singular.
pub(crate) fn invert3(a: &[[f64; 3]; 3]) -> Option<[[f64; 3]; 3]> {
    let det = a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1]) - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
        + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]);
    let scale = a.iter().flatten().map(|v| v.abs()).fold(0.0, f64::max);
    // Also rejects a NaN determinant.
    if det.is_nan() || det.abs() <= 1e-12 * scale.powi(3) {
        return None;
    }
    let mut inv = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            let (r1, r2) = ((c + 1) % 3, (c + 2) % 3);
            let (c1, c2) = ((r + 1) % 3, (r + 2) % 3);
            inv[r][c] = (a[r1][c1] * a[r2][c2] - a[r1][c2] * a[r2][c1]) / det;
        }
    }
    Some(inv)
}

/// The least-squares matrix of `pairs` (reconstructed, reference): M = (Σ y xᵀ)(Σ x xᵀ)⁻¹.
pub fn fit_ccm(pairs: &[([f64; 3], [f64; 3])]) -> Result<Ccm> {
    let mut s = Sums::default();
    for &(x, y) in pairs {
        s.add(x, y);
    }
    fit_sums(&s)
}

fn fit_sums(s: &Sums) -> Result<Ccm> {
    let inv = invert3(&s.xx).ok_or_else(|| {
        Error::param(
            "calibration",
            format!(
                "the {} patch samples do not span three colours; cannot fit a 3x3 matrix",
                s.n
            ),
        )
    })?;
    let mut m = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            m[r][c] = (0..3).map(|k| s.yx[r][k] * inv[k][c]).sum();
        }
    }
    Ok(Ccm(m))
}

/// Reads fixed patch rectangles: 24 lines `x0 y0 x1 y1` (blank lines and `#` comments skipped).
pub fn read_patches(path: &Path) -> Result<[(usize, usize, usize, usize); 24]> {
    let text = std::fs::read_to_string(path).at(path)?;
    let mut rects = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let v: Vec<usize> = l
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<usize>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| {
                Error::format(
                    path,
                    format!("line {}", i + 1),
                    "expected four pixel numbers x0 y0 x1 y1",
                )
            })?;
        if v.len() != 4 || v[2] <= v[0] || v[3] <= v[1] {
            return Err(Error::format(
                path,
                format!("line {}", i + 1),
                "expected x0 y0 x1 y1 with x1 > x0 and y1 > y0 (end-exclusive)",
            ));
        }
        rects.push((v[0], v[1], v[2], v[3]));
    }
    rects
        .try_into()
        .map_err(|r: Vec<_>| Error::format(path, "patches", format!("{} rectangles, the chart has 24", r.len())))
}

/// Fits a CCM from the reconstruction in `dir` (see the module docs).
pub fn calibrate(dir: &Path, opts: &CalibrateOptions) -> Result<CalibrationReport> {
    let ts_path = dir.join("timestamps.txt");
    let text = std::fs::read_to_string(&ts_path).at(&ts_path)?;
    let times = parse_timestamps(&ts_path, &text)?;
    let frames_dir = dir.join("frames");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&frames_dir)
        .at(&frames_dir)?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png")))
        .collect();
    sort_natural(&mut files);
    if files.len() != times.len() {
        return Err(Error::format(
            &ts_path,
            "timestamps",
            format!(
                "{} times for {} frames in {}",
                times.len(),
                files.len(),
                frames_dir.display()
            ),
        ));
    }
    let fixed = opts.patches.as_deref().map(read_patches).transpose()?;
    let reference: [[f64; 3]; 24] = std::array::from_fn(|i| patch_rgb(i).map(|v| srgb_to_linear(v) as f64));
    let mut per_patch = [Sums::default(); 24];
    let mut frames = 0u64;
    for (path, &t) in files.iter().zip(&times) {
        if t < opts.skip_s {
            continue;
        }
        let (w, h, pixels) = decode_image(path)?;
        frames += 1;
        let rects = fixed.unwrap_or_else(|| checker_patch_rect(w, h, t));
        for (i, &(x0, y0, x1, y1)) in rects.iter().enumerate() {
            let (x0, y0) = (x0 + EDGE_MARGIN, y0 + EDGE_MARGIN);
            let (x1, y1) = (
                x1.saturating_sub(EDGE_MARGIN).min(w),
                y1.saturating_sub(EDGE_MARGIN).min(h),
            );
            if x1 <= x0 || y1 <= y0 || (x1 - x0) * (y1 - y0) < MIN_PATCH_PIXELS {
                continue;
            }
            let mut sum = [0.0f64; 3];
            let mut clipped = 0usize;
            let n = (x1 - x0) * (y1 - y0);
            for y in y0..y1 {
                for x in x0..x1 {
                    let k = (y * w + x) * 3;
                    for c in 0..3 {
                        let v = pixels.value(k + c);
                        if v <= 0.0 || v >= 1.0 {
                            clipped += 1;
                        }
                        sum[c] += srgb_to_linear(v) as f64;
                    }
                }
            }
            if clipped as f64 > MAX_CLIPPED_FRACTION * (3 * n) as f64 {
                continue;
            }
            per_patch[i].add(sum.map(|s| s / n as f64), reference[i]);
        }
    }
    let mut all = Sums::default();
    for s in &per_patch {
        all.merge(s);
    }
    if all.n == 0 {
        return Err(Error::param(
            "calibration",
            format!(
                "no usable patch in {} frames of {} (patches too small, clipped, or before --skip)",
                frames,
                dir.display()
            ),
        ));
    }
    let ccm = fit_sums(&all)?;
    let rms = |d2: f64, n: u64| if n > 0 { (d2 / (3 * n) as f64).sqrt() } else { 0.0 };
    let patches = per_patch
        .iter()
        .enumerate()
        .map(|(i, s)| PatchFit {
            name: NAMES[i],
            samples: s.n,
            rms_before: rms(s.d2, s.n),
            rms_after: rms(s.residual(&ccm), s.n),
        })
        .collect();
    Ok(CalibrationReport {
        matrix: ccm.0,
        ccm,
        frames,
        samples: all.n,
        rms_before: rms(all.d2, all.n),
        rms_after: rms(all.residual(&ccm), all.n),
        patches,
    })
}

/// The TOML form of a CCM file.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct CcmFile {
    matrix: [[f64; 3]; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    samples: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rms_before: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    rms_after: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    source: Option<String>,
}

/// Writes `ccm` as TOML to `path` (atomically; `outputs` says whether an existing file may be replaced),
/// with the fit statistics of `report` if given.
pub fn write_ccm(
    path: &Path,
    ccm: &Ccm,
    report: Option<&CalibrationReport>,
    source: Option<&str>,
    outputs: &crate::io::output::Outputs,
) -> Result<()> {
    let f = CcmFile {
        matrix: ccm.0,
        samples: report.map(|r| r.samples),
        rms_before: report.map(|r| r.rms_before),
        rms_after: report.map(|r| r.rms_after),
        source: source.map(str::to_string),
    };
    let body = toml::to_string(&f).map_err(|e| Error::External(format!("CCM as TOML: {e}")))?;
    let text = format!(
        "# chromadvs colour-correction matrix: linear RGB out = matrix x linear RGB in (rows give R, G, B),\n\
         # applied after white balance. Use with: chromadvs reconstruct ... --ccm {}\n{body}",
        path.display()
    );
    write_atomic(path, text.as_bytes(), outputs)
}

/// Reads a CCM TOML file.
pub fn read_ccm(path: &Path) -> Result<Ccm> {
    let text = std::fs::read_to_string(path).at(path)?;
    let f: CcmFile = toml::from_str(&text).map_err(|e| {
        let place = e
            .span()
            .map(|s| format!("line {}", text[..s.start.min(text.len())].matches('\n').count() + 1))
            .unwrap_or_else(|| "toml".into());
        Error::format(path, place, e.message().to_string())
    })?;
    if let Some(v) = f.matrix.iter().flatten().find(|v| !v.is_finite()) {
        return Err(Error::format(path, "matrix", format!("{v} is not a finite number")));
    }
    Ok(Ccm(f.matrix))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn least_squares_recovers_a_known_matrix() {
        let m = [[1.2, -0.1, 0.05], [0.02, 0.9, 0.1], [-0.03, 0.2, 1.4]];
        let inputs: Vec<[f64; 3]> = (0..24)
            .map(|i| patch_rgb(i).map(|v| srgb_to_linear(v) as f64))
            .collect();
        let pairs: Vec<_> = inputs
            .iter()
            .map(|x| (*x, std::array::from_fn(|r| (0..3).map(|c| m[r][c] * x[c]).sum())))
            .collect();
        let fit = fit_ccm(&pairs).unwrap();
        for r in 0..3 {
            for c in 0..3 {
                assert!((fit.0[r][c] - m[r][c]).abs() < 1e-9);
            }
        }
        // Greys alone cannot determine a 3x3 matrix.
        let grey: Vec<_> = (0..5).map(|i| ([i as f64; 3], [i as f64; 3])).collect();
        assert!(fit_ccm(&grey).is_err());
    }

    #[test]
    fn ccm_files_round_trip_and_bad_ones_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("ccm.toml");
        let m = Ccm([[1.5, 0.0, -0.25], [0.0, 1.0, 0.0], [0.125, 0.0, 0.75]]);
        write_ccm(&p, &m, None, Some("test"), &Default::default()).unwrap();
        assert_eq!(read_ccm(&p).unwrap(), m);
        std::fs::write(&p, "matrix = [[1, 0, 0], [0, 1, 0]]\n").unwrap();
        let e = read_ccm(&p).unwrap_err().to_string();
        assert!(e.contains("ccm.toml") && e.contains("line 1"), "{e}");
    }

    #[test]
    fn patch_files_need_24_rectangles() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("p.txt");
        let body: String = (0..24).map(|i| format!("{} 0 {} 5\n", i * 6, i * 6 + 5)).collect();
        std::fs::write(&p, format!("# chart\n{body}")).unwrap();
        assert_eq!(read_patches(&p).unwrap()[3], (18, 0, 23, 5));
        std::fs::write(&p, "1 2 3 4\n").unwrap();
        assert!(read_patches(&p).unwrap_err().to_string().contains("24"));
        std::fs::write(&p, "1 2 0 4\n").unwrap();
        assert!(read_patches(&p).is_err());
    }
}
