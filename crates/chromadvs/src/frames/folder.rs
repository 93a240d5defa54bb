//! Folders of still images as a frame source: natural file-name order, frame times from
//! `timestamps.txt` or a frame rate, full-precision decoding (8-bit, 16-bit, float) and parallel
//! read-ahead decoding with a bounded window.

use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageDecoder};

use crate::error::{Error, Result, ResultExt};
use crate::frames::ahead::ReadAhead;
use crate::frames::{Frame, FrameSource, Pixels};
use crate::io::natsort::sort_natural;

/// File extensions (lower case) read as frames. GIFs are not frames of a folder (open an animated
/// GIF directly instead).
pub const IMAGE_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg", "tif", "tiff", "hdr", "exr"];

/// Name of the optional per-frame time file inside the folder.
pub const TIMESTAMPS_FILE: &str = "timestamps.txt";

/// True when `path` has one of [`IMAGE_EXTENSIONS`] (case-insensitive).
pub fn is_image_file(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .map(|e| IMAGE_EXTENSIONS.iter().any(|x| x.eq_ignore_ascii_case(e)))
        .unwrap_or(false)
}

/// Decodes one image file at its full precision: 8-bit grey images give [`Pixels::Grey8`], other
/// 8-bit images [`Pixels::Rgb8`], 16-bit
/// (PNG, TIFF) [`Pixels::Rgb16`], float (EXR, HDR, 32-bit float TIFF) [`Pixels::RgbF32`]. Gray,
/// gray+alpha and RGBA are converted to RGB at the same depth; alpha is dropped (not composited).
///
/// Returns (width, height, pixels). Errors name the file.
pub fn decode_image(path: &Path) -> Result<(usize, usize, Pixels)> {
    let cannot = |e: image::ImageError| Error::format(path, "image", format!("cannot decode: {e}"));
    let decoder = image::ImageReader::open(path)
        .at(path)?
        .with_guessed_format()
        .at(path)?
        .into_decoder()
        .map_err(cannot)?;
    let (w, h) = decoder.dimensions();
    let (w, h) = (w as usize, h as usize);
    // The same allocation check `ImageReader::decode` makes before it decodes.
    image::Limits::default()
        .reserve(decoder.total_bytes())
        .map_err(cannot)?;
    match decoder.color_type() {
        // 8-bit grey and RGB: decoded straight into the frame's buffer, grey kept as grey (it
        // reads as R = G = B, as the PNG and TIFF specifications define a grey sample).
        // `DynamicImage::into_rgb8` made RGB of it through a per-sample float conversion that
        // took more CPU than the decoding itself.
        image::ColorType::L8 => {
            let mut grey = vec![0u8; w * h];
            decoder.read_image(&mut grey).map_err(cannot)?;
            Ok((w, h, Pixels::Grey8(grey)))
        }
        image::ColorType::Rgb8 => {
            let mut rgb = vec![0u8; w * h * 3];
            decoder.read_image(&mut rgb).map_err(cannot)?;
            Ok((w, h, Pixels::Rgb8(rgb)))
        }
        _ => {
            let img = DynamicImage::from_decoder(decoder).map_err(cannot)?;
            use DynamicImage as D;
            let pixels = match img {
                D::ImageLuma8(_) | D::ImageLumaA8(_) | D::ImageRgb8(_) | D::ImageRgba8(_) => {
                    Pixels::Rgb8(img.into_rgb8().into_raw())
                }
                D::ImageLuma16(_) | D::ImageLumaA16(_) | D::ImageRgb16(_) | D::ImageRgba16(_) => {
                    Pixels::Rgb16(img.into_rgb16().into_raw())
                }
                _ => Pixels::RgbF32(img.into_rgb32f().into_raw()),
            };
            Ok((w, h, pixels))
        }
    }
}

