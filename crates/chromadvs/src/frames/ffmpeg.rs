//! Video files as a frame source, read through the system `ffprobe` and `ffmpeg` programs at run
//! time: `ffprobe` gives the size, a frame-count hint and the per-frame container timestamps;
//! `ffmpeg` decodes to raw RGB on a pipe (8-bit `rgb24` for 8-bit video, 16-bit `rgb48le` for
//! deeper video), read one frame at a time.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::mpsc;
use std::thread::JoinHandle;

use crate::error::{Error, Result, ResultExt};
use crate::frames::{Frame, FrameSource, Pixels};

/// The message given when `ffmpeg` or `ffprobe` cannot be started.
pub const FFMPEG_MISSING: &str = "ffmpeg not found: chromadvs reads video through the ffmpeg program; install it (e.g. `apt-get install ffmpeg`, `brew install ffmpeg`) or convert the video to a folder of PNG frames";

/// Most bytes of a program's stderr kept for error messages.
const STDERR_KEEP: usize = 16 * 1024;

/// A video file decoded by `ffmpeg`, one frame at a time.
///
/// * Pixels: 8-bit video (the stream's `bits_per_raw_sample`, or its pixel format) is decoded to
///   [`Pixels::Rgb8`] (ffmpeg's `rgb24`): the same values OpenCV, imageio, scikit-video and other
///   tools see, so event counts compare with simulators that read the video through them (ffmpeg's
///   `rgb48le` conversion of 8-bit video differs from `rgb24 · 257` by up to 2 levels). Deeper video
///   (10, 12, 16 bits) is decoded to [`Pixels::Rgb16`] (`rgb48le`) and keeps its precision.
///   8-bit grey video (`gray`) read at its own size is decoded as grey to [`Pixels::Grey8`], a
///   third of the bytes through the pipe; ffmpeg's `rgb24` of it is the same value in R, G and B.
/// * Times: the container's per-frame presentation timestamps (ffprobe's
///   `best_effort_timestamp` in the stream time base), made relative to the first frame, so the
///   first frame is at t = 0 s. They must strictly increase, otherwise reading fails at that frame.
///   Every decoded frame is kept (`-fps_mode passthrough`): no frames are duplicated or dropped to
///   make a constant rate.
/// * Size: the stream's coded size, swapped for a ±90° rotation tag (ffmpeg applies rotation), or
///   the `resize` size, scaled by ffmpeg with `flags=area`.
///
/// Both programs run concurrently: `ffprobe` lists the timestamps while `ffmpeg` decodes pixels.
pub struct VideoSource {
    path: PathBuf,
    /// More than 8 bits per sample: decode to 16-bit RGB.
    deep: bool,
    /// 8-bit grey read as grey (one byte per pixel).
    grey: bool,
    width: usize,
    height: usize,
    /// The video's own (displayed) size, before any `resize`.
    native: (usize, usize),
    frames_hint: Option<usize>,
    time_base: (i64, i64),
    ffmpeg: Child,
    probe: Child,
    stdout: BufReader<ChildStdout>,
    ffmpeg_err: Option<JoinHandle<String>>,
    times: mpsc::Receiver<std::result::Result<i64, String>>,
    index: usize,
    first_ts: Option<i64>,
    prev_t: f64,
    done: bool,
    buf: Vec<u8>,
}

fn spawn(cmd: &mut Command) -> Result<Child> {
    cmd.spawn().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            Error::External(FFMPEG_MISSING.to_string())
        } else {
            Error::External(format!("cannot start {:?}: {e}", cmd.get_program()))
        }
    })
}

/// Reads a pipe to the end, keeping the last [`STDERR_KEEP`] bytes as (lossy) text.
fn drain_to_string(mut r: impl Read + Send + 'static) -> JoinHandle<String> {
    std::thread::spawn(move || {
        let mut kept: Vec<u8> = Vec::new();
        let mut chunk = [0u8; 4096];
        loop {
            match r.read(&mut chunk) {
                Ok(0) | Err(_) => break,
                Ok(n) => {
                    kept.extend_from_slice(&chunk[..n]);
                    if kept.len() > 2 * STDERR_KEEP {
                        kept.drain(..kept.len() - STDERR_KEEP);
                    }
                }
            }
        }
        let s = String::from_utf8_lossy(&kept);
        s.trim().lines().map(str::trim).collect::<Vec<_>>().join("; ")
    })
}

