//! Writers for sequences of RGB frames: a folder laid out like the simulator's `--save-frames` truth,
//! an animated GIF, or a video through the system `ffmpeg` program.
//!
//! [`open_writer`] picks the writer from the output path:
//!
//! * a path ending in `.gif`: an animated GIF (each frame quantised to 256 colours with NeuQuant);
//! * `.mp4`, `.mkv`, `.mov` or `.avi`: raw RGB is piped to `ffmpeg`, which encodes H.264 (`libx264`,
//!   `yuv420p`, CRF 18) or, where the build lacks it, MPEG-4 part 2;
//! * anything else (no extension, or an existing folder): a folder `DIR/frames/NNNNNN.png` (8-bit
//!   sRGB), `DIR/log/NNNNNN.npy` (float32 H×W, written when the frame carries a log mosaic, e.g. the
//!   reconstructed brightness L before demosaicing) and `DIR/timestamps.txt` (one time in seconds per
//!   line), the layout [`crate::simulate::run::TruthWriter`] writes, so `eval` can match frames by time.
//!
//! Every output is written under a temporary name and renamed when complete (a folder as a whole, see
//! [`crate::io::output_dir`]), so an interrupted run never leaves a truncated PNG, GIF or video, or a
//! half-filled folder, under its final name.

use crate::error::{Error, Result, ResultExt};
use crate::io::atomic::AtomicFile;
use crate::io::npy::write_npy_f32;
use crate::io::output::{write_new, Outputs, StagedFile};
use crate::io::output_dir::{Layout, OutputDir};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::thread::JoinHandle;

/// The message given when `ffmpeg` cannot be started for video output.
pub const FFMPEG_MISSING_OUT: &str = "ffmpeg not found: chromadvs writes video through the ffmpeg program; install it \
(e.g. `apt-get install ffmpeg`, `brew install ffmpeg`) or write a folder of PNG frames or a .gif instead";

/// Largest playback rate a GIF can express: its delays are whole centiseconds and browsers treat
/// delays under 2 cs as 10 cs, so 50 frames/s is the fastest reliable rate.
pub const GIF_MAX_FPS: f64 = 50.0;

/// One frame to write.
#[derive(Clone, Copy, Debug)]
pub struct OutFrame<'a> {
    /// Time of the frame, seconds.
    pub t_s: f64,
    /// Interleaved 8-bit sRGB pixels, row-major from the top-left, `width * height * 3` values.
    pub rgb: &'a [u8],
    /// Optional float32 H×W array stored next to the frame (folder output only), e.g. the mosaic log
    /// brightness L before demosaicing.
    pub log: Option<&'a [f32]>,
}

/// A sink for a sequence of equally sized RGB frames.
pub trait FrameWriter {
    /// Appends one frame. Frame times must increase.
    fn write(&mut self, frame: &OutFrame) -> Result<()>;

    /// Frames given to [`FrameWriter::write`] so far (a GIF with `gif_stride` k stores only every
    /// k-th of them).
    fn frames(&self) -> u64;

    /// Completes the output (renames temporary files into place, waits for the encoder).
    fn finish(self: Box<Self>) -> Result<()>;

    /// For a folder output, the folder being written (under its temporary name), where a caller may add
    /// files of the same layout (e.g. `counts/`).
    fn folder(&self) -> Option<&Path> {
        None
    }

    /// Bytes written so far, where the output is one seekable file (a GIF); flushes its buffer.
    fn bytes_written(&mut self) -> Option<u64> {
        None
    }
}

/// Frames kept in memory: a [`FrameWriter`] whose clones share one store, so the caller keeps a
/// clone and reads the frames after the writer is finished.
#[derive(Clone, Debug, Default)]
pub struct MemoryFrames {
    store: std::sync::Arc<std::sync::Mutex<StoredFrames>>,
}