/// Parses a `timestamps.txt`: one time in seconds per line; blank lines and lines starting with
/// `#` are skipped. Times must be finite, within ±[`crate::simulate::MAX_FRAME_TIME_S`] and strictly
/// increasing. Errors name the file and line.
pub fn parse_timestamps(path: &Path, text: &str) -> Result<Vec<f64>> {
    let mut times: Vec<f64> = Vec::new();
    let mut prev_line = 0;
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        let s = line.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        let place = format!("line {lineno}");
        let t: f64 = s
            .parse()
            .map_err(|_| Error::format(path, &place, format!("'{s}' is not a time in seconds")))?;
        if !t.is_finite() {
            return Err(Error::format(path, &place, format!("time '{s}' is not finite")));
        }
        if t.abs() > crate::simulate::MAX_FRAME_TIME_S {
            return Err(Error::format(
                path,
                &place,
                format!(
                    "time {t} s is beyond ±{:e} s (about 31 years), the simulator's range",
                    crate::simulate::MAX_FRAME_TIME_S
                ),
            ));
        }
        if let Some(&p) = times.last() {
            if t <= p {
                return Err(Error::format(
                    path,
                    &place,
                    format!("time {t} s is not after the previous time {p} s (line {prev_line}); times must strictly increase"),
                ));
            }
        }
        times.push(t);
        prev_line = lineno;
    }
    Ok(times)
}

/// A folder of image files read as frames in natural file-name order.
///
/// Frame times: `fps` given → t_i = i / fps seconds (this wins over a `timestamps.txt`);
/// otherwise `DIR/timestamps.txt` (one time in seconds per line, as many as images, strictly
/// increasing, used as written, not shifted to start at 0); neither → an error.
///
/// If `DIR` holds no images but has a `frames/` subfolder (the layout `--save-frames` writes),
/// the images are read from `DIR/frames/` and `timestamps.txt` from `DIR` (or `DIR/frames/`).
///
/// Decoding reads ahead: up to [`FolderSource::prefetch`] frames (default 2 × rayon threads) are
/// decoded in parallel on the rayon pool while frames are returned in order, so memory is bounded
/// by that window.
pub struct FolderSource {
    dir: PathBuf,
    files: Vec<PathBuf>,
    times: Vec<f64>,
    width: usize,
    height: usize,
    /// Index of the next frame to return.
    next: usize,
    ahead: ReadAhead,
    failed: bool,
}

impl FolderSource {
    /// Lists the images in `dir` and sets up their times (see the type's docs). The first image's
    /// header is read to learn the frame size. `fps` must be positive and finite.
    pub fn open(dir: &Path, fps: Option<f64>) -> Result<FolderSource> {
        let mut files = list_images(dir)?;
        let mut ts_dirs = vec![dir.to_path_buf()];
        if files.is_empty() {
            let sub = dir.join("frames");
            if sub.is_dir() {
                files = list_images(&sub)?;
                ts_dirs.push(sub);
            }
        }
        if files.is_empty() {
            return Err(Error::format(
                dir,
                "folder",
                format!("no image files ({}) found", IMAGE_EXTENSIONS.join(", ")),
            ));
        }
        sort_natural(&mut files);
        let n = files.len();

        let times = if let Some(fps) = fps {
            if !(fps.is_finite() && fps > 0.0) {
                return Err(Error::param("--fps", format!("must be a positive number, got {fps}")));
            }
            (0..n).map(|i| i as f64 / fps).collect()
        } else if let Some(ts) = ts_dirs.iter().map(|d| d.join(TIMESTAMPS_FILE)).find(|p| p.is_file()) {
            let text = std::fs::read_to_string(&ts).at(&ts)?;
            let times = parse_timestamps(&ts, &text)?;
            if times.len() != n {
                return Err(Error::format(
                    &ts,
                    "file",
                    format!(
                        "has {} times but the folder {} has {n} images; give one time per image",
                        times.len(),
                        dir.display()
                    ),
                ));
            }
            times
        } else {
            return Err(Error::param(
                "frame times",
                format!(
                    "folder {} has no {TIMESTAMPS_FILE}; pass --fps F or add {TIMESTAMPS_FILE} with one time in seconds per image",
                    dir.display()
                ),
            ));
        };

        let (w, h) = image::ImageReader::open(&files[0])
            .at(&files[0])?
            .with_guessed_format()
            .at(&files[0])?
            .into_dimensions()
            .map_err(|e| Error::format(&files[0], "image", format!("cannot read header: {e}")))?;

        Ok(FolderSource {
            dir: dir.to_path_buf(),
            ahead: ReadAhead::new(files.len()),
            files,
            times,
            width: w as usize,
            height: h as usize,
            next: 0,
            failed: false,
        })
    }

    /// Sets the read-ahead window: up to `n` frames are decoded in parallel ahead of the reader.
    /// `0` decodes each frame on demand in the caller's thread.
    pub fn prefetch(mut self, n: usize) -> Self {
        self.ahead.set_window(n);
        self
    }

