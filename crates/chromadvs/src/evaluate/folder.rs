//! A frame folder in the layout of `chromadvs simulate --save-frames DIR` (and of
//! `chromadvs reconstruct -o DIR`): `DIR/timestamps.txt` (one time in seconds per line, frame k on
//! line k + 1), `DIR/frames/NNNNNN.png` (sRGB) and `DIR/log/NNNNNN.npy` (float32 H × W mosaic log
//! brightness), NNNNNN being the zero-padded frame index k.
//!
//! Opening a folder reads and checks only `timestamps.txt`; frames are read one at a time, so
//! memory does not grow with the recording's length.

use std::path::{Path, PathBuf};

use super::image::RgbImage;
use crate::error::{Error, Result, ResultExt};
use crate::io::npy::read_npy_f32;

/// What the folder should look like, for error messages.
const LAYOUT: &str = "expected the layout written by `chromadvs simulate --save-frames` \
    (frames/NNNNNN.png, log/NNNNNN.npy, timestamps.txt)";

/// An opened frame folder: its path and frame times.
#[derive(Clone, Debug)]
pub struct FrameFolder {
    /// The folder.
    pub dir: PathBuf,
    /// Time of frame k, seconds.
    pub times: Vec<f64>,
}

/// A mosaic log-brightness plane read from `log/NNNNNN.npy`.
#[derive(Clone, Debug)]
pub struct LogPlane {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `width · height` values L = ln(I + ε), row-major.
    pub data: Vec<f32>,
}

impl FrameFolder {
    /// Opens `dir` and reads its `timestamps.txt`. `flag` names the option the folder came from
    /// (e.g. `--truth`) for the messages. Times must be finite and non-decreasing.
    pub fn open(dir: &Path, flag: &str) -> Result<FrameFolder> {
        if !dir.is_dir() {
            let problem = if dir.exists() {
                "is not a folder"
            } else {
                "no such folder"
            };
            return Err(Error::io(
                dir,
                std::io::Error::new(std::io::ErrorKind::NotFound, format!("{problem} (given as {flag})")),
            ));
        }
        let ts = dir.join("timestamps.txt");
        if !ts.is_file() {
            return Err(Error::format(dir, "layout", format!("no timestamps.txt; {LAYOUT}")));
        }
        let text = std::fs::read_to_string(&ts).at(&ts)?;
        let times = parse_times(&ts, &text)?;
        Ok(FrameFolder {
            dir: dir.to_path_buf(),
            times,
        })
    }

    /// `frames/NNNNNN.png` of frame `k`.
    pub fn frame_path(&self, k: usize) -> PathBuf {
        self.dir.join("frames").join(format!("{k:06}.png"))
    }

    /// `log/NNNNNN.npy` of frame `k`.
    pub fn log_path(&self, k: usize) -> PathBuf {
        self.dir.join("log").join(format!("{k:06}.npy"))
    }

    /// Reads frame `k`'s PNG.
    pub fn read_frame(&self, k: usize) -> Result<RgbImage> {
        let p = self.frame_path(k);
        if !p.is_file() {
            return Err(Error::format(
                &p,
                format!("frame {k}"),
                format!(
                    "missing, but timestamps.txt lists {} frames; {LAYOUT}",
                    self.times.len()
                ),
            ));
        }
        RgbImage::read(&p)
    }

    /// Reads frame `k`'s log-brightness plane (a 2-D float array).
    pub fn read_log(&self, k: usize) -> Result<LogPlane> {
        let p = self.log_path(k);
        if !p.is_file() {
            return Err(Error::format(
                &p,
                format!("frame {k}"),
                format!("missing (--raw compares log/NNNNNN.npy); {LAYOUT}"),
            ));
        }
        let (shape, data) = read_npy_f32(&p)?;
        if shape.len() != 2 {
            return Err(Error::format(
                &p,
                "shape",
                format!("{shape:?}: expected a 2-D array (height, width)"),
            ));
        }
        Ok(LogPlane {
            width: shape[1],
            height: shape[0],
            data,
        })
    }
}

/// Parses `timestamps.txt`: one time in seconds per line; blank lines and `#` comments are
/// skipped.
fn parse_times(path: &Path, text: &str) -> Result<Vec<f64>> {
    let mut times: Vec<f64> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let s = line.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        let place = format!("line {}", n + 1);
        let t: f64 = s
            .parse()
            .map_err(|_| Error::format(path, &place, format!("'{s}' is not a time in seconds")))?;
        if !t.is_finite() {
            return Err(Error::format(path, &place, format!("time {s} is not finite")));
        }
        if let Some(&prev) = times.last() {
            if t < prev {
                return Err(Error::format(
                    path,
                    &place,
                    format!("time {t} s is before the previous one ({prev} s)"),
                ));
            }
        }
        times.push(t);
    }
    if times.is_empty() {
        return Err(Error::format(path, "timestamps", "no frame times"));
    }
    Ok(times)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_rejects() {
        let p = Path::new("timestamps.txt");
        assert_eq!(
            parse_times(p, "0.000000000\n0.001\n\n# note\n0.002\n").unwrap(),
            vec![0.0, 0.001, 0.002]
        );
        let e = parse_times(p, "0.0\nabc\n").unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("abc"), "{e}");
        assert!(parse_times(p, "0.5\n0.4\n").unwrap_err().to_string().contains("line 2"));
        assert!(parse_times(p, "\n").unwrap_err().to_string().contains("no frame times"));
        assert!(parse_times(p, "inf\n").is_err());
    }

    #[test]
    fn missing_folder_and_layout() {
        let dir = tempfile::tempdir().unwrap();
        let e = FrameFolder::open(&dir.path().join("nope"), "--truth")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("nope") && e.contains("no such folder") && e.contains("--truth"),
            "{e}"
        );
        let e = FrameFolder::open(dir.path(), "--recon").unwrap_err().to_string();
        assert!(e.contains("timestamps.txt") && e.contains("--save-frames"), "{e}");
    }
}