/// What [`MemoryFrames`] holds.
#[derive(Clone, Debug, Default)]
pub struct StoredFrames {
    /// Frame times, s.
    pub t_s: Vec<f64>,
    /// The frames' interleaved 8-bit sRGB pixels, one after the other.
    pub rgb: Vec<u8>,
    /// The frames' log mosaics (float32 H×W each), one after the other, where every frame had one.
    pub log: Vec<f32>,
}

impl MemoryFrames {
    /// An empty store.
    pub fn new() -> MemoryFrames {
        MemoryFrames::default()
    }

    /// Takes the frames written so far.
    pub fn take(&self) -> StoredFrames {
        std::mem::take(&mut *self.store.lock().unwrap_or_else(|e| e.into_inner()))
    }
}

impl FrameWriter for MemoryFrames {
    fn write(&mut self, frame: &OutFrame) -> Result<()> {
        let mut s = self.store.lock().unwrap_or_else(|e| e.into_inner());
        s.t_s.push(frame.t_s);
        s.rgb.extend_from_slice(frame.rgb);
        if let Some(l) = frame.log {
            s.log.extend_from_slice(l);
        }
        Ok(())
    }

    fn frames(&self) -> u64 {
        self.store.lock().map(|s| s.t_s.len() as u64).unwrap_or(0)
    }

    fn finish(self: Box<Self>) -> Result<()> {
        Ok(())
    }
}

/// Which kind of output a path names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputKind {
    /// A folder of PNG frames, `.npy` arrays and `timestamps.txt`.
    Folder,
    /// An animated GIF.
    Gif,
    /// A video file written by ffmpeg.
    Video,
}

/// Video container extensions handed to ffmpeg, with ffmpeg's muxer name.
const VIDEO_EXTENSIONS: &[(&str, &str)] = &[("mp4", "mp4"), ("mkv", "matroska"), ("mov", "mov"), ("avi", "avi")];

/// The kind of output `path` names: `.gif`, a video extension, or a folder (no extension, or an
/// existing directory). Other extensions are an error, so `-o out.png` does not silently make a
/// folder called `out.png`.
pub fn output_kind(path: &Path) -> Result<OutputKind> {
    if path.is_dir() {
        return Ok(OutputKind::Folder);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        None => Ok(OutputKind::Folder),
        Some("gif") => Ok(OutputKind::Gif),
        Some(e) if VIDEO_EXTENSIONS.iter().any(|(v, _)| *v == e) => Ok(OutputKind::Video),
        Some(e) => Err(Error::param(
            "output",
            format!(
                "{}: '.{e}' is not an output kind; give a folder (no extension), a .gif, or a video \
                 (.mp4, .mkv, .mov, .avi)",
                path.display()
            ),
        )),
    }
}

/// Settings shared by the writers.
#[derive(Clone, Debug)]
pub struct WriterOptions {
    /// Frame width, pixels.
    pub width: usize,
    /// Frame height, pixels.
    pub height: usize,
    /// Playback rate of GIF and video output, frames per second (the folder keeps true times).
    pub playback_fps: f64,
    /// Integer magnification for GIF and video output (nearest neighbour), 1 = none: small sensors
    /// (32 × 32) are hard to see otherwise.
    pub scale: usize,
    /// Whether an existing output may be replaced, and whether it commits with the run's other outputs.
    pub outputs: Outputs,
    /// GIF only: write every `gif_stride`-th frame (1 = all), so a long or finely binned clip
    /// stays a sensible size.
    pub gif_stride: usize,
}

/// Opens the writer for `path` (see the module docs for the choice).
pub fn open_writer(path: &Path, opts: &WriterOptions) -> Result<Box<dyn FrameWriter>> {
    if opts.width == 0 || opts.height == 0 {
        return Err(Error::param(
            "frame size",
            format!("{}x{} has a zero side", opts.width, opts.height),
        ));
    }
    if !(opts.playback_fps > 0.0 && opts.playback_fps.is_finite()) {
        return Err(Error::param(
            "--playback-fps",
            format!("{} (must be > 0)", opts.playback_fps),
        ));
    }
    if opts.scale == 0 || opts.scale > 64 {
        return Err(Error::param("--scale", format!("{} (must be 1 to 64)", opts.scale)));
    }
    Ok(match output_kind(path)? {
        OutputKind::Folder => Box::new(FolderWriter::create(path, opts)?),
        OutputKind::Gif => Box::new(GifWriter::create(path, opts)?),
        OutputKind::Video => Box::new(VideoWriter::create(path, opts)?),
    })
}