/// Stream facts from `ffprobe`.
#[derive(Debug, Default)]
struct StreamInfo {
    width: Option<usize>,
    height: Option<usize>,
    nb_frames: Option<usize>,
    time_base: Option<(i64, i64)>,
    rotation: i64,
    bits_per_raw_sample: Option<u32>,
    pix_fmt: Option<String>,
    codec_name: Option<String>,
}

/// Codecs whose every packet is one whole picture, shown in the order stored (no inter-frame
/// prediction, no reordering, no hidden frames): their frames' timestamps are their packets'.
const INTRA_ONLY_CODECS: &[&str] = &[
    "ffv1", "rawvideo", "png", "mjpeg", "huffyuv", "ffvhuff", "utvideo", "magicyuv", "prores",
];

impl StreamInfo {
    /// True when frame times can be read from the packets without decoding
    /// ([`INTRA_ONLY_CODECS`]).
    fn intra_only(&self) -> bool {
        self.codec_name
            .as_deref()
            .is_some_and(|c| INTRA_ONLY_CODECS.contains(&c))
    }

    /// True when the stream has more than 8 bits per sample.
    fn is_deep(&self) -> bool {
        match self.bits_per_raw_sample {
            Some(b) if b > 0 => b > 8,
            _ => self.pix_fmt.as_deref().is_some_and(|f| {
                // Pixel format names carry the depth: yuv420p10le, gray16be, rgb48le, rgba64be,
                // p010le, grayf32le...
                let f = f.strip_suffix("le").or_else(|| f.strip_suffix("be")).unwrap_or(f);
                ["9", "10", "12", "14", "16"].iter().any(|d| f.ends_with(d))
                    || ["48", "64", "f16", "f32", "p01", "p21", "p41"]
                        .iter()
                        .any(|d| f.contains(d))
            }),
        }
    }
}

fn parse_ratio(s: &str) -> Option<(i64, i64)> {
    let (a, b) = s.split_once('/')?;
    let (a, b) = (a.trim().parse().ok()?, b.trim().parse().ok()?);
    (a > 0 && b > 0).then_some((a, b))
}

fn parse_stream_info(text: &str) -> StreamInfo {
    let mut info = StreamInfo::default();
    for line in text.lines() {
        let Some((k, v)) = line.trim().split_once('=') else {
            continue;
        };
        let v = v.trim();
        match k.trim() {
            "width" => info.width = v.parse().ok(),
            "height" => info.height = v.parse().ok(),
            "nb_frames" => info.nb_frames = v.parse().ok(),
            "time_base" => info.time_base = parse_ratio(v),
            "bits_per_raw_sample" => info.bits_per_raw_sample = v.parse().ok(),
            "pix_fmt" => info.pix_fmt = Some(v.to_string()),
            "codec_name" => info.codec_name = Some(v.to_string()),
            "rotation" | "TAG:rotate" | "rotate" => {
                if let Ok(r) = v.parse::<f64>() {
                    info.rotation = r.round() as i64;
                }
            }
            _ => {}
        }
    }
    info
}

/// Starts `ffprobe` listing the first video stream's frame times, one `key=value` line each
/// (read by [`TimeLines`]). The frames' `best_effort_timestamp` needs every frame decoded, which
/// for a lossless intra-only video costs as much CPU as the decoding `ffmpeg` does for the
/// simulator; for [`INTRA_ONLY_CODECS`] (`by_packets`) the packets' timestamps are the same
/// values and are listed without decoding.
fn spawn_time_probe(ffprobe: &str, path: &Path, by_packets: bool) -> Result<Child> {
    spawn(
        Command::new(ffprobe)
            .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
            .arg(if by_packets {
                "packet=pts,dts"
            } else {
                "frame=best_effort_timestamp"
            })
            .args(["-of", "default=noprint_wrappers=1"])
            .arg(path)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null()),
    )
}

