//! Animated GIFs as a frame source, decoded natively with the `image` crate and streamed (one
//! frame at a time, never the whole animation in memory).

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;

use image::codecs::gif::GifDecoder;
use image::{AnimationDecoder, ImageDecoder};

use crate::error::{Error, Result, ResultExt};
use crate::frames::{Frame, FrameSource, Pixels};

/// Delay used for a frame whose GIF delay is 0, in milliseconds (what web browsers do).
pub const ZERO_DELAY_MS: f64 = 100.0;

/// Frames decoded ahead of the reader (the decoder runs in its own thread).
const CHANNEL_FRAMES: usize = 2;

/// One decoded GIF frame: RGB8 pixels and its delay in milliseconds.
type Decoded = Result<(Vec<u8>, f64)>;

/// An animated GIF read frame by frame.
///
/// Each frame is the full composited canvas (GIF disposal applied by the decoder) with alpha
/// composited over black and dropped, as [`Pixels::Rgb8`]. Frame times come from the frame delays:
/// the first frame is at t = 0 and t_{i+1} = t_i + delay_i; a delay of 0 counts as
/// [`ZERO_DELAY_MS`].
///
/// The decoder (not `Send` in the `image` crate) runs in a private thread that keeps at most a
/// couple of frames ahead.
pub struct GifSource {
    path: PathBuf,
    width: usize,
    height: usize,
    rx: Option<mpsc::Receiver<Decoded>>,
    thread: Option<JoinHandle<()>>,
    index: usize,
    t_next_s: f64,
}

impl GifSource {
    /// Opens `path` and reads its header (frame size). Errors name the file.
    pub fn open(path: &Path) -> Result<GifSource> {
        let file = File::open(path).at(path)?;
        let (size_tx, size_rx) = mpsc::sync_channel::<Result<(usize, usize)>>(1);
        let (tx, rx) = mpsc::sync_channel::<Decoded>(CHANNEL_FRAMES);
        let p = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("chromadvs-gif".into())
            .spawn(move || decode_thread(p, file, size_tx, tx))
            .at(path)?;
        let (width, height) = match size_rx.recv() {
            Ok(r) => r?,
            Err(_) => return Err(Error::format(path, "header", "GIF decoder stopped unexpectedly")),
        };
        Ok(GifSource {
            path: path.to_path_buf(),
            width,
            height,
            rx: Some(rx),
            thread: Some(thread),
            index: 0,
            t_next_s: 0.0,
        })
    }
}

fn decode_thread(
    path: PathBuf,
    file: File,
    size_tx: mpsc::SyncSender<Result<(usize, usize)>>,
    tx: mpsc::SyncSender<Decoded>,
) {
    let decoder = match GifDecoder::new(BufReader::new(file)) {
        Ok(d) => d,
        Err(e) => {
            let _ = size_tx.send(Err(Error::format(&path, "header", format!("cannot decode GIF: {e}"))));
            return;
        }
    };
    let (w, h) = decoder.dimensions();
    if size_tx.send(Ok((w as usize, h as usize))).is_err() {
        return;
    }
    for (i, frame) in decoder.into_frames().enumerate() {
        let item = match frame {
            Ok(f) => {
                let (num, den) = f.delay().numer_denom_ms();
                let mut delay_ms = if den == 0 { 0.0 } else { num as f64 / den as f64 };
                if delay_ms <= 0.0 {
                    delay_ms = ZERO_DELAY_MS;
                }
                let rgba = f.into_buffer().into_raw();
                let mut rgb = Vec::with_capacity(rgba.len() / 4 * 3);
                for px in rgba.chunks_exact(4) {
                    let a = px[3] as u32;
                    for &c in &px[..3] {
                        // c * a / 255, rounded: compositing over black.
                        rgb.push(((c as u32 * a + 127) / 255) as u8);
                    }
                }
                Ok((rgb, delay_ms))
            }
            Err(e) => Err(Error::format(
                &path,
                format!("frame {i}"),
                format!("cannot decode GIF frame: {e}"),
            )),
        };
        let stop = item.is_err();
        if tx.send(item).is_err() || stop {
            return;
        }
    }
}