fn check_frame(frame: &OutFrame, opts: &WriterOptions, path: &Path, index: u64) -> Result<()> {
    let n = opts.width * opts.height;
    if frame.rgb.len() != n * 3 {
        return Err(Error::param(
            "frame",
            format!(
                "{}: frame {index} has {} RGB values, the {}x{} output needs {}",
                path.display(),
                frame.rgb.len(),
                opts.width,
                opts.height,
                n * 3
            ),
        ));
    }
    if let Some(l) = frame.log {
        if l.len() != n {
            return Err(Error::param(
                "frame",
                format!(
                    "{}: frame {index} log array has {} values, expected {n}",
                    path.display(),
                    l.len()
                ),
            ));
        }
    }
    if !frame.t_s.is_finite() {
        return Err(Error::param(
            "frame time",
            format!("{}: frame {index} time is not finite", path.display()),
        ));
    }
    Ok(())
}

/// Nearest-neighbour magnification of an RGB image by `s`.
fn magnify(rgb: &[u8], w: usize, h: usize, s: usize) -> Vec<u8> {
    if s == 1 {
        return rgb.to_vec();
    }
    let mut out = Vec::with_capacity(rgb.len() * s * s);
    for y in 0..h {
        let row = &rgb[y * w * 3..(y + 1) * w * 3];
        let start = out.len();
        for px in row.chunks_exact(3) {
            for _ in 0..s {
                out.extend_from_slice(px);
            }
        }
        let len = out.len() - start;
        for _ in 1..s {
            out.extend_from_within(start..start + len);
        }
    }
    out
}

/// The folder layout of the simulator's ground truth.
pub struct FolderWriter {
    out: OutputDir,
    dir: PathBuf,
    opts: WriterOptions,
    times: String,
    index: u64,
    last_t: f64,
    wrote_log: bool,
}

impl FolderWriter {
    /// Starts the folder `dir` (built under a temporary name, see [`OutputDir`]) with its `frames`
    /// subfolder; `log` is made on the first frame with a log array.
    pub fn create(dir: &Path, opts: &WriterOptions) -> Result<FolderWriter> {
        let out = OutputDir::create(dir, &opts.outputs, &Layout::FRAMES)?;
        let work = out.path().to_path_buf();
        let frames = work.join("frames");
        std::fs::create_dir(&frames).at(&frames)?;
        Ok(FolderWriter {
            out,
            dir: work,
            opts: opts.clone(),
            times: String::new(),
            index: 0,
            last_t: f64::NEG_INFINITY,
            wrote_log: false,
        })
    }
}

impl FrameWriter for FolderWriter {
    fn write(&mut self, frame: &OutFrame) -> Result<()> {
        check_frame(frame, &self.opts, &self.dir, self.index)?;
        if frame.t_s <= self.last_t {
            return Err(Error::param(
                "frame time",
                format!(
                    "{}: frame {} at {} s does not come after the previous frame",
                    self.out.final_path().display(),
                    self.index,
                    frame.t_s
                ),
            ));
        }
        let name = format!("{:06}", self.index);
        let png_path = self.dir.join("frames").join(format!("{name}.png"));
        let mut png = Vec::new();
        {
            use image::ImageEncoder;
            image::codecs::png::PngEncoder::new_with_quality(
                &mut png,
                image::codecs::png::CompressionType::Fast,
                image::codecs::png::FilterType::Adaptive,
            )
            .write_image(
                frame.rgb,
                self.opts.width as u32,
                self.opts.height as u32,
                image::ExtendedColorType::Rgb8,
            )
            .map_err(|e| Error::format(&png_path, "png", e.to_string()))?;
        }
        write_new(&png_path, &png)?;
        if let Some(l) = frame.log {
            let d = self.dir.join("log");
            if !self.wrote_log {
                std::fs::create_dir(&d).at(&d)?;
                self.wrote_log = true;
            }
            write_npy_f32(&d.join(format!("{name}.npy")), &[self.opts.height, self.opts.width], l)?;
        }
        self.times.push_str(&format!("{:.9}\n", frame.t_s));
        self.last_t = frame.t_s;
        self.index += 1;
        Ok(())
    }