/// Reads [`spawn_time_probe`]'s output a line at a time.
struct TimeLines {
    by_packets: bool,
    /// From packets: the current packet's `pts` line, seen (`Some`), holding its value if it had one.
    pts: Option<Option<i64>>,
}

impl TimeLines {
    /// Frame `k`'s time (in the stream time base) once `line` completes it, or `None`. From
    /// packets: the `pts`, or the `dts` where the container stores no `pts` (ffprobe lists a
    /// packet's `pts` line before its `dts` line).
    fn line(&mut self, line: &str, k: usize) -> Option<std::result::Result<i64, String>> {
        let line = line.trim();
        let no_time = |v: &str| format!("frame {k}: the container gives no timestamp ('{v}')");
        if !self.by_packets {
            let v = line.strip_prefix("best_effort_timestamp=")?.trim();
            return Some(v.parse::<i64>().map_err(|_| no_time(v)));
        }
        if let Some(v) = line.strip_prefix("pts=") {
            self.pts = Some(v.trim().parse::<i64>().ok());
            return None;
        }
        let v = line.strip_prefix("dts=")?.trim();
        match self.pts.take() {
            Some(Some(t)) => Some(Ok(t)),
            _ => Some(v.parse::<i64>().map_err(|_| no_time(v))),
        }
    }
}

impl VideoSource {
    /// Opens `path` with `ffprobe`, then starts `ffmpeg` decoding. `resize` = Some((w, h)) scales
    /// every frame to w × h pixels in ffmpeg (area averaging). Errors: missing programs
    /// ([`FFMPEG_MISSING`]), a file ffprobe cannot read or without a video stream (naming the
    /// file).
    pub fn open(path: &Path, resize: Option<(usize, usize)>) -> Result<VideoSource> {
        Self::open_with(path, resize, "ffprobe", "ffmpeg")
    }

    fn open_with(path: &Path, resize: Option<(usize, usize)>, ffprobe: &str, ffmpeg: &str) -> Result<VideoSource> {
        std::fs::metadata(path).at(path)?;
        if let Some((w, h)) = resize {
            if w == 0 || h == 0 {
                return Err(Error::param("--resize", format!("{w}x{h} has a zero side")));
            }
        }
        let out = spawn(
            Command::new(ffprobe)
                .args(["-v", "error", "-select_streams", "v:0", "-show_entries"])
                .arg("stream=codec_name,width,height,nb_frames,time_base,pix_fmt,bits_per_raw_sample:stream_side_data=rotation:stream_tags=rotate")
                .args(["-of", "default=noprint_wrappers=1"])
                .arg(path)
                .stdin(Stdio::null())
                .stdout(Stdio::piped())
                .stderr(Stdio::piped()),
        )?
        .wait_with_output()
        .at(path)?;
        let stderr = String::from_utf8_lossy(&out.stderr).trim().replace('\n', "; ");
        if !out.status.success() {
            return Err(Error::format(
                path,
                "video",
                format!("ffprobe cannot read it: {stderr}"),
            ));
        }
        let info = parse_stream_info(&String::from_utf8_lossy(&out.stdout));
        let (Some(w0), Some(h0)) = (info.width, info.height) else {
            return Err(Error::format(path, "video", "no video stream found"));
        };
        if w0 == 0 || h0 == 0 {
            return Err(Error::format(path, "video", format!("video stream has size {w0}x{h0}")));
        }
        let time_base = info
            .time_base
            .ok_or_else(|| Error::format(path, "video", "ffprobe gave no stream time base"))?;
        let (w_rot, h_rot) = if info.rotation.rem_euclid(180) == 90 {
            (h0, w0)
        } else {
            (w0, h0)
        };
        let (width, height) = resize.unwrap_or((w_rot, h_rot));
        let native = (w_rot, h_rot);

        let by_packets = info.intra_only();
        let mut probe = spawn_time_probe(ffprobe, path, by_packets)?;
        let probe_out = probe.stdout.take().expect("piped ffprobe stdout");
        let (tx, times) = mpsc::channel();
        std::thread::spawn(move || {
            let mut k = 0usize;
            let mut lines = TimeLines { by_packets, pts: None };
            for line in BufReader::new(probe_out).lines() {
                let Ok(line) = line else { break };
                let Some(msg) = lines.line(&line, k) else {
                    continue;
                };
                k += 1;
                if tx.send(msg).is_err() {
                    break;
                }
            }
        });

        let mut cmd = Command::new(ffmpeg);
        cmd.args(["-nostdin", "-v", "error", "-i"]).arg(path);
        cmd.args(["-map", "0:v:0", "-an", "-sn", "-dn"]);
        if let Some((w, h)) = resize {
            cmd.arg("-vf").arg(format!("scale={w}:{h}:flags=area"));
        }
        let deep = info.is_deep();
        let grey = !deep && resize.is_none() && info.pix_fmt.as_deref() == Some("gray");
        let pix_fmt = if deep {
            "rgb48le"
        } else if grey {
            "gray"
        } else {
            "rgb24"
        };
        cmd.args(["-f", "rawvideo", "-pix_fmt", pix_fmt, "-fps_mode", "passthrough", "-"]);
        cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
        let mut child = match spawn(&mut cmd) {
            Ok(c) => c,
            Err(e) => {
                let _ = probe.kill();
                let _ = probe.wait();
                return Err(e);
            }
        };
        let stdout = BufReader::with_capacity(1 << 20, child.stdout.take().expect("piped ffmpeg stdout"));
        let ffmpeg_err = Some(drain_to_string(child.stderr.take().expect("piped ffmpeg stderr")));
        Ok(VideoSource {
            path: path.to_path_buf(),
            width,
            height,
            native,
            frames_hint: info.nb_frames.filter(|&n| n > 0),
            time_base,
            ffmpeg: child,
            probe,
            stdout,
            ffmpeg_err,
            times,
            index: 0,
            first_ts: None,
            prev_t: f64::NEG_INFINITY,
            done: false,
            deep,
            grey,
            buf: vec![
                0u8;
                width
                    * height
                    * if deep {
                        6
                    } else if grey {
                        1
                    } else {
                        3
                    }
            ],
        })
    }