impl FrameSource for GifSource {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn len_hint(&self) -> Option<usize> {
        None
    }

    fn next_frame(&mut self) -> Result<Option<Frame>> {
        let Some(rx) = &self.rx else { return Ok(None) };
        match rx.recv() {
            Ok(Ok((rgb, delay_ms))) => {
                if rgb.len() != self.width * self.height * 3 {
                    self.rx = None;
                    return Err(Error::format(
                        &self.path,
                        format!("frame {}", self.index),
                        "frame does not cover the GIF canvas",
                    ));
                }
                let frame = Frame {
                    t_s: self.t_next_s,
                    width: self.width,
                    height: self.height,
                    pixels: Pixels::Rgb8(rgb),
                };
                self.t_next_s += delay_ms / 1000.0;
                self.index += 1;
                Ok(Some(frame))
            }
            Ok(Err(e)) => {
                self.rx = None;
                Err(e)
            }
            Err(_) => {
                self.rx = None;
                if let Some(t) = self.thread.take() {
                    let _ = t.join();
                }
                Ok(None)
            }
        }
    }

    fn describe(&self) -> String {
        format!("gif {} ({}x{})", self.path.display(), self.width, self.height)
    }
}

impl Drop for GifSource {
    fn drop(&mut self) {
        // Dropping the receiver makes the decoder thread's next send fail, so it exits.
        self.rx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::codecs::gif::{GifEncoder, Repeat};
    use image::{Delay, Frame as ImgFrame, Rgba, RgbaImage};

    fn write_gif(path: &Path, delays_ms: &[u32]) {
        let f = File::create(path).unwrap();
        let mut enc = GifEncoder::new(f);
        enc.set_repeat(Repeat::Infinite).unwrap();
        for (i, &d) in delays_ms.iter().enumerate() {
            let img = RgbaImage::from_fn(6, 4, |x, _| {
                if x as usize == i % 6 {
                    Rgba([255, 0, 0, 255])
                } else {
                    Rgba([0, 0, 255, 255])
                }
            });
            enc.encode_frame(ImgFrame::from_parts(img, 0, 0, Delay::from_numer_denom_ms(d, 1)))
                .unwrap();
        }
    }

    #[test]
    fn times_from_delays() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.gif");
        write_gif(&p, &[100, 40, 250, 20]);
        let mut src = GifSource::open(&p).unwrap();
        assert_eq!(src.size(), (6, 4));
        let mut times = Vec::new();
        let mut frames = Vec::new();
        while let Some(f) = src.next_frame().unwrap() {
            times.push(f.t_s);
            frames.push(f);
        }
        let expect = [0.0, 0.1, 0.14, 0.39];
        assert_eq!(times.len(), 4);
        for (t, e) in times.iter().zip(expect) {
            assert!((t - e).abs() < 1e-9, "{times:?}");
        }
        // Frame 2 has a red column at x = 2, blue elsewhere.
        assert_eq!(frames[2].rgb(2, 1), [1.0, 0.0, 0.0]);
        assert_eq!(frames[2].rgb(3, 1), [0.0, 0.0, 1.0]);
        assert!(matches!(frames[0].pixels, Pixels::Rgb8(_)));
        assert!(src.next_frame().unwrap().is_none());
    }

    #[test]
    fn zero_delay_counts_as_default() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("z.gif");
        write_gif(&p, &[0, 0, 0]);
        let mut src = GifSource::open(&p).unwrap();
        let mut times = Vec::new();
        while let Some(f) = src.next_frame().unwrap() {
            times.push(f.t_s);
        }
        assert_eq!(times, vec![0.0, 0.1, 0.2]);
    }

    #[test]
    fn early_drop_and_bad_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.gif");
        write_gif(&p, &[10; 20]);
        let mut src = GifSource::open(&p).unwrap();
        src.next_frame().unwrap();
        drop(src);
        let bad = dir.path().join("bad.gif");
        std::fs::write(&bad, b"GIF89a garbage").unwrap();
        let err = GifSource::open(&bad).err().unwrap().to_string();
        assert!(err.contains("bad.gif"), "{err}");
    }
}