    fn frames(&self) -> u64 {
        self.index
    }

    fn finish(self: Box<Self>) -> Result<()> {
        write_new(&self.dir.join("timestamps.txt"), self.times.as_bytes())?;
        self.out.commit()
    }

    fn folder(&self) -> Option<&Path> {
        Some(&self.dir)
    }
}

/// An animated GIF, looping forever.
pub struct GifWriter {
    path: PathBuf,
    opts: WriterOptions,
    encoder: gif::Encoder<AtomicFile>,
    delay_cs: u16,
    index: u64,
    seen: u64,
    /// Frames still to pass over before the next stored one.
    skip: usize,
}

impl GifWriter {
    /// Creates `path` (through a temporary file).
    pub fn create(path: &Path, opts: &WriterOptions) -> Result<GifWriter> {
        let (w, h) = (opts.width * opts.scale, opts.height * opts.scale);
        if w > u16::MAX as usize || h > u16::MAX as usize {
            return Err(Error::param(
                "output",
                format!("{}: {w}x{h} is too large for a GIF", path.display()),
            ));
        }
        let file = AtomicFile::create(path, &opts.outputs)?;
        let gif_err = |e: gif::EncodingError| Error::format(path, "gif", e.to_string());
        let mut encoder = gif::Encoder::new(file, w as u16, h as u16, &[]).map_err(gif_err)?;
        encoder.set_repeat(gif::Repeat::Infinite).map_err(gif_err)?;
        let fps = opts.playback_fps.min(GIF_MAX_FPS);
        let delay_cs = (100.0 / fps).round().clamp(2.0, u16::MAX as f64) as u16;
        Ok(GifWriter {
            path: path.to_path_buf(),
            opts: opts.clone(),
            encoder,
            delay_cs,
            index: 0,
            seen: 0,
            skip: 0,
        })
    }
}

impl FrameWriter for GifWriter {
    fn write(&mut self, frame: &OutFrame) -> Result<()> {
        check_frame(frame, &self.opts, &self.path, self.seen)?;
        self.seen += 1;
        // Every gif_stride-th frame is stored, starting with the first.
        if self.skip > 0 {
            self.skip -= 1;
            return Ok(());
        }
        self.skip = self.opts.gif_stride.max(1) - 1;
        let s = self.opts.scale;
        let big = magnify(frame.rgb, self.opts.width, self.opts.height, s);
        // Speed 10 is the gif crate's recommended balance of NeuQuant quality and time.
        let mut f = gif::Frame::from_rgb_speed((self.opts.width * s) as u16, (self.opts.height * s) as u16, &big, 10);
        f.delay = self.delay_cs;
        self.encoder
            .write_frame(&f)
            .map_err(|e| Error::format(&self.path, format!("frame {}", self.index), e.to_string()))?;
        self.index += 1;
        Ok(())
    }

    fn frames(&self) -> u64 {
        self.seen
    }

    fn bytes_written(&mut self) -> Option<u64> {
        use std::io::Seek;
        self.encoder.get_mut().stream_position().ok()
    }

    fn finish(self: Box<Self>) -> Result<()> {
        let this = *self;
        let path = this.path.clone();
        let file = this.encoder.into_inner().at(&path)?;
        file.commit()
    }
}