    fn fail(&mut self, problem: impl Into<String>) -> Error {
        self.done = true;
        self.stop();
        Error::format(&self.path, format!("frame {}", self.index), problem)
    }

    fn stop(&mut self) {
        let _ = self.ffmpeg.kill();
        let _ = self.ffmpeg.wait();
        let _ = self.probe.kill();
        let _ = self.probe.wait();
    }

    /// Reads one raw frame; Ok(false) at a clean end of stream.
    fn read_raw(&mut self) -> std::io::Result<std::result::Result<bool, usize>> {
        let mut filled = 0;
        while filled < self.buf.len() {
            match self.stdout.read(&mut self.buf[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        Ok(match filled {
            0 => Ok(false),
            n if n == self.buf.len() => Ok(true),
            n => Err(n),
        })
    }
}

impl FrameSource for VideoSource {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    fn len_hint(&self) -> Option<usize> {
        self.frames_hint
    }

    fn next_frame(&mut self) -> Result<Option<Frame>> {
        if self.done {
            return Ok(None);
        }
        let got = match self.read_raw() {
            Ok(r) => r,
            Err(e) => return Err(self.fail(format!("cannot read from ffmpeg: {e}"))),
        };
        match got {
            Ok(true) => {}
            Ok(false) => {
                // End of stream: ffmpeg must have succeeded.
                self.done = true;
                let status = self.ffmpeg.wait().at(&self.path)?;
                let stderr = self.ffmpeg_err.take().and_then(|h| h.join().ok()).unwrap_or_default();
                let _ = self.probe.kill();
                let _ = self.probe.wait();
                if !status.success() {
                    return Err(Error::format(
                        &self.path,
                        format!("frame {}", self.index),
                        format!("ffmpeg failed ({status}): {stderr}"),
                    ));
                }
                if self.index == 0 {
                    return Err(Error::format(
                        &self.path,
                        "video",
                        format!("ffmpeg decoded no frames: {stderr}"),
                    ));
                }
                return Ok(None);
            }
            Err(n) => {
                let _ = self.ffmpeg.wait();
                let stderr = self.ffmpeg_err.take().and_then(|h| h.join().ok()).unwrap_or_default();
                let len = self.buf.len();
                return Err(self.fail(format!("ffmpeg output ended mid-frame ({n} of {len} bytes): {stderr}")));
            }
        }
        let ts = match self.times.recv() {
            Ok(Ok(ts)) => ts,
            Ok(Err(msg)) => {
                self.done = true;
                self.stop();
                return Err(Error::format(&self.path, "timestamps", msg));
            }
            Err(_) => {
                return Err(self.fail("ffprobe listed fewer frame timestamps than ffmpeg decoded frames"));
            }
        };
        let first = *self.first_ts.get_or_insert(ts);
        let (num, den) = self.time_base;
        let t_s = (ts - first) as f64 * num as f64 / den as f64;
        if t_s <= self.prev_t {
            let prev = self.prev_t;
            return Err(self.fail(format!(
                "frame time {t_s} s is not after the previous frame's {prev} s; container timestamps must strictly increase"
            )));
        }
        self.prev_t = t_s;
        let pixels = if self.deep {
            Pixels::Rgb16(
                self.buf
                    .chunks_exact(2)
                    .map(|b| u16::from_le_bytes([b[0], b[1]]))
                    .collect(),
            )
        } else if self.grey {
            Pixels::Grey8(self.buf.clone())
        } else {
            Pixels::Rgb8(self.buf.clone())
        };
        self.index += 1;
        Ok(Some(Frame {
            t_s,
            width: self.width,
            height: self.height,
            pixels,
        }))
    }

    fn describe(&self) -> String {
        format!("video {} ({}x{})", self.path.display(), self.width, self.height)
    }

    fn source_size(&self) -> (usize, usize) {
        self.native
    }
}

impl Drop for VideoSource {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CARPHONE: &str = "/work/shared/data/video/carphone_pristine.mp4";

    fn have_ffmpeg() -> bool {
        let ok = |p: &str| {
            Command::new(p)
                .arg("-version")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok()
        };
        if ok("ffmpeg") && ok("ffprobe") {
            true
        } else {
            crate::test_skips::skip("note: ffmpeg/ffprobe not on PATH; skipping video test");
            false
        }
    }

    /// Makes a 3-frame 32x24 test video with `ffmpeg` in pixel format `pix_fmt` (lossless FFV1).
    fn make_video(dir: &Path, pix_fmt: &str) -> PathBuf {
        let out = dir.join(format!("{pix_fmt}.mkv"));
        let st = Command::new("ffmpeg")
            .args([
                "-v",
                "error",
                "-f",
                "lavfi",
                "-i",
                "testsrc=size=32x24:rate=10",
                "-frames:v",
                "3",
            ])
            .args(["-pix_fmt", pix_fmt, "-c:v", "ffv1"])
            .arg(&out)
            .status()
            .unwrap();
        assert!(st.success());
        out
    }

    /// All of a video's frame times from `ffprobe`, by decoding or from the packets.
    fn probed_times(path: &Path, by_packets: bool) -> Vec<i64> {
        let out = spawn_time_probe("ffprobe", path, by_packets)
            .unwrap()
            .wait_with_output()
            .unwrap();
        let mut lines = TimeLines { by_packets, pts: None };
        let text = String::from_utf8(out.stdout).unwrap();
        let mut times = Vec::new();
        for line in text.lines() {
            if let Some(t) = lines.line(line, times.len()) {
                times.push(t.unwrap());
            }
        }
        times
    }

    /// For intra-only codecs the packets' timestamps are the decoded frames' `best_effort_timestamp`
    /// (what the frame times were defined by), also for uneven frame times; the stream is seen as
    /// intra-only for FFV1 and MJPEG, and not for MPEG-4 Part 2.
    #[test]
    fn intra_only_packet_times_are_the_frame_times() {
        if !have_ffmpeg() {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        for (codec, pix_fmt, intra) in [
            ("ffv1", "gray", true),
            ("mjpeg", "yuvj420p", true),
            ("mpeg4", "yuv420p", false),
        ] {
            for container in ["mkv", "mov"] {
                let out = dir.path().join(format!("{codec}.{container}"));
                let st = Command::new("ffmpeg")
                    .args([
                        "-v",
                        "error",
                        "-f",
                        "lavfi",
                        "-i",
                        "testsrc=size=32x24:rate=25",
                        "-frames:v",
                        "9",
                    ])
                    // Uneven times: frame n at n² / 25 s.
                    .args(["-vf", "setpts=N*N", "-fps_mode", "passthrough"])
                    .args(["-pix_fmt", pix_fmt, "-c:v", codec])
                    .arg(&out)
                    .status()
                    .unwrap();
                assert!(st.success(), "{codec}.{container}");
                let info = Command::new("ffprobe")
                    .args([
                        "-v",
                        "error",
                        "-select_streams",
                        "v:0",
                        "-show_entries",
                        "stream=codec_name",
                    ])
                    .args(["-of", "default=noprint_wrappers=1"])
                    .arg(&out)
                    .output()
                    .unwrap();
                let info = parse_stream_info(&String::from_utf8_lossy(&info.stdout));
                assert_eq!(info.intra_only(), intra, "{codec}.{container}");
                let frames = probed_times(&out, false);
                assert_eq!(frames.len(), 9, "{codec}.{container}");
                let steps: Vec<i64> = frames.windows(2).map(|w| w[1] - w[0]).collect();
                assert!(steps.windows(2).all(|s| s[1] > s[0]), "uneven times: {frames:?}");
                if intra {
                    assert_eq!(probed_times(&out, true), frames, "{codec}.{container}");
                }
            }
        }
    }

    /// A grey video reads as grey, each pixel R = G = B = the value ffmpeg decodes to `rgb24` (the
    /// same frames read through `rgb24`, forced by a resize to the video's own size, agree).
    #[test]
    fn grey_video_is_grey() {
        if !have_ffmpeg() {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let p = make_video(dir.path(), "gray");
        let mut grey = VideoSource::open(&p, None).unwrap();
        let mut rgb = VideoSource::open(&p, Some((32, 24))).unwrap();
        let mut n = 0;
        while let Some(g) = grey.next_frame().unwrap() {
            let c = rgb.next_frame().unwrap().unwrap();
            let Pixels::Grey8(gv) = &g.pixels else {
                panic!("a grey video must decode to Grey8")
            };
            let Pixels::Rgb8(cv) = &c.pixels else {
                panic!("a resized 8-bit video decodes to Rgb8")
            };
            assert_eq!(gv.len(), 32 * 24);
            assert_eq!(g.t_s, c.t_s);
            for (i, &v) in gv.iter().enumerate() {
                assert_eq!(cv[3 * i..3 * i + 3], [v; 3], "frame {n} pixel {i}");
            }
            let (mn, mx) = (gv.iter().min().unwrap(), gv.iter().max().unwrap());
            assert!(mx - mn > 80, "not a blank picture: {mn}..{mx}");
            n += 1;
        }
        assert_eq!(n, 3);
        assert!(rgb.next_frame().unwrap().is_none());
    }

    #[test]
    fn bit_depth_picks_8_or_16_bit_pixels() {
        if !have_ffmpeg() {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let mut eight = VideoSource::open(&make_video(dir.path(), "yuv420p"), None).unwrap();
        assert!(matches!(eight.next_frame().unwrap().unwrap().pixels, Pixels::Rgb8(_)));
        let mut ten = VideoSource::open(&make_video(dir.path(), "yuv420p10le"), None).unwrap();
        let f = ten.next_frame().unwrap().unwrap();
        let Pixels::Rgb16(v) = &f.pixels else {
            panic!("a 10-bit video must decode to Rgb16")
        };
        // Not just 8-bit values scaled by 257.
        assert!(v.iter().any(|&x| x % 257 != 0));
    }

    #[test]
    fn depth_from_stream_info() {
        let deep = |text: &str| parse_stream_info(text).is_deep();
        assert!(!deep("pix_fmt=yuv420p\nbits_per_raw_sample=8"));
        assert!(deep("pix_fmt=yuv420p10le\nbits_per_raw_sample=10"));
        assert!(deep("pix_fmt=yuv420p10le\nbits_per_raw_sample=N/A"));
        assert!(!deep("pix_fmt=rgb24"));
        assert!(deep("pix_fmt=rgb48be"));
    }

    fn carphone() -> Option<PathBuf> {
        let p = PathBuf::from(CARPHONE);
        if p.exists() {
            Some(p)
        } else {
            crate::test_skips::skip(&format!("note: {CARPHONE} not present; skipping video test"));
            None
        }
    }

    #[test]
    fn parses_stream_info() {
        let i = parse_stream_info("width=1920\nheight=1080\ntime_base=1/90000\nnb_frames=N/A\nrotation=-90\n");
        assert_eq!(
            (i.width, i.height, i.nb_frames, i.time_base, i.rotation),
            (Some(1920), Some(1080), None, Some((1, 90000)), -90)
        );
    }

    #[test]
    fn missing_programs_say_how_to_install() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.mp4");
        std::fs::write(&p, b"x").unwrap();
        let err = VideoSource::open_with(&p, None, "chromadvs-no-such-ffprobe", "chromadvs-no-such-ffmpeg")
            .err()
            .unwrap()
            .to_string();
        assert!(
            err.starts_with("ffmpeg not found") && err.contains("apt-get install ffmpeg"),
            "{err}"
        );
    }

    #[test]
    fn carphone_frames_and_times() {
        let (true, Some(p)) = (have_ffmpeg(), carphone()) else {
            return;
        };
        let mut src = VideoSource::open(&p, None).unwrap();
        assert_eq!(src.size(), (176, 144));
        assert_eq!(src.len_hint(), Some(120));
        let mut n = 0;
        let mut last = None;
        while let Some(f) = src.next_frame().unwrap() {
            let expect = n as f64 * 1001.0 / 30000.0;
            assert!((f.t_s - expect).abs() < 1e-6, "frame {n}: {} vs {expect}", f.t_s);
            assert_eq!((f.width, f.height), (176, 144));
            let Pixels::Rgb8(v) = &f.pixels else {
                panic!("an 8-bit video must decode to Rgb8")
            };
            assert_eq!(v.len(), 176 * 144 * 3);
            last = Some(f);
            n += 1;
        }
        assert_eq!(n, 120);
        // Not a blank picture.
        let f = last.unwrap();
        let Pixels::Rgb8(v) = &f.pixels else { unreachable!() };
        let (mn, mx) = (v.iter().min().unwrap(), v.iter().max().unwrap());
        assert!(mx - mn > 80, "{mn}..{mx}");
        assert!(src.next_frame().unwrap().is_none());
    }

    #[test]
    fn carphone_resized_and_early_drop() {
        let (true, Some(p)) = (have_ffmpeg(), carphone()) else {
            return;
        };
        let mut src = VideoSource::open(&p, Some((88, 72))).unwrap();
        assert_eq!(src.size(), (88, 72));
        for _ in 0..3 {
            let f = src.next_frame().unwrap().unwrap();
            assert_eq!(f.pixels.len(), 88 * 72 * 3);
        }
        drop(src);
    }

    #[test]
    fn not_a_video_names_file() {
        if !have_ffmpeg() {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("fake.mp4");
        std::fs::write(&p, b"this is not a video").unwrap();
        let err = VideoSource::open(&p, None).err().unwrap().to_string();
        assert!(err.contains("fake.mp4"), "{err}");
        let err = VideoSource::open(&dir.path().join("none.mp4"), None)
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("none.mp4"), "{err}");
    }

    #[test]
    fn truncated_video_fails_or_ends_cleanly() {
        let (true, Some(p)) = (have_ffmpeg(), carphone()) else {
            return;
        };
        let dir = tempfile::tempdir().unwrap();
        let bytes = std::fs::read(&p).unwrap();
        let t = dir.path().join("cut.mp4");
        std::fs::write(&t, &bytes[..bytes.len() / 2]).unwrap();
        // A cut MP4 may be unreadable (moov atom at the end) or decode fewer frames; either way any
        // error names the file and nothing panics.
        match VideoSource::open(&t, None) {
            Err(e) => assert!(e.to_string().contains("cut.mp4"), "{e}"),
            Ok(mut src) => loop {
                match src.next_frame() {
                    Ok(Some(_)) => {}
                    Ok(None) => break,
                    Err(e) => {
                        assert!(e.to_string().contains("cut.mp4"), "{e}");
                        break;
                    }
                }
            },
        }
    }
}
