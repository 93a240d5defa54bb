//! Opening an input by its command-line spec: `stimulus:NAME`, a folder of images, an animated
//! `.gif`, or any other file as a video through ffmpeg.

use std::path::Path;

use crate::error::{Error, Result};
use crate::frames::ffmpeg::VideoSource;
use crate::frames::folder::FolderSource;
use crate::frames::gif::GifSource;
use crate::frames::resize::{Fit, Resized};
use crate::frames::stimulus::{StimulusSource, STIMULUS_NAMES};
use crate::frames::FrameSource;
use crate::spectral::chart::SpectralChartSource;
use crate::spectral::cube::{is_cube_folder, CubeSource};
use crate::spectral::Illuminant;

/// Prefix of built-in stimulus specs (`stimulus:rainbow`).
pub const STIMULUS_PREFIX: &str = "stimulus:";

/// Options that shape how an input is read.
#[derive(Clone, Debug, PartialEq)]
pub struct InputOptions {
    /// `--fps`: frame rate in frames per second. For image folders, frame i is at i / fps seconds
    /// (overriding a `timestamps.txt`); for stimuli it replaces [`InputOptions::stimulus_fps`].
    /// Ignored for video and GIF, whose files carry their own frame times.
    pub fps: Option<f64>,
    /// `--resize WxH`: output size in pixels for folders, GIFs (area/bilinear resampling, see
    /// [`Resized`]) and video (ffmpeg `scale` with `flags=area`). For stimuli it replaces
    /// [`InputOptions::size`] (rendered analytically at that size, no resampling).
    pub resize: Option<(usize, usize)>,
    /// `--size WxH`: stimulus frame size in pixels (default 32 × 32, as in the paper).
    pub size: (usize, usize),
    /// `--duration S`: stimulus duration in seconds (default 1.0).
    pub duration_s: f64,
    /// `--resize-fit`: how `resize` treats another aspect ratio (default: stretch).
    pub fit: Fit,
    /// `--illuminant`: render a chart stimulus spectrally under this light, or light a cube
    /// folder's reflectances (see [`crate::spectral`]).
    pub illuminant: Option<Illuminant>,
    /// Stimulus frame rate in frames per second when `fps` is not given (default 1000, so
    /// events from the analytic stimuli are finely timed; at 32 × 32 that is ~1 Mpixel per
    /// simulated second).
    pub stimulus_fps: f64,
}

impl Default for InputOptions {
    fn default() -> Self {
        InputOptions {
            fps: None,
            resize: None,
            size: (32, 32),
            duration_s: 1.0,
            illuminant: None,
            fit: Fit::Stretch,
            stimulus_fps: 1000.0,
        }
    }
}

