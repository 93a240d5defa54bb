//! Per-event noise labels: what the simulator knows about each event it emits, so that denoising
//! is measured against truth, not guessed (`chromadvs simulate --noise-labels FILE.npy`,
//! `chromadvs filter --labels FILE.npy`).
//!
//! The file is a NumPy `.npy` array, 1-D, dtype `|u1` (one byte per event), in the order of the
//! event file written by the same run: entry i is the label of event i. Values ([`EventLabel`]):
//! 0 signal (a threshold crossing of the scene's brightness), 1 shot noise, 2 leak, 3 hot pixel.
//! `numpy.load(FILE)` reads it. The writer streams: its header has room for any count and is
//! completed when the file is finished; it is written under `FILE.partial` and renamed on success.

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result, ResultExt};
use crate::io::atomic::AtomicFile;
use crate::io::npy::{read_header, NpyHeader};
use crate::io::output::Outputs;

/// What made an event.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum EventLabel {
    /// A crossing of the scene's brightness change (the pixel model's Eq. 1 with its
    /// non-idealities: mismatch, refractory period, low-pass).
    Signal = 0,
    /// A shot-noise event.
    Shot = 1,
    /// A crossing the reference's leak made (the scene's change alone would not have reached the
    /// threshold).
    Leak = 2,
    /// An extra event of a hot pixel.
    Hot = 3,
}

impl EventLabel {
    /// Every label, by value.
    pub const ALL: [EventLabel; 4] = [EventLabel::Signal, EventLabel::Shot, EventLabel::Leak, EventLabel::Hot];

    /// The label of byte `v`, if it is one.
    pub fn from_u8(v: u8) -> Option<EventLabel> {
        EventLabel::ALL.get(v as usize).copied()
    }

    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            EventLabel::Signal => "signal",
            EventLabel::Shot => "shot noise",
            EventLabel::Leak => "leak",
            EventLabel::Hot => "hot pixel",
        }
    }
}

/// Header length, bytes: room for any 64-bit count, a multiple of 64 as the format asks.
const HEADER_BYTES: usize = 128;

fn header(count: u64) -> Vec<u8> {
    let mut dict = format!("{{'descr': '|u1', 'fortran_order': False, 'shape': ({count},), }}");
    let unpadded = 6 + 2 + 2 + dict.len() + 1;
    dict.extend(std::iter::repeat_n(' ', HEADER_BYTES - unpadded));
    dict.push('\n');
    let mut out = Vec::with_capacity(HEADER_BYTES);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    out.extend_from_slice(dict.as_bytes());
    out
}

/// Writes a label file, streaming.
pub struct LabelWriter {
    file: AtomicFile,
    count: u64,
}

impl LabelWriter {
    /// Starts `path`, written under a temporary name until [`LabelWriter::finish`] and committed as
    /// `outputs` says (with the run's other outputs).
    pub fn create(path: &Path, outputs: &Outputs) -> Result<LabelWriter> {
        let mut file = AtomicFile::create_seekable(path, outputs)?;
        file.write_all(&header(0)).at(path)?;
        Ok(LabelWriter { file, count: 0 })
    }

    /// Appends labels (one byte each, [`EventLabel`] values).
    pub fn write(&mut self, labels: &[u8]) -> Result<()> {
        self.file.write_all(labels).at(self.file.path())?;
        self.count += labels.len() as u64;
        Ok(())
    }

    /// Labels written so far.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Completes the header and gives the file its final name.
    pub fn finish(mut self) -> Result<()> {
        let path = self.file.path().to_path_buf();
        let io = |e| Error::io(&path, e);
        self.file.seek(SeekFrom::Start(0)).map_err(io)?;
        self.file.write_all(&header(self.count)).map_err(io)?;
        self.file.commit()
    }
}

/// Reads a label file, streaming.
#[derive(Debug)]
pub struct LabelReader {
    path: PathBuf,
    reader: BufReader<File>,
    total: u64,
    left: u64,
}