    /// The image files, in frame order.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Frame times in seconds, in frame order.
    pub fn times(&self) -> &[f64] {
        &self.times
    }
}

fn list_images(dir: &Path) -> Result<Vec<PathBuf>> {
    let rd = std::fs::read_dir(dir).at(dir)?;
    let mut files = Vec::new();
    for entry in rd {
        let entry = entry.at(dir)?;
        let p = entry.path();
        if is_image_file(&p) && p.is_file() {
            files.push(p);
        }
    }
    Ok(files)
}

/// Decodes frame `index` from `path` and checks its size against the first frame's.
fn load_frame(path: &Path, index: usize, t_s: f64, w0: usize, h0: usize) -> Result<Frame> {
    let (w, h, pixels) = decode_image(path).map_err(|e| match e {
        Error::Format {
            path, problem, kind, ..
        } => Error::Format {
            path,
            place: format!("frame {index}"),
            problem,
            kind,
        },
        other => other,
    })?;
    if (w, h) != (w0, h0) {
        return Err(Error::format(
            path,
            format!("frame {index}"),
            format!("frame is {w}x{h} but the first frame is {w0}x{h0}; all frames must have the same size"),
        ));
    }
    Ok(Frame {
        t_s,
        width: w,
        height: h,
        pixels,
    })
}

impl FrameSource for FolderSource {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn len_hint(&self) -> Option<usize> {
        Some(self.files.len())
    }

    fn next_frame(&mut self) -> Result<Option<Frame>> {
        if self.failed || self.next >= self.files.len() {
            return Ok(None);
        }
        let (files, times, (w, h)) = (&self.files, &self.times, (self.width, self.height));
        let result = self.ahead.next(self.next, |i| {
            let (path, t) = (files[i].clone(), times[i]);
            move || load_frame(&path, i, t, w, h)
        });
        self.next += 1;
        match result {
            Ok(f) => Ok(Some(f)),
            Err(e) => {
                self.failed = true;
                self.ahead.clear();
                Err(e)
            }
        }
    }

