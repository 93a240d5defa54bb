//! The simulation loop: frames from a source through the simulator into a sink, streaming, with
//! progress reports and an optional ground-truth recorder (`--save-frames`).

use super::{ApsFrame, EventCounts, Simulator};
use crate::error::{Error, Result, ResultExt};
use crate::event::EventBatch;
use crate::formats::EventSink;
use crate::frames::{Frame, FrameSource, Pixels};
use crate::io::labels::LabelWriter;
use crate::io::npy::write_npy_f32;
use crate::io::output::{write_new, Outputs};
use crate::io::output_dir::{Layout, OutputDir};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What a finished run did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RunSummary {
    /// Frames read.
    pub frames: u64,
    /// Events written, per channel and polarity.
    pub counts: EventCounts,
    /// APS frames written.
    pub aps_frames: u64,
    /// Time of the first frame, s.
    pub t_first_s: f64,
    /// Time of the last frame, s.
    pub t_last_s: f64,
    /// Pixels processed (sensor pixels × frames).
    pub pixels: u64,
    /// Wall time, s.
    pub wall_s: f64,
}

impl RunSummary {
    /// Mean event rate over the simulated time, events per second.
    pub fn event_rate(&self) -> f64 {
        let d = self.t_last_s - self.t_first_s;
        if d > 0.0 {
            self.counts.total() as f64 / d
        } else {
            0.0
        }
    }

    /// Throughput, megapixels per second of wall time.
    pub fn mpixels_per_s(&self) -> f64 {
        self.pixels as f64 / 1e6 / self.wall_s.max(1e-9)
    }
}

/// Writes the ground truth the sensor saw: `DIR/frames/NNNNNN.png` (the input frame after resizing),
/// `DIR/log/NNNNNN.npy` (float32 H×W brightness L after CFA and QE) and `DIR/timestamps.txt`, built under
/// a temporary name and renamed into place when the run succeeds ([`OutputDir`]).
pub struct TruthWriter {
    out: OutputDir,
    dir: PathBuf,
    times: String,
    index: usize,
}

impl TruthWriter {
    /// Starts the folder `dir` with its `frames` and `log` subfolders.
    pub fn create(dir: &Path, outputs: &Outputs) -> Result<TruthWriter> {
        let out = OutputDir::create(dir, outputs, &Layout::TRUTH)?;
        let work = out.path().to_path_buf();
        for sub in ["frames", "log"] {
            let d = work.join(sub);
            std::fs::create_dir(&d).at(&d)?;
        }
        Ok(TruthWriter {
            out,
            dir: work,
            times: String::new(),
            index: 0,
        })
    }

    /// Records one frame and its brightness.
    pub fn write(&mut self, frame: &Frame, brightness: &[f32]) -> Result<()> {
        let name = format!("{:06}", self.index);
        let png = self.dir.join("frames").join(format!("{name}.png"));
        write_png(&png, frame)?;
        let npy = self.dir.join("log").join(format!("{name}.npy"));
        write_npy_f32(&npy, &[frame.height, frame.width], brightness)?;
        self.times.push_str(&format!("{:.9}\n", frame.t_s));
        self.index += 1;
        Ok(())
    }

    /// Writes `timestamps.txt` and renames the folder into place (or stages it with the run's outputs).
    pub fn finish(self) -> Result<()> {
        write_new(&self.dir.join("timestamps.txt"), self.times.as_bytes())?;
        self.out.commit()
    }
}