impl LabelReader {
    /// Opens `path` and checks its header: 1-D, one byte per entry (`|u1`, `<u1` or `u1`), and
    /// exactly as many data bytes as the shape says.
    pub fn open(path: &Path) -> Result<LabelReader> {
        let mut f = File::open(path).at(path)?;
        let NpyHeader {
            descr,
            fortran,
            shape,
            data_start,
            file_len,
        } = read_header(&mut f, path)?;
        let bad = |problem: String| Error::format(path, "header", problem);
        if !matches!(descr.as_str(), "|u1" | "<u1" | "u1") {
            return Err(bad(format!(
                "dtype '{descr}' is not one byte per label (expected '|u1')"
            )));
        }
        if fortran || shape.len() != 1 {
            return Err(bad(format!("shape {shape:?}: labels are a 1-D array")));
        }
        let total = shape[0] as u64;
        if file_len - data_start != total {
            return Err(Error::format(
                path,
                "data",
                format!(
                    "the header counts {total} labels but the file holds {}",
                    file_len - data_start
                ),
            ));
        }
        f.seek(SeekFrom::Start(data_start)).at(path)?;
        Ok(LabelReader {
            path: path.to_path_buf(),
            reader: BufReader::with_capacity(1 << 16, f),
            total,
            left: total,
        })
    }

    /// Number of labels in the file.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Replaces `out` with the next `n` labels; an error if fewer are left or one is not a label.
    pub fn read(&mut self, n: usize, out: &mut Vec<u8>) -> Result<()> {
        if (n as u64) > self.left {
            return Err(Error::format(
                &self.path,
                format!("label {}", self.total - self.left),
                format!(
                    "the file has {} labels, fewer than the events (it must come from the same simulation)",
                    self.total
                ),
            ));
        }
        out.clear();
        out.resize(n, 0);
        self.reader.read_exact(out).at(&self.path)?;
        if let Some(i) = out.iter().position(|&v| EventLabel::from_u8(v).is_none()) {
            return Err(Error::format(
                &self.path,
                format!("label {}", self.total - self.left + i as u64),
                format!("value {} is not a label (0 to 3)", out[i]),
            ));
        }
        self.left -= n as u64;
        Ok(())
    }

    /// Labels not read yet.
    pub fn left(&self) -> u64 {
        self.left
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_round_trip_and_the_header_is_numpys() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("l.npy");
        let mut w = LabelWriter::create(&p, &Outputs::default()).unwrap();
        w.write(&[0, 1, 2]).unwrap();
        w.write(&[3, 0]).unwrap();
        assert!(!p.exists());
        w.finish().unwrap();
        let bytes = std::fs::read(&p).unwrap();
        assert_eq!(bytes.len(), HEADER_BYTES + 5);
        let head = String::from_utf8_lossy(&bytes[10..HEADER_BYTES]);
        assert!(
            head.starts_with("{'descr': '|u1', 'fortran_order': False, 'shape': (5,), }"),
            "{head}"
        );
        assert!(head.ends_with('\n'));
        let mut r = LabelReader::open(&p).unwrap();
        assert_eq!(r.total(), 5);
        let mut v = Vec::new();
        r.read(2, &mut v).unwrap();
        assert_eq!(v, [0, 1]);
        r.read(3, &mut v).unwrap();
        assert_eq!(v, [2, 3, 0]);
        assert!(r
            .read(1, &mut v)
            .unwrap_err()
            .to_string()
            .contains("fewer than the events"));
    }

    #[test]
    fn bad_label_files_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("l.npy");
        // A float array is not a label file.
        crate::io::npy::write_npy_f32(&p, &[3], &[0.0; 3]).unwrap();
        assert!(LabelReader::open(&p).unwrap_err().to_string().contains("dtype"));
        // A value that is no label.
        let mut w = LabelWriter::create(&p, &Outputs::new(true)).unwrap();
        w.write(&[0, 7]).unwrap();
        w.finish().unwrap();
        let mut r = LabelReader::open(&p).unwrap();
        let e = r.read(2, &mut Vec::new()).unwrap_err().to_string();
        assert!(e.contains("label 1") && e.contains("value 7"), "{e}");
        // A count that does not match the data.
        let mut bytes = std::fs::read(&p).unwrap();
        bytes.push(0);
        std::fs::write(&p, &bytes).unwrap();
        assert!(LabelReader::open(&p).unwrap_err().to_string().contains("counts 2"));
    }
}