    fn describe(&self) -> String {
        format!("folder {} ({} frames)", self.dir.display(), self.files.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Luma, Rgb, Rgba};

    fn write_rgb8(path: &Path, w: u32, h: u32, seed: u8) {
        let img = ImageBuffer::from_fn(w, h, |x, y| {
            Rgb([seed.wrapping_add(x as u8), (y as u8).wrapping_mul(3), seed ^ 0x5a])
        });
        img.save(path).unwrap();
    }

    fn all_frames(src: &mut dyn FrameSource) -> Result<Vec<Frame>> {
        let mut v = Vec::new();
        while let Some(f) = src.next_frame()? {
            v.push(f);
        }
        Ok(v)
    }

    #[test]
    fn eight_bit_png_natural_order_and_fps() {
        let dir = tempfile::tempdir().unwrap();
        for i in [10u8, 2, 1, 33] {
            write_rgb8(&dir.path().join(format!("frame{i}.png")), 5, 4, i);
        }
        std::fs::write(dir.path().join("notes.md"), "ignored").unwrap();
        let mut src = FolderSource::open(dir.path(), Some(50.0)).unwrap();
        assert_eq!(src.size(), (5, 4));
        assert_eq!(src.len_hint(), Some(4));
        assert!(src.describe().contains("(4 frames)"));
        let frames = all_frames(&mut src).unwrap();
        assert_eq!(frames.len(), 4);
        for (k, (f, seed)) in frames.iter().zip([1u8, 2, 10, 33]).enumerate() {
            assert_eq!(f.t_s, k as f64 / 50.0);
            let Pixels::Rgb8(v) = &f.pixels else {
                panic!("expected Rgb8")
            };
            // Pixel (3, 2).
            let i = (2 * 5 + 3) * 3;
            assert_eq!(&v[i..i + 3], &[seed + 3, 6, seed ^ 0x5a]);
        }
        assert!(src.next_frame().unwrap().is_none());
    }

    #[test]
    fn sixteen_bit_png_is_exact() {
        let dir = tempfile::tempdir().unwrap();
        let img: ImageBuffer<Rgb<u16>, Vec<u16>> =
            ImageBuffer::from_fn(3, 2, |x, y| Rgb([12345, (x * 1000 + y) as u16, 65535]));
        img.save(dir.path().join("a.png")).unwrap();
        let gray: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_fn(3, 2, |_, _| Luma([40000]));
        gray.save(dir.path().join("b.png")).unwrap();
        let mut src = FolderSource::open(dir.path(), Some(10.0)).unwrap().prefetch(0);
        let frames = all_frames(&mut src).unwrap();
        let Pixels::Rgb16(v) = &frames[0].pixels else {
            panic!("expected Rgb16")
        };
        assert_eq!(&v[..3], &[12345, 0, 65535]);
        assert_eq!(&v[(3 + 2) * 3..(3 + 2) * 3 + 3], &[12345, 2001, 65535]);
        let Pixels::Rgb16(g) = &frames[1].pixels else {
            panic!("expected Rgb16 from gray16")
        };
        assert!(g.iter().all(|&x| x == 40000));
    }

    #[test]
    fn rgba_and_gray_drop_alpha_keep_depth() {
        let dir = tempfile::tempdir().unwrap();
        let rgba: ImageBuffer<Rgba<u8>, Vec<u8>> = ImageBuffer::from_fn(2, 2, |_, _| Rgba([10, 20, 30, 0]));
        let p = dir.path().join("x.png");
        rgba.save(&p).unwrap();
        let (_, _, px) = decode_image(&p).unwrap();
        assert_eq!(px, Pixels::Rgb8(vec![10, 20, 30, 10, 20, 30, 10, 20, 30, 10, 20, 30]));
    }

    /// Every 8-bit grey level, from PNG and from TIFF, reads as R = G = B = that level (a grey
    /// sample's meaning in both specifications), at every position of a row and past the first row.
    #[test]
    fn eight_bit_grey_is_every_level_replicated() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (256u32, 3u32);
        let level = |x: u32, y: u32| (x as u8).wrapping_add((y * 101) as u8);
        let img: ImageBuffer<Luma<u8>, Vec<u8>> = ImageBuffer::from_fn(w, h, |x, y| Luma([level(x, y)]));
        for name in ["g.png", "g.tif"] {
            let p = dir.path().join(name);
            img.save(&p).unwrap();
            let (dw, dh, px) = decode_image(&p).unwrap();
            assert_eq!((dw, dh), (w as usize, h as usize));
            assert!(matches!(px, Pixels::Grey8(_)), "{name}: grey stays grey");
            let frame = Frame {
                t_s: 0.0,
                width: dw,
                height: dh,
                pixels: px,
            };
            for y in 0..h {
                for x in 0..w {
                    let g = level(x, y) as f32 / 255.0;
                    assert_eq!(frame.rgb(x as usize, y as usize), [g, g, g], "{name} ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn float_tiff_is_float() {
        let dir = tempfile::tempdir().unwrap();
        let img: ImageBuffer<Rgb<f32>, Vec<f32>> = ImageBuffer::from_fn(2, 1, |x, _| Rgb([0.25, 1.5, x as f32]));
        let p = dir.path().join("f.tif");
        image::DynamicImage::ImageRgb32F(img).save(&p).unwrap();
        let (_, _, px) = decode_image(&p).unwrap();
        assert_eq!(px, Pixels::RgbF32(vec![0.25, 1.5, 0.0, 0.25, 1.5, 1.0]));
    }

    #[test]
    fn timestamps_file() {
        let dir = tempfile::tempdir().unwrap();
        for i in 0..3 {
            write_rgb8(&dir.path().join(format!("{i:04}.png")), 2, 2, i);
        }
        let ts = dir.path().join(TIMESTAMPS_FILE);
        std::fs::write(&ts, "# times\n0.5\n0.75\n\n1.25\n").unwrap();
        let mut src = FolderSource::open(dir.path(), None).unwrap();
        let t: Vec<f64> = all_frames(&mut src).unwrap().iter().map(|f| f.t_s).collect();
        assert_eq!(t, vec![0.5, 0.75, 1.25]);

        std::fs::write(&ts, "0\n0.2\n0.2\n").unwrap();
        let err = FolderSource::open(dir.path(), None).err().unwrap().to_string();
        assert!(
            err.contains("timestamps.txt") && err.contains("line 3") && err.contains("not after"),
            "{err}"
        );

        std::fs::write(&ts, "0\n0.2\n2e9\n").unwrap();
        let err = FolderSource::open(dir.path(), None).err().unwrap().to_string();
        assert!(
            err.contains("timestamps.txt") && err.contains("line 3") && err.contains("beyond"),
            "{err}"
        );

        std::fs::write(&ts, "0\n0.1\n").unwrap();
        let err = FolderSource::open(dir.path(), None).err().unwrap().to_string();
        assert!(
            err.contains("timestamps.txt") && err.contains("has 2 times") && err.contains("3 images"),
            "{err}"
        );

        std::fs::write(&ts, "0\nabc\n1\n").unwrap();
        let err = FolderSource::open(dir.path(), None).err().unwrap().to_string();
        assert!(err.contains("line 2") && err.contains("'abc'"), "{err}");

        // An explicit frame rate wins over the file.
        let src = FolderSource::open(dir.path(), Some(4.0)).unwrap();
        assert_eq!(src.times(), &[0.0, 0.25, 0.5]);

        std::fs::remove_file(&ts).unwrap();
        let err = FolderSource::open(dir.path(), None).err().unwrap().to_string();
        assert!(err.contains("--fps") && err.contains("timestamps.txt"), "{err}");
    }

    #[test]
    fn saved_frames_layout_is_read() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir(dir.path().join("frames")).unwrap();
        std::fs::create_dir(dir.path().join("log")).unwrap();
        for i in 0..2 {
            write_rgb8(&dir.path().join(format!("frames/{i:06}.png")), 2, 2, i);
        }
        std::fs::write(dir.path().join(TIMESTAMPS_FILE), "0.0\n0.001\n").unwrap();
        let src = FolderSource::open(dir.path(), None).unwrap();
        assert_eq!(src.times(), &[0.0, 0.001]);
    }

    #[test]
    fn mismatched_size_names_file() {
        let dir = tempfile::tempdir().unwrap();
        write_rgb8(&dir.path().join("f1.png"), 64, 64, 0);
        write_rgb8(&dir.path().join("f2.png"), 100, 80, 0);
        let mut src = FolderSource::open(dir.path(), Some(1.0)).unwrap();
        assert!(src.next_frame().unwrap().is_some());
        let err = src.next_frame().unwrap_err().to_string();
        assert!(
            err.contains("f2.png") && err.contains("frame is 100x80 but the first frame is 64x64"),
            "{err}"
        );
        assert!(src.next_frame().unwrap().is_none());
    }

    #[test]
    fn corrupt_png_names_file() {
        let dir = tempfile::tempdir().unwrap();
        write_rgb8(&dir.path().join("f1.png"), 8, 8, 0);
        let good = std::fs::read(dir.path().join("f1.png")).unwrap();
        let mut bad = good.clone();
        let n = bad.len();
        for b in &mut bad[n / 2..n - 12] {
            *b ^= 0xa5;
        }
        std::fs::write(dir.path().join("f2.png"), &bad).unwrap();
        std::fs::write(dir.path().join("f3.png"), b"not a png at all").unwrap();
        let mut src = FolderSource::open(dir.path(), Some(1.0)).unwrap();
        assert!(src.next_frame().unwrap().is_some());
        let err = src.next_frame().unwrap_err().to_string();
        assert!(err.contains("f2.png") && err.contains("frame 1"), "{err}");
        let err = decode_image(&dir.path().join("f3.png")).unwrap_err().to_string();
        assert!(err.contains("f3.png"), "{err}");
    }

    #[test]
    fn prefetch_returns_frames_in_order_inside_pool() {
        let dir = tempfile::tempdir().unwrap();
        for i in 0..40u8 {
            write_rgb8(&dir.path().join(format!("im_{i}.png")), 16, 16, i);
        }
        let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let seeds = pool.install(|| {
            let mut src = FolderSource::open(dir.path(), Some(1.0)).unwrap().prefetch(6);
            all_frames(&mut src)
                .unwrap()
                .iter()
                .map(|f| match &f.pixels {
                    Pixels::Rgb8(v) => v[0],
                    _ => panic!(),
                })
                .collect::<Vec<u8>>()
        });
        assert_eq!(seeds, (0..40u8).collect::<Vec<_>>());
    }

    #[test]
    fn empty_or_missing_folder() {
        let dir = tempfile::tempdir().unwrap();
        let err = FolderSource::open(dir.path(), Some(1.0)).err().unwrap().to_string();
        assert!(err.contains("no image files"), "{err}");
        let err = FolderSource::open(&dir.path().join("nope"), Some(1.0))
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("nope"), "{err}");
    }
}
