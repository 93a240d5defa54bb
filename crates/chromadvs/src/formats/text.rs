//! Plain text events: a `#` header, then one `t x y p` line per event, t in seconds with µs
//! precision, p 1 = ON, 0 = OFF (the ECD and v2e convention).
//!
//! The header records the sensor, its CFA (so the channel of every event can be recovered),
//! thresholds and every parameter used, as `# key: value` lines.

use super::{EventSink, StreamInfo};
use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::io::atomic::AtomicFile;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Writes events as text.
pub struct TextSink {
    file: AtomicFile,
    path: PathBuf,
    buf: Vec<u8>,
}

/// The header lines (without trailing newline characters) for `info`.
pub fn header_lines(info: &StreamInfo) -> Vec<String> {
    let mut h = vec![
        format!("# {} events: t x y p (t in seconds, p 1 = ON, 0 = OFF)", info.tool),
        format!("# width: {}", info.width),
        format!("# height: {}", info.height),
        format!("# cfa: {}", info.cfa),
        format!("# sensor: {}", info.sensor_name),
        format!("# theta_on: {}", info.theta_on),
        format!("# theta_off: {}", info.theta_off),
    ];
    for (k, v) in &info.params {
        h.push(format!("# {k}: {v}"));
    }
    h
}

impl TextSink {
    /// Creates `path` (through a temporary file) and writes the header.
    pub fn create(path: &Path, info: &StreamInfo) -> Result<TextSink> {
        let mut file = AtomicFile::create(path)?;
        let mut head = String::new();
        for l in header_lines(info) {
            head.push_str(&l);
            head.push('\n');
        }
        file.write_all(head.as_bytes()).map_err(|e| Error::io(path, e))?;
        Ok(TextSink {
            file,
            path: path.to_path_buf(),
            buf: Vec::with_capacity(1 << 20),
        })
    }
}

/// Appends the decimal digits of `v`.
#[inline]
fn push_u64(buf: &mut Vec<u8>, mut v: u64) {
    let mut tmp = [0u8; 20];
    let mut i = tmp.len();
    loop {
        i -= 1;
        tmp[i] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    buf.extend_from_slice(&tmp[i..]);
}

/// Appends `t_us` as seconds with exactly six decimals.
#[inline]
pub(crate) fn push_seconds(buf: &mut Vec<u8>, t_us: i64) {
    if t_us < 0 {
        buf.push(b'-');
    }
    let a = t_us.unsigned_abs();
    push_u64(buf, a / 1_000_000);
    buf.push(b'.');
    let frac = a % 1_000_000;
    let mut digits = [b'0'; 6];
    let mut f = frac;
    for d in digits.iter_mut().rev() {
        *d = b'0' + (f % 10) as u8;
        f /= 10;
    }
    buf.extend_from_slice(&digits);
}

impl EventSink for TextSink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        for i in 0..batch.len() {
            push_seconds(&mut self.buf, batch.t[i]);
            self.buf.push(b' ');
            push_u64(&mut self.buf, batch.x[i] as u64);
            self.buf.push(b' ');
            push_u64(&mut self.buf, batch.y[i] as u64);
            self.buf.extend_from_slice(if batch.p[i] { b" 1\n" } else { b" 0\n" });
            if self.buf.len() > (1 << 20) - 64 {
                self.file.write_all(&self.buf).map_err(|e| Error::io(&self.path, e))?;
                self.buf.clear();
            }
        }
        Ok(())
    }

    fn finish(mut self: Box<Self>) -> Result<()> {
        self.file.write_all(&self.buf).map_err(|e| Error::io(&self.path, e))?;
        self.file.commit()
    }
}

/// Opens a text reader. (Being written.)
pub fn open_text(input: super::Input, _opts: &super::SourceOptions) -> Result<Box<dyn super::EventSource>> {
    Err(Error::format(&input.path, "line 1", "text reader not implemented yet"))
}

/// Opens a CSV reader. (Being written.)
pub fn open_csv(input: super::Input, _opts: &super::SourceOptions) -> Result<Box<dyn super::EventSource>> {
    Err(Error::format(&input.path, "line 1", "CSV reader not implemented yet"))
}

/// Creates a CSV writer. (Being written.)
pub fn create_csv(path: &Path, _info: &StreamInfo) -> Result<Box<dyn EventSink>> {
    Err(Error::param(
        "output format",
        format!("{}: CSV writer not implemented yet", path.display()),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::event::{Event, Polarity};
    use crate::sensor::Cfa;

    #[test]
    fn seconds_have_six_decimals() {
        let mut b = Vec::new();
        push_seconds(&mut b, 1_234_567);
        push_seconds(&mut b, 5);
        push_seconds(&mut b, -1_500_000);
        assert_eq!(String::from_utf8(b).unwrap(), "1.2345670.000005-1.500000");
    }

    #[test]
    fn writes_header_and_lines_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ev.txt");
        let mut info = StreamInfo::new(4, 3, Cfa::parse("RG/BW").unwrap());
        info.theta_on = 0.25;
        let mut s = Box::new(TextSink::create(&path, &info).unwrap());
        let b: EventBatch = [
            Event {
                t: 10,
                x: 1,
                y: 2,
                p: Polarity::On,
            },
            Event {
                t: 2_000_001,
                x: 3,
                y: 0,
                p: Polarity::Off,
            },
        ]
        .into_iter()
        .collect();
        s.write_batch(&b).unwrap();
        assert!(!path.exists(), "final name appears only on finish");
        s.finish().unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("# cfa: RG/BW\n"));
        assert!(text.contains("# theta_on: 0.25\n"));
        assert!(text.ends_with("0.000010 1 2 1\n2.000001 3 0 0\n"), "{text}");
    }
}