/// A video encoded by an `ffmpeg` child process fed raw RGB on its standard input.
pub struct VideoWriter {
    path: PathBuf,
    partial: Option<StagedFile>,
    opts: WriterOptions,
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    stderr: Option<JoinHandle<String>>,
    index: u64,
    buf: Vec<u8>,
}

/// True when `ffmpeg -encoders` lists `name`.
fn has_encoder(ffmpeg: &str, name: &str) -> Result<bool> {
    let out = Command::new(ffmpeg)
        .args(["-hide_banner", "-encoders"])
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .output()
        .map_err(|e| missing(e, ffmpeg))?;
    let text = String::from_utf8_lossy(&out.stdout);
    Ok(text.lines().any(|l| l.split_whitespace().nth(1) == Some(name)))
}

fn missing(e: std::io::Error, program: &str) -> Error {
    if e.kind() == std::io::ErrorKind::NotFound {
        Error::External(FFMPEG_MISSING_OUT.to_string())
    } else {
        Error::External(format!("cannot run {program}: {e}"))
    }
}

impl VideoWriter {
    /// Starts `ffmpeg` writing `path` (through a temporary name).
    pub fn create(path: &Path, opts: &WriterOptions) -> Result<VideoWriter> {
        Self::create_with(path, opts, "ffmpeg")
    }

    fn create_with(path: &Path, opts: &WriterOptions, ffmpeg: &str) -> Result<VideoWriter> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        let muxer = VIDEO_EXTENSIONS
            .iter()
            .find(|(e, _)| *e == ext)
            .map(|(_, m)| *m)
            .ok_or_else(|| Error::param("output", format!("{}: not a video extension", path.display())))?;
        let (w, h) = (opts.width * opts.scale, opts.height * opts.scale);
        let codec: &[&str] = if has_encoder(ffmpeg, "libx264")? {
            &["-c:v", "libx264", "-preset", "medium", "-crf", "18"]
        } else {
            &["-c:v", "mpeg4", "-q:v", "2"]
        };
        let partial = StagedFile::create(path, &opts.outputs)?;
        let mut cmd = Command::new(ffmpeg);
        cmd.args([
            "-hide_banner",
            "-loglevel",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
        ])
        .arg("-s")
        .arg(format!("{w}x{h}"))
        .arg("-r")
        .arg(format!("{}", opts.playback_fps))
        .args(["-i", "-"])
        // 4:2:0 chroma needs even sides: pad by one black pixel where a side is odd.
        .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"])
        .args(codec)
        .args(["-pix_fmt", "yuv420p", "-f", muxer])
        .arg(partial.temp_path())
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
        let mut child = cmd.spawn().map_err(|e| missing(e, ffmpeg))?;
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(|mut s| {
            std::thread::spawn(move || {
                let mut text = String::new();
                let _ = s.read_to_string(&mut text);
                text
            })
        });
        Ok(VideoWriter {
            path: path.to_path_buf(),
            partial: Some(partial),
            opts: opts.clone(),
            child: Some(child),
            stdin,
            stderr,
            index: 0,
            buf: Vec::new(),
        })
    }

    /// Waits for ffmpeg and turns a failure into an error carrying its message.
    fn wait(&mut self) -> Result<()> {
        drop(self.stdin.take());
        let status = match self.child.take() {
            Some(mut c) => c.wait().at(&self.path)?,
            None => return Ok(()),
        };
        let msg = self.stderr.take().and_then(|h| h.join().ok()).unwrap_or_default();
        if !status.success() {
            self.partial = None;
            let first = msg.lines().find(|l| !l.trim().is_empty()).unwrap_or("no message");
            return Err(Error::External(format!(
                "{}: ffmpeg failed ({status}): {first}",
                self.path.display()
            )));
        }
        Ok(())
    }
}