/// Opens the input named by `spec`:
///
/// * `stimulus:NAME` (NAME in [`STIMULUS_NAMES`]) → [`StimulusSource`] at `opts.size` (or
///   `opts.resize`), `opts.duration_s`, `opts.fps` or else `opts.stimulus_fps`;
/// * with `opts.illuminant`, a chart stimulus → [`SpectralChartSource`];
/// * a directory with `wavelengths.txt` → [`CubeSource`] (hyperspectral cubes);
/// * a directory → [`FolderSource`] (times from `opts.fps` or its `timestamps.txt`);
/// * a file ending in `.gif` (any case) → [`GifSource`];
/// * any other file → [`VideoSource`] through ffmpeg.
///
/// `opts.resize` wraps folders and GIFs in [`Resized`] and is passed to ffmpeg for video. A path
/// that does not exist is an error naming it.
pub fn open_input(spec: &str, opts: &InputOptions) -> Result<Box<dyn FrameSource>> {
    if let Some(name) = spec.strip_prefix(STIMULUS_PREFIX) {
        let (w, h) = opts.resize.unwrap_or(opts.size);
        let fps = opts.fps.unwrap_or(opts.stimulus_fps);
        if let Some(light) = opts.illuminant {
            return Ok(Box::new(SpectralChartSource::new(
                name,
                w,
                h,
                light,
                opts.duration_s,
                fps,
            )?));
        }
        return Ok(Box::new(StimulusSource::new(name, w, h, opts.duration_s, fps)?));
    }
    let path = Path::new(spec);
    let meta = std::fs::metadata(path).map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::io(
                path,
                std::io::Error::new(
                    e.kind(),
                    format!(
                        "no such file or folder (an input is a folder of images, a video file, a .gif, or {})",
                        STIMULUS_NAMES
                            .iter()
                            .map(|n| format!("{STIMULUS_PREFIX}{n}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                ),
            )
        } else {
            Error::io(path, e)
        }
    })?;
    if meta.is_dir() && is_cube_folder(path) {
        let src = CubeSource::open(path, opts.fps, opts.illuminant)?;
        return Ok(match opts.resize {
            Some((w, h)) => Box::new(Resized::with_fit(src, w, h, opts.fit)?),
            None => Box::new(src),
        });
    }
    if opts.illuminant.is_some() {
        return Err(Error::param(
            "--illuminant",
            format!(
                "{} is not spectral; --illuminant applies to stimulus:checker, stimulus:checker-wave and cube folders (with wavelengths.txt)",
                path.display()
            ),
        ));
    }
    if meta.is_dir() {
        let src = FolderSource::open(path, opts.fps)?;
        return Ok(match opts.resize {
            Some((w, h)) => Box::new(Resized::with_fit(src, w, h, opts.fit)?),
            None => Box::new(src),
        });
    }
    let is_gif = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gif"));
    if is_gif {
        let src = GifSource::open(path)?;
        return Ok(match opts.resize {
            Some((w, h)) => Box::new(Resized::with_fit(src, w, h, opts.fit)?),
            None => Box::new(src),
        });
    }
    match (opts.resize, opts.fit) {
        // ffmpeg scales each axis on its own; crop and pad resample here instead.
        (Some((w, h)), Fit::Crop | Fit::Pad) => Ok(Box::new(Resized::with_fit(
            VideoSource::open(path, None)?,
            w,
            h,
            opts.fit,
        )?)),
        _ => Ok(Box::new(VideoSource::open(path, opts.resize)?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Rgb};

    #[test]
    fn defaults() {
        let o = InputOptions::default();
        assert_eq!(
            (o.size, o.duration_s, o.stimulus_fps, o.fps, o.resize),
            ((32, 32), 1.0, 1000.0, None, None)
        );
    }

    #[test]
    fn stimulus_specs() {
        let mut src = open_input("stimulus:checker", &InputOptions::default()).unwrap();
        assert_eq!(src.size(), (32, 32));
        assert_eq!(src.len_hint(), Some(1001));
        assert_eq!(src.describe(), "stimulus:checker 32x32, 1 s at 1000 fps");
        assert!(src.next_frame().unwrap().is_some());
        let o = InputOptions {
            fps: Some(50.0),
            size: (64, 48),
            duration_s: 0.5,
            ..Default::default()
        };
        let src = open_input("stimulus:blobs", &o).unwrap();
        assert_eq!((src.size(), src.len_hint()), ((64, 48), Some(26)));
        let err = open_input("stimulus:nope", &o).err().unwrap().to_string();
        assert!(err.contains("stimulus:rainbow"), "{err}");
    }

    #[test]
    fn folder_with_resize_and_missing_path() {
        let dir = tempfile::tempdir().unwrap();
        for i in 0..3u8 {
            ImageBuffer::from_fn(8, 6, |x, _| Rgb([x as u8 * 10, i, 0]))
                .save(dir.path().join(format!("{i}.png")))
                .unwrap();
        }
        let o = InputOptions {
            fps: Some(10.0),
            resize: Some((4, 3)),
            ..Default::default()
        };
        let mut src = open_input(dir.path().to_str().unwrap(), &o).unwrap();
        assert_eq!(src.size(), (4, 3));
        let f = src.next_frame().unwrap().unwrap();
        assert_eq!((f.width, f.height), (4, 3));
        // Box average of x = 0 and 1: (0 + 10) / 2 / 255.
        assert!((f.rgb(0, 0)[0] - 5.0 / 255.0).abs() < 1e-6);

        let missing = dir.path().join("missing.mp4");
        let err = open_input(missing.to_str().unwrap(), &o).err().unwrap().to_string();
        assert!(err.contains("missing.mp4") && err.contains("no such file"), "{err}");
    }

    #[test]
    fn gif_and_video_dispatch() {
        use image::codecs::gif::GifEncoder;
        use image::{Delay, Frame, RgbaImage};
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.GIF");
        {
            let mut enc = GifEncoder::new(std::fs::File::create(&p).unwrap());
            for _ in 0..2 {
                let img = RgbaImage::from_pixel(4, 4, image::Rgba([9, 9, 9, 255]));
                enc.encode_frame(Frame::from_parts(img, 0, 0, Delay::from_numer_denom_ms(50, 1)))
                    .unwrap();
            }
        }
        let src = open_input(p.to_str().unwrap(), &InputOptions::default()).unwrap();
        assert!(src.describe().starts_with("gif "));
        let video = "/work/shared/data/video/carphone_pristine.mp4";
        let have = std::process::Command::new("ffprobe").arg("-version").output().is_ok();
        if have && Path::new(video).exists() {
            let o = InputOptions {
                resize: Some((88, 72)),
                ..Default::default()
            };
            let src = open_input(video, &o).unwrap();
            assert_eq!(src.size(), (88, 72));
            assert!(src.describe().starts_with("video "));
        } else {
            crate::test_skips::skip("note: ffmpeg or the test video is missing; skipping the video part");
        }
    }
}