/// Writes a frame as PNG: 8-bit frames as 8-bit, 16-bit and float frames as 16-bit (floats clamped
/// to 0..1), spectral frames as their display sRGB in 16 bits.
pub fn write_png(path: &Path, frame: &Frame) -> Result<()> {
    let (w, h) = (frame.width as u32, frame.height as u32);
    let mut bytes = Vec::new();
    let enc = image::codecs::png::PngEncoder::new(&mut bytes);
    use image::ImageEncoder;
    let res = match &frame.pixels {
        Pixels::Rgb8(v) => enc.write_image(v, w, h, image::ExtendedColorType::Rgb8),
        Pixels::Grey8(v) => enc.write_image(&crate::frames::grey_to_rgb(v), w, h, image::ExtendedColorType::Rgb8),
        Pixels::Rgb16(v) => {
            let b: Vec<u8> = v.iter().flat_map(|x| x.to_ne_bytes()).collect();
            enc.write_image(&b, w, h, image::ExtendedColorType::Rgb16)
        }
        Pixels::RgbF32(_) | Pixels::Spectral(_) => {
            let display;
            let v = match &frame.pixels {
                Pixels::Spectral(p) => {
                    display = p.display_srgb();
                    &display
                }
                Pixels::RgbF32(v) => v,
                _ => unreachable!("matched above"),
            };
            let b: Vec<u8> = v.iter().flat_map(|&x| crate::frames::to_u16(x).to_ne_bytes()).collect();
            enc.write_image(&b, w, h, image::ExtendedColorType::Rgb16)
        }
    };
    res.map_err(|e| Error::format(path, "png", e.to_string()))?;
    crate::io::atomic::write_atomic(path, &bytes, &Outputs::default())
}

/// A progress report after each frame.
#[derive(Clone, Copy, Debug)]
pub struct Progress {
    /// Frames done.
    pub frames: u64,
    /// Frames expected, if known.
    pub total: Option<u64>,
    /// Events so far.
    pub events: u64,
}

/// Runs `source` through `sim` into `sink`; `truth` records ground truth; `labels` gets what made
/// each event, in the order of the events; `progress` is called after each frame. The sink is
/// finished (file renamed into place) only when everything succeeded.
pub fn run(
    source: &mut dyn FrameSource,
    sim: &mut Simulator,
    mut sink: Box<dyn EventSink>,
    mut truth: Option<TruthWriter>,
    mut labels: Option<LabelWriter>,
    progress: &mut dyn FnMut(Progress),
) -> Result<RunSummary> {
    if labels.is_some() {
        sim.record_labels();
    }
    let mut label_buf = Vec::new();
    let mut write_labels = |sim: &mut Simulator, n: usize| -> Result<()> {
        if let Some(w) = labels.as_mut() {
            label_buf.clear();
            sim.take_labels(&mut label_buf);
            if label_buf.len() != n {
                return Err(Error::External(format!(
                    "internal: {} labels for {n} events",
                    label_buf.len()
                )));
            }
            w.write(&label_buf)?;
        }
        Ok(())
    };
    let start = Instant::now();
    let total = source.len_hint().map(|n| n as u64);
    let mut batch = EventBatch::default();
    let mut aps: Vec<ApsFrame> = Vec::new();
    let mut aps_frames = 0;
    let (mut t_first, mut t_last) = (None, 0.0);
    let npix = (sim.sensor().width * sim.sensor().height) as u64;
    if sim.config().aps.is_some() && !sink.supports_frames() {
        return Err(Error::param(
            "--aps-fps",
            "the output format cannot hold APS frames; use --aps-dir DIR to write them as PNG",
        ));
    }
    while let Some(frame) = source.next_frame()? {
        crate::io::interrupt::check()?;
        batch.clear();
        aps.clear();
        sim.process_frame(&frame, &mut batch, &mut aps)?;
        sink.write_batch(&batch)?;
        write_labels(sim, batch.len())?;
        for f in &aps {
            sink.write_aps_frame(f)?;
        }
        aps_frames += aps.len() as u64;
        if let Some(t) = truth.as_mut() {
            let l = sim.true_brightness(&frame);
            t.write(&frame, &l)?;
        }
        t_first.get_or_insert(frame.t_s);
        t_last = frame.t_s;
        progress(Progress {
            frames: sim.frames(),
            total,
            events: sim.counts().total(),
        });
    }
    if sim.frames() == 0 {
        return Err(Error::param("input", format!("{} has no frames", source.describe())));
    }
    if sim.frames() == 1 {
        return Err(Error::param(
            "input",
            format!(
                "{} gave a single frame, and events need at least two (check --duration and --fps)",
                source.describe()
            ),
        ));
    }
    batch.clear();
    sim.finish(&mut batch);
    sink.write_batch(&batch)?;
    write_labels(sim, batch.len())?;
    sink.finish()?;
    if let Some(w) = labels {
        w.finish()?;
    }
    if let Some(t) = truth {
        t.finish()?;
    }
    let frames = sim.frames();
    Ok(RunSummary {
        frames,
        counts: sim.counts().clone(),
        aps_frames,
        t_first_s: t_first.unwrap_or(0.0),
        t_last_s: t_last,
        pixels: npix * frames,
        wall_s: start.elapsed().as_secs_f64(),
    })
}