impl FrameWriter for VideoWriter {
    fn write(&mut self, frame: &OutFrame) -> Result<()> {
        check_frame(frame, &self.opts, &self.path, self.index)?;
        self.buf = magnify(frame.rgb, self.opts.width, self.opts.height, self.opts.scale);
        let res = match self.stdin.as_mut() {
            Some(s) => s.write_all(&self.buf),
            None => Err(std::io::Error::from(std::io::ErrorKind::BrokenPipe)),
        };
        if let Err(e) = res {
            // A broken pipe means ffmpeg stopped: its own message says why.
            self.wait()?;
            return Err(Error::io(&self.path, e));
        }
        self.index += 1;
        Ok(())
    }

    fn frames(&self) -> u64 {
        self.index
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        self.wait()?;
        match self.partial.take() {
            Some(p) => p.commit(),
            None => Ok(()),
        }
    }
}

impl Drop for VideoWriter {
    fn drop(&mut self) {
        if self.child.is_some() {
            drop(self.stdin.take());
            if let Some(mut c) = self.child.take() {
                let _ = c.kill();
                let _ = c.wait();
            }
        }
        // Dropping `partial` uncommitted removes the temporary file.
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(w: usize, h: usize) -> WriterOptions {
        WriterOptions {
            width: w,
            height: h,
            playback_fps: 25.0,
            scale: 1,
            outputs: Outputs::default(),
            gif_stride: 1,
        }
    }

    /// The names in `dir`: only the outputs, no temporary file left.
    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn frame_rgb(w: usize, h: usize, k: u8) -> Vec<u8> {
        (0..w * h * 3)
            .map(|i| (i as u8).wrapping_mul(7).wrapping_add(k))
            .collect()
    }

    #[test]
    fn kinds_follow_the_extension() {
        assert_eq!(output_kind(Path::new("out")).unwrap(), OutputKind::Folder);
        assert_eq!(output_kind(Path::new("a/b.GIF")).unwrap(), OutputKind::Gif);
        assert_eq!(output_kind(Path::new("v.mp4")).unwrap(), OutputKind::Video);
        let e = output_kind(Path::new("x.png")).unwrap_err().to_string();
        assert!(e.contains(".png") && e.contains("folder"), "{e}");
    }

    #[test]
    fn folder_round_trips_png_npy_and_times() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("rec");
        let o = opts(5, 3);
        let mut w = open_writer(&out, &o).unwrap();
        let log: Vec<f32> = (0..15).map(|i| i as f32 * 0.5 - 2.0).collect();
        for k in 0..3u8 {
            let rgb = frame_rgb(5, 3, k);
            w.write(&OutFrame {
                t_s: 0.002 * k as f64,
                rgb: &rgb,
                log: Some(&log),
            })
            .unwrap();
        }
        w.finish().unwrap();
        let img = image::open(out.join("frames/000002.png")).unwrap().to_rgb8();
        assert_eq!(img.as_raw(), &frame_rgb(5, 3, 2));
        let (shape, v) = crate::io::npy::read_npy_f32(&out.join("log/000001.npy")).unwrap();
        assert_eq!((shape, v), (vec![3, 5], log));
        let t = std::fs::read_to_string(out.join("timestamps.txt")).unwrap();
        assert_eq!(
            t.lines().collect::<Vec<_>>(),
            ["0.000000000", "0.002000000", "0.004000000"]
        );
    }

    #[test]
    fn folder_is_built_aside_and_replaces_an_earlier_run_only_with_overwrite() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("rec");
        std::fs::create_dir_all(out.join("frames")).unwrap();
        std::fs::write(out.join("frames/000009.png"), b"old").unwrap();
        let e = open_writer(&out, &opts(2, 2)).err().unwrap().to_string();
        assert!(e.contains("--overwrite"), "{e}");
        let mut o = opts(2, 2);
        o.outputs = Outputs::new(true);
        let mut w = open_writer(&out, &o).unwrap();
        w.write(&OutFrame {
            t_s: 0.0,
            rgb: &[0; 12],
            log: None,
        })
        .unwrap();
        assert_eq!(
            std::fs::read(out.join("frames/000009.png")).unwrap(),
            b"old",
            "untouched until finished"
        );
        w.finish().unwrap();
        assert!(
            !out.join("frames/000009.png").exists(),
            "the earlier run's frames are gone"
        );
        assert!(out.join("frames/000000.png").exists());
        assert_eq!(names(dir.path()), ["rec"]);
        // A file the writer does not make: the folder is never replaced.
        std::fs::write(out.join("frames/notes.txt"), b"keep").unwrap();
        let e = open_writer(&out, &o).err().unwrap().to_string();
        assert!(e.contains("notes.txt"), "{e}");
        assert!(out.join("frames/notes.txt").exists());
    }

    #[test]
    fn wrong_sizes_and_times_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = open_writer(&dir.path().join("r"), &opts(2, 2)).unwrap();
        let e = w
            .write(&OutFrame {
                t_s: 0.0,
                rgb: &[0; 5],
                log: None,
            })
            .unwrap_err();
        assert!(e.to_string().contains("12"), "{e}");
        let rgb = [0u8; 12];
        w.write(&OutFrame {
            t_s: 1.0,
            rgb: &rgb,
            log: None,
        })
        .unwrap();
        assert!(w
            .write(&OutFrame {
                t_s: 1.0,
                rgb: &rgb,
                log: None
            })
            .is_err());
    }

    #[test]
    fn gif_has_every_frame_at_the_playback_delay() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.gif");
        let mut o = opts(4, 3);
        o.scale = 2;
        o.playback_fps = 10.0;
        let mut w = open_writer(&path, &o).unwrap();
        // Two flat frames whose colours NeuQuant must reproduce (a single colour is exact).
        for (k, c) in [[255u8, 0, 0], [0, 0, 255]].iter().enumerate() {
            let rgb: Vec<u8> = c.iter().copied().cycle().take(36).collect();
            w.write(&OutFrame {
                t_s: k as f64,
                rgb: &rgb,
                log: None,
            })
            .unwrap();
        }
        w.finish().unwrap();
        assert_eq!(names(dir.path()), ["a.gif"]);
        let mut opts_d = gif::DecodeOptions::new();
        opts_d.set_color_output(gif::ColorOutput::RGBA);
        let mut dec = opts_d.read_info(std::fs::File::open(&path).unwrap()).unwrap();
        assert_eq!((dec.width(), dec.height()), (8, 6));
        let mut n = 0;
        while let Some(f) = dec.read_next_frame().unwrap() {
            assert_eq!(f.delay, 10);
            let px = &f.buffer[..4];
            let want = if n == 0 { [255, 0, 0, 255] } else { [0, 0, 255, 255] };
            for (a, b) in px.iter().zip(want) {
                assert!((*a as i32 - b).abs() <= 8, "{px:?}");
            }
            n += 1;
        }
        assert_eq!(n, 2);
    }

    #[test]
    fn missing_ffmpeg_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let e = VideoWriter::create_with(&dir.path().join("v.mp4"), &opts(4, 4), "/nonexistent/ffmpeg")
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains("ffmpeg not found"), "{e}");
    }

    #[test]
    fn video_through_ffmpeg_when_present() {
        if Command::new("ffmpeg")
            .arg("-version")
            .stdout(Stdio::null())
            .status()
            .is_err()
        {
            crate::test_skips::skip("note: ffmpeg not on PATH; skipping");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("v.mp4");
        // Odd sides exercise the padding filter.
        let o = opts(7, 5);
        let mut w = open_writer(&path, &o).unwrap();
        for k in 0..4u8 {
            let rgb = frame_rgb(7, 5, k * 40);
            w.write(&OutFrame {
                t_s: k as f64,
                rgb: &rgb,
                log: None,
            })
            .unwrap();
        }
        assert_eq!(w.frames(), 4);
        w.finish().unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() > 0);
        assert_eq!(names(dir.path()), ["v.mp4"]);
    }
}