/// An APS sink that writes each frame as a 16-bit grey PNG `DIR/NNNNNN.png` (values shifted to the
/// top of 16 bits) plus `DIR/timestamps.txt` (exposure start and end, µs), wrapping another sink.
pub struct ApsDirSink {
    inner: Box<dyn EventSink>,
    out: OutputDir,
    dir: PathBuf,
    times: Vec<u8>,
}

impl ApsDirSink {
    /// Wraps `inner`, writing frames into `dir` (built under a temporary name, see [`OutputDir`]).
    pub fn new(inner: Box<dyn EventSink>, dir: &Path, outputs: &Outputs) -> Result<ApsDirSink> {
        let out = OutputDir::create(dir, outputs, &Layout::APS)?;
        Ok(ApsDirSink {
            inner,
            dir: out.path().to_path_buf(),
            out,
            times: b"# index t_start_us t_end_us (raw mosaic DN, shifted to the top bits of a 16-bit PNG)\n".to_vec(),
        })
    }
}

impl EventSink for ApsDirSink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        self.inner.write_batch(batch)
    }

    fn write_aps_frame(&mut self, f: &ApsFrame) -> Result<()> {
        let path = self.dir.join(format!("{:06}.png", f.index));
        let shift = 16 - f.bits;
        let bytes: Vec<u8> = f.values.iter().flat_map(|&v| (v << shift).to_ne_bytes()).collect();
        let mut png = Vec::new();
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(&bytes, f.width as u32, f.height as u32, image::ExtendedColorType::L16)
            .map_err(|e| Error::format(&path, "png", e.to_string()))?;
        write_new(&path, &png)?;
        writeln!(self.times, "{} {} {}", f.index, f.t_start_us, f.t_end_us).at(&path)?;
        Ok(())
    }

    fn supports_frames(&self) -> bool {
        true
    }

    fn finish(self: Box<Self>) -> Result<()> {
        let this = *self;
        write_new(&this.dir.join("timestamps.txt"), &this.times)?;
        this.inner.finish()?;
        this.out.commit()
    }
}

#[cfg(test)]
mod png_tests {
    use super::*;

    /// The `image` encoder takes 16-bit samples in native byte order; a PNG decoder must read back the
    /// values written (a byte-swapped 0.25 would read as 0.001).
    #[test]
    fn sixteen_bit_pngs_hold_the_values_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.png");
        let frame = Frame {
            t_s: 0.0,
            width: 2,
            height: 1,
            pixels: Pixels::RgbF32(vec![0.25, 0.5, 1.0, 0.0, 0.75, 0.125]),
        };
        write_png(&path, &frame).unwrap();
        let img = image::open(&path).unwrap().to_rgb16();
        let got: Vec<u16> = img.into_raw();
        let want: Vec<u16> = [0.25f32, 0.5, 1.0, 0.0, 0.75, 0.125]
            .iter()
            .map(|v| (v * 65535.0).round() as u16)
            .collect();
        assert_eq!(got, want);
        let frame16 = Frame {
            t_s: 0.0,
            width: 1,
            height: 1,
            pixels: Pixels::Rgb16(vec![0x1234, 0xABCD, 7]),
        };
        std::fs::remove_file(&path).unwrap();
        write_png(&path, &frame16).unwrap();
        assert_eq!(
            image::open(&path).unwrap().to_rgb16().into_raw(),
            vec![0x1234, 0xABCD, 7]
        );
    }
}
