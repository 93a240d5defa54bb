//! Event files: one reader ([`EventSource`]) and one writer ([`EventSink`]) per format, one module per
//! format, chosen by [`open_source`] and [`create_sink`].
//!
//! A sink receives the stream's [`StreamInfo`] when it is created and then [`EventBatch`]es. Sinks that
//! write files write to a unique temporary file beside the target and rename it on [`EventSink::finish`]
//! (see [`crate::io::output`]: existing files, links, devices and FIFOs), so a failed run never leaves a
//! half-written file under the final name. A source yields batches in file order, streaming in bounded
//! memory; every length or size read from a file is checked against the bytes that remain and against a
//! fixed bound before anything is allocated, and malformed content is an [`Error::Format`] naming the file,
//! the byte offset and the problem.
//!
//! Memory: every buffer a reader sizes (its read buffer, a header, a packet, a chunk, a table, a
//! metadata block) is first reserved from the run's budget, [`SourceOptions::limits`], with
//! [`crate::limits::Limits::hold`] or a [`crate::limits::Reservation`] that grows with the buffer and is
//! given back when the reader drops it. The format's fixed bounds (`MAX_*`) stay as plausibility checks
//! on one value; the budget adds up everything the run holds (readers, the sensor-sized state of
//! `render`, `reconstruct` and `filter`), so a claim that passes its own bound can still be refused with
//! an [`Error::Limit`] naming the file, the place and the size. `--memory-limit` sets the budget.
//!
//! The `MAX_*` constants are of three kinds. Format limits, which the bytes themselves impose: sensor
//! sides (`MAX_SIDE` of DAT, EVT 2.0/3.0 and the AEDAT 4 writer, from their coordinate widths), time
//! steps (`MAX_BACK`, `MAX_STEP`, `MAX_GAP`), AEDAT 3.1's `MAX_PACKET_EVENTS` and deflate's
//! `MAX_DEFLATE_RATIO`. Walk and count bounds, which stop loops rather than allocations (`MAX_RANK`,
//! `MAX_DEPTH`, `MAX_BTREE_DEPTH`, `MAX_NODES`, `MAX_HEADER_BLOCKS`, `MAX_MEMBERS`, `MAX_STREAMS`,
//! `MAX_SPLITS`; `MAX_PER_CALL` is the events one decode call handles). And
//! per-value plausibility bounds on sizes a file claims (headers, lines, metadata blocks, packets,
//! chunks, tables, the zip central directory), which the budget also covers: they stay because a
//! compressed payload can claim far less than it inflates to (the AEDAT 4 decompression-bomb test
//! inflates 600 MiB of zeros from under 1 MiB), and a bound far below the budget refuses it before the
//! work, not after.
//!
//! Adding a format: one new file here with an `open` function returning a `Box<dyn EventSource>` and/or a
//! `create` function returning a `Box<dyn EventSink>`, and one variant of [`Format`] (format.rs): the
//! compiler then points at every `match` that must say what the new format does (its name, extensions,
//! signatures, and [`create_sink`] / [`open_input`]).

// One private module per format (the public API is what this module re-exports: the traits, options,
// `open_source`/`create_sink`, `Format` and `Compression`); `npy` stays public for its header parser and
// writer, which `chromadvs::io::npy` shares, `fuzzing` for the fuzzer example, and `ros` until its
// message writer loses an unused method (`Wr::u16`, which a private module would flag).
pub(crate) mod aedat2;
pub(crate) mod aedat3;
pub(crate) mod aedat4;
mod compression;
mod convert;
mod counting;
pub(crate) mod dat;
pub(crate) mod evt2;
pub(crate) mod evt3;
mod format;
#[doc(hidden)]
pub mod fuzzing;
pub(crate) mod hdf5;
pub mod npy;
pub(crate) mod prophesee;
pub mod ros;
mod side;
mod summary;
pub(crate) mod text;

#[cfg(test)]
mod robustness_tests;
#[cfg(test)]
pub(crate) mod test_support;

use crate::error::{Error, ErrorKind, Result, ResultExt};
use crate::event::ApsFrame;
use crate::event::EventBatch;
use crate::io::output::Outputs;
use crate::limits::Limits;
use crate::sensor::{Cfa, SensorMeta, MAX_SENSOR_SIDE};
pub use compression::Compression;
use format::extension;
pub use format::Format;
use std::io::{Read, Seek};
use std::path::{Path, PathBuf};

pub use convert::{convert, convert_through, ConvertOptions, ConvertReport, EventStage};
pub use counting::CountingSink;
pub use side::{ImuSample, Trigger};
pub use summary::{summarize, FileSummary};
pub use text::TextSink;

/// What travels with an event stream: sensor geometry, CFA, thresholds and every parameter used.
#[derive(Clone, Debug, PartialEq)]
pub struct StreamInfo {
    /// Sensor width, pixels.
    pub width: usize,
    /// Sensor height, pixels.
    pub height: usize,
    /// Colour filter array (all W for a mono sensor).
    pub cfa: Cfa,
    /// Sensor name.
    pub sensor_name: String,
    /// Nominal ON threshold, log units (0 when unknown).
    pub theta_on: f64,
    /// Nominal OFF threshold, log units (0 when unknown).
    pub theta_off: f64,
    /// Every other parameter as (key, value) text, in order, for headers.
    pub params: Vec<(String, String)>,
    /// The program that made the stream, e.g. `chromadvs 0.1.0`.
    pub tool: String,
}

impl StreamInfo {
    /// A minimal description for a sensor of the given size and CFA.
    pub fn new(width: usize, height: usize, cfa: Cfa) -> StreamInfo {
        StreamInfo {
            width,
            height,
            cfa,
            sensor_name: String::new(),
            theta_on: 0.0,
            theta_off: 0.0,
            params: Vec::new(),
            tool: format!("chromadvs {}", env!("CARGO_PKG_VERSION")),
        }
    }

    /// A mono (all-W) sensor of the given size: what a reader reports for a file with no CFA metadata.
    pub fn mono(width: usize, height: usize) -> StreamInfo {
        StreamInfo::new(width, height, Cfa::mono())
    }

    /// True when (x, y) lies on the sensor.
    pub fn contains(&self, x: u16, y: u16) -> bool {
        (x as usize) < self.width && (y as usize) < self.height
    }
}

/// Where events go.
pub trait EventSink {
    /// Writes a batch. Batches normally arrive in time order; a format that needs order says so in an
    /// error rather than writing a corrupt file.
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()>;

    /// Writes an APS frame. Formats without room for frames return an error saying so; callers check
    /// [`EventSink::supports_frames`] first.
    fn write_aps_frame(&mut self, _frame: &ApsFrame) -> Result<()> {
        Err(Error::param("output format", "this format cannot hold APS frames"))
    }

    /// True when the format can hold APS frames.
    fn supports_frames(&self) -> bool {
        false
    }

    /// Writes IMU samples (time-ordered). Formats without room for them return an error; callers check
    /// [`EventSink::supports_imu`] first.
    fn write_imu(&mut self, _samples: &[ImuSample]) -> Result<()> {
        Err(Error::param("output format", "this format cannot hold IMU samples"))
    }

    /// True when the format can hold IMU samples.
    fn supports_imu(&self) -> bool {
        false
    }

    /// Writes triggers (time-ordered). Formats without room for them return an error; callers check
    /// [`EventSink::supports_triggers`] first.
    fn write_triggers(&mut self, _triggers: &[Trigger]) -> Result<()> {
        Err(Error::param("output format", "this format cannot hold triggers"))
    }

    /// True when the format can hold triggers.
    fn supports_triggers(&self) -> bool {
        false
    }

    /// Flushes and, for files, renames the temporary file to its final name.
    fn finish(self: Box<Self>) -> Result<()>;
}

/// Counts of what a file holds besides DVS events, as far as it has been read.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Extras {
    /// APS / intensity frames.
    pub frames: u64,
    /// IMU samples.
    pub imu: u64,
    /// Trigger / external events.
    pub triggers: u64,
    /// Other records or packets that were skipped, by kind (e.g. `("aps samples", 1234)`).
    pub skipped: Vec<(String, u64)>,
}

impl Extras {
    /// Adds `n` to the skipped count of `kind`.
    pub fn skip(&mut self, kind: &str, n: u64) {
        match self.skipped.iter_mut().find(|(k, _)| k == kind) {
            Some((_, c)) => *c += n,
            None => self.skipped.push((kind.to_string(), n)),
        }
    }
}

/// Where events come from: a decoder over one file.
pub trait EventSource: Send {
    /// The format read.
    fn format(&self) -> Format;

    /// Geometry, CFA and whatever metadata the file holds. Files with no CFA metadata report a mono CFA.
    fn info(&self) -> &StreamInfo;

    /// Appends up to `max` events (at least one unless the stream has ended) to `out`, in file order, and
    /// returns how many it appended; 0 means the end of the stream. Every event lies on the sensor.
    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize>;

    /// APS frames decoded so far and not yet taken, in file order (formats without frames: none).
    fn take_frames(&mut self) -> Vec<ApsFrame> {
        Vec::new()
    }

    /// IMU samples decoded so far and not yet taken, in file order (only with
    /// [`SourceOptions::side_streams`]; formats that do not decode them: none, see [`Extras::imu`]).
    fn take_imu(&mut self) -> Vec<ImuSample> {
        Vec::new()
    }

    /// Triggers decoded so far and not yet taken, in file order (only with
    /// [`SourceOptions::side_streams`]; formats that do not decode them: none, see [`Extras::triggers`]).
    fn take_triggers(&mut self) -> Vec<Trigger> {
        Vec::new()
    }

    /// What else the file holds, counted as far as it has been read.
    fn extras(&self) -> Extras {
        Extras::default()
    }

    /// The topics of a container format (ROS bags, MCAP) with their types and message counts (counted
    /// as far as the file has been read where it has no index); other formats: none.
    fn topics(&self) -> Vec<ros::TopicSummary> {
        Vec::new()
    }

    /// Skips ahead so that the next batch starts at or before the first event with `t >= t_us`, using an
    /// index when the format has one. The default does nothing (callers filter by time anyway).
    fn seek_to_time(&mut self, _t_us: i64) -> Result<()> {
        Ok(())
    }
}

/// A byte stream a source decodes: a file, or bytes in memory (tests, fuzzing).
pub trait ReadSeek: Read + Seek + Send {}
impl<T: Read + Seek + Send> ReadSeek for T {}

/// An opened input: its name for messages, its bytes and its length.
pub struct Input {
    /// File name used in every error message.
    pub path: PathBuf,
    /// The bytes.
    pub reader: Box<dyn ReadSeek>,
    /// Total length in bytes.
    pub len: u64,
}

impl Input {
    /// Opens a file, buffered.
    pub fn open(path: &Path) -> Result<Input> {
        let f = std::fs::File::open(path).at(path)?;
        let len = f.metadata().at(path)?.len();
        Ok(Input {
            path: path.to_path_buf(),
            reader: Box::new(std::io::BufReader::with_capacity(1 << 20, f)),
            len,
        })
    }

    /// Bytes in memory, named `name` in messages.
    pub fn from_bytes(name: &str, bytes: Vec<u8>) -> Input {
        let len = bytes.len() as u64;
        Input {
            path: PathBuf::from(name),
            reader: Box::new(std::io::Cursor::new(bytes)),
            len,
        }
    }
}

/// Options for opening a source.
#[derive(Clone, Debug, Default)]
pub struct SourceOptions {
    /// The format, overriding detection (`--format`, parsed once with [`Format::parse`]).
    pub format: Option<Format>,
    /// Sensor size (`--sensor-size WxH`) for files whose header has none, or to override it.
    pub sensor_size: Option<(usize, usize)>,
    /// CFA to assume when the file records none (e.g. from `--sensor`).
    pub cfa: Option<Cfa>,
    /// Nominal (θ_ON, θ_OFF), log units, to assume when the file records none (e.g. from `--sensor`).
    pub thresholds: Option<(f64, f64)>,
    /// Keep decoded IMU samples and triggers for [`EventSource::take_imu`] / [`EventSource::take_triggers`]
    /// (`convert`); otherwise they are only counted.
    pub side_streams: bool,
    /// The memory budget of the run that reads the file (what its users reserve before sizing buffers by
    /// the header's sensor size).
    pub limits: Limits,
    /// The topic to read from a ROS bag or MCAP file (`--topic`); by default the one event topic.
    pub topic: Option<String>,
    /// The `sensor_msgs/Image` topic whose images a ROS bag or MCAP file gives as APS frames
    /// (`--frames-topic`; `none` for no frames); by default the one image topic.
    pub frames_topic: Option<String>,
}

impl SourceOptions {
    /// These options with the CFA and thresholds of `sensor` assumed for files that record none (what
    /// `--sensor` does for readers). `chromadvs::sensor::Sensor` implements [`SensorMeta`].
    pub fn assume_sensor<S: SensorMeta + ?Sized>(mut self, sensor: Option<&S>) -> SourceOptions {
        if let Some(s) = sensor {
            self.cfa = Some(s.cfa().clone());
            self.thresholds = Some(s.thresholds());
        }
        self
    }
}

/// Options for creating a sink.
#[derive(Clone, Debug, Default)]
pub struct SinkOptions {
    /// The format, overriding the extension (`--format`, parsed once with [`Format::parse`]).
    pub format: Option<Format>,
    /// Compression, for formats that have a choice (`None`: the format's default): AEDAT 4 `lz4`
    /// (default), `zstd`, `none`; HDF5 `gzip` (default), `none`, `blosc-lz4` and `blosc-zstd` (the DSEC
    /// layout's default); `.npz` `none` (default) or `deflate`. Parse `--compression` once with
    /// [`Compression::parse`]; see [`Format::compressions`].
    pub compression: Option<Compression>,
    /// How the output file is written: may it replace an existing file, is it committed with the run's
    /// other outputs (see [`crate::io::output`]).
    pub outputs: Outputs,
    /// How the ROS writers (bag, MCAP) cut events into messages (`--message-window`, parsed with
    /// [`ros::sink::MessageSplit::parse`]); `None`: 1/30 s windows, as `rpg_dvs_ros`.
    pub message_split: Option<ros::sink::MessageSplit>,
}

/// The format to write `path` in: `format` if given, else from the extension (see
/// [`Format::for_output`]).
pub fn sink_format(path: &Path, format: Option<Format>) -> Result<Format> {
    Format::for_output(path, format)
}

/// Creates the sink for `path` (format from `opts.format` or the extension).
pub fn create_sink(path: &Path, opts: &SinkOptions, info: &StreamInfo) -> Result<Box<dyn EventSink>> {
    let f = sink_format(path, opts.format)?;
    check_geometry(info)?;
    check_compression(f, opts.compression)?;
    if opts.message_split.is_some() && !matches!(f, Format::Bag | Format::Mcap | Format::McapDvs) {
        return Err(Error::param(
            "--message-window",
            format!("applies to ROS bag and MCAP outputs, not {}", f.name()),
        ));
    }
    Ok(match f {
        Format::Txt => Box::new(TextSink::create(path, info, &opts.outputs)?),
        Format::Csv => text::create_csv(path, info, &opts.outputs)?,
        Format::Aedat2 => aedat2::create(path, info, opts)?,
        Format::Aedat3 => aedat3::create(path, info, opts)?,
        Format::Aedat4 => aedat4::create(path, info, opts)?,
        Format::Evt2 => evt2::create(path, info, opts)?,
        Format::Evt3 => evt3::create(path, info, opts)?,
        Format::Dat => dat::create(path, info, opts)?,
        Format::H5 | Format::H5V2e | Format::H5Dsec => hdf5::create(path, f.name(), info, opts)?,
        Format::Npy => npy::create_npy(path, info, opts)?,
        Format::Npz => npy::create_npz(path, info, opts)?,
        Format::Null => Box::new(CountingSink::default()),
        Format::Bag => ros::bag::create(path, info, opts)?,
        Format::Mcap => ros::mcap::create(path, info, opts, ros::mcap::McapMessages::PacketEvt3)?,
        Format::McapDvs => ros::mcap::create(path, info, opts, ros::mcap::McapMessages::DvsArray)?,
        Format::Memory | Format::Db3 => return Err(Error::param("--format", format!("'{f}' cannot be written"))),
    })
}

/// `--compression` for the format: a value its writer does not take is refused here, before the file is
/// created, with the words [`Compression::parse`] gives (the writers with a choice match on it again).
fn check_compression(format: Format, compression: Option<Compression>) -> Result<()> {
    Compression::check(compression, format).map(drop)
}

fn check_geometry(info: &StreamInfo) -> Result<()> {
    if info.width == 0 || info.height == 0 || info.width > MAX_SENSOR_SIDE || info.height > MAX_SENSOR_SIDE {
        return Err(Error::param(
            "sensor size",
            format!(
                "{}x{} (each side must be 1 to {MAX_SENSOR_SIDE})",
                info.width, info.height
            ),
        ));
    }
    Ok(())
}

/// The size a file's header gives, checked the same way for every format: each side 1 to
/// [`MAX_SENSOR_SIDE`] (the largest sensor the simulator and configs accept).
pub(crate) fn check_side_of(path: &Path, w: usize, h: usize) -> Result<()> {
    if w == 0 || h == 0 || w > MAX_SENSOR_SIDE || h > MAX_SENSOR_SIDE {
        return Err(Error::format(
            path,
            "header",
            format!("sensor size {w}x{h} (each side must be 1 to {MAX_SENSOR_SIDE})"),
        ));
    }
    Ok(())
}

/// Signatures of the binary event formats, with their format and a name for messages.
fn signatures() -> impl Iterator<Item = (&'static [u8], Format, &'static str)> {
    Format::ALL
        .into_iter()
        .flat_map(|f| f.signatures().iter().map(move |&(magic, name)| (magic, f, name)))
}

/// Signatures of common files that are not event files, with what they are and what to do instead.
fn not_events(head: &[u8]) -> Option<(&'static str, &'static str)> {
    let starts = |m: &[u8]| head.starts_with(m);
    let video = "chromadvs simulate turns video into events";
    let image = "chromadvs simulate reads images (a folder of them) and GIFs as input frames";
    Some(if head.len() >= 12 && &head[4..8] == b"ftyp" {
        ("an MP4 or QuickTime video", video)
    } else if starts(b"\x1a\x45\xdf\xa3") {
        ("a Matroska or WebM video", video)
    } else if head.len() >= 12 && starts(b"RIFF") && &head[8..12] == b"AVI " {
        ("an AVI video", video)
    } else if starts(b"\x89PNG\r\n\x1a\n") {
        ("a PNG image", image)
    } else if starts(b"\xff\xd8\xff") {
        ("a JPEG image", image)
    } else if starts(b"GIF87a") || starts(b"GIF89a") {
        ("a GIF image", image)
    } else if starts(b"II*\0") || starts(b"MM\0*") {
        ("a TIFF image", image)
    } else if starts(b"%PDF") {
        ("a PDF document", "")
    } else if starts(b"\x1f\x8b") || starts(b"BZh") || starts(b"\xfd7zXZ\0") || starts(b"\x28\xb5\x2f\xfd") {
        ("a compressed file (gzip, bzip2, xz or zstd)", "decompress it first")
    } else if starts(b"\x7fELF") {
        ("a program", "")
    } else {
        return None;
    })
}

/// True when `head` reads as text: UTF-8 (a character cut at the end of `head` allowed), no NUL, and at
/// most one control character other than tab, line feed, carriage return and form feed per 100
/// characters, or 4 in a short file (a stray ESC in a header is the text reader's to report, with the
/// line; binary data is almost never valid UTF-8 for more than a few bytes).
fn looks_like_text(head: &[u8]) -> bool {
    let text = match std::str::from_utf8(head) {
        Ok(t) => t,
        Err(e) if e.error_len().is_none() && head.len() >= DETECT_BYTES - 4 => {
            std::str::from_utf8(&head[..e.valid_up_to()]).unwrap_or("")
        }
        Err(_) => return false,
    };
    let controls = text
        .chars()
        .filter(|&c| c.is_control() && !matches!(c, '\t' | '\n' | '\r' | '\u{c}'))
        .count();
    !text.is_empty() && !text.contains('\0') && controls <= (text.chars().count() / 100).max(4)
}

/// The first bytes of `head`, escaped, for messages.
fn preview(head: &[u8]) -> String {
    let n = head.len().min(12);
    head[..n]
        .iter()
        .map(|&b| {
            if (0x20..0x7f).contains(&b) {
                (b as char).to_string()
            } else {
                format!("\\x{b:02x}")
            }
        })
        .collect()
}

/// Formats this build reads, for messages.
fn readable_names() -> String {
    format::names(Format::can_read)
}

/// Tells the format of an input from its content: a binary format's signature, the `%` header of
/// Prophesee files, else text (our `t x y p` text, or CSV when the first line that is not a `#` comment
/// has commas), whatever the extension. An empty file, a file that ends inside a signature, and a binary
/// file with no known signature are errors, except a headerless `.raw` (EVT 3.0) or `.dat`.
pub fn detect_format(path: &Path, head: &[u8]) -> Result<Format> {
    let fail = |problem: String| Err(Error::format(path, "byte 0", problem));
    let fail_as = |kind: ErrorKind, problem: String| Err(Error::format_of(kind, path, "byte 0", problem));
    if head.is_empty() {
        return fail_as(
            ErrorKind::Truncated,
            "the file is empty (0 bytes): it holds no events and no header".into(),
        );
    }
    if let Some((_, format, _)) = signatures().find(|(m, _, _)| head.starts_with(m)) {
        return Ok(format);
    }
    let mut cut: Vec<&str> = Vec::new();
    for (magic, _, name) in signatures() {
        if head.len() < magic.len() && magic.starts_with(head) && !cut.contains(&name) {
            cut.push(name);
        }
    }
    if !cut.is_empty() {
        let names = match cut.split_last() {
            Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
            _ => cut[0].to_string(),
        };
        return fail_as(
            ErrorKind::Truncated,
            format!(
                "the file ends after {} bytes, inside the {names} signature: a truncated file",
                head.len()
            ),
        );
    }
    if head.starts_with(b"#!AER-DAT1") {
        return fail_as(
            ErrorKind::Unsupported,
            "AEDAT 1.0 is not supported (convert it with jAER)".into(),
        );
    }
    if head.starts_with(b"#!AER-DAT") {
        return fail_as(
            ErrorKind::Unsupported,
            format!(
                "unknown AEDAT version '{}' (chromadvs reads AEDAT 2.0, 3.1 and 4)",
                preview(&head[..head.len().min(13)])
            ),
        );
    }
    if let Some((what, hint)) = not_events(head) {
        let hint = if hint.is_empty() {
            String::new()
        } else {
            format!("; {hint}")
        };
        return fail(format!(
            "not an event file: it looks like {what}{hint} (event formats read: {})",
            readable_names()
        ));
    }
    let ext = extension(path);
    if head.starts_with(b"%") {
        return prophesee::detect(path, head, ext.as_deref());
    }
    if looks_like_text(head) {
        let first = head
            .split(|&b| b == b'\n')
            .map(|l| l.trim_ascii())
            .find(|l| !l.is_empty() && !l.starts_with(b"#"));
        return Ok(match first {
            Some(l) if l.contains(&b',') => Format::Csv,
            _ => Format::Txt,
        });
    }
    match ext.as_deref() {
        Some("raw") => Ok(Format::Evt3), // a .raw without a header: Metavision's current default encoding
        Some("dat") => Ok(Format::Dat),
        Some(e) => {
            let expected = match e {
                "aedat4" => Some("AEDAT 4 (#!AER-DAT4.0)"),
                "aedat" => Some("AEDAT 2.0 or 3.1 (#!AER-DAT2.0 or #!AER-DAT3.1)"),
                "h5" | "hdf5" => Some("HDF5 (\\x89HDF)"),
                "npy" => Some(".npy (\\x93NUMPY)"),
                "npz" => Some(".npz (a zip archive, PK)"),
                _ => None,
            };
            match expected {
                Some(sig) => fail(format!(
                    "the extension says {sig} but the file starts with '{}': not such a file, or a corrupt one",
                    preview(head)
                )),
                None => fail(format!(
                    "not a known event file (it starts with '{}'; event formats read: {}); pass --format F if it \
                     is one of them",
                    preview(head),
                    readable_names()
                )),
            }
        }
        None => fail(format!(
            "not a known event file (binary, starting with '{}'; event formats read: {}); pass --format F if it \
             is one of them",
            preview(head),
            readable_names()
        )),
    }
}

/// Bytes [`detect_format`] looks at.
pub const DETECT_BYTES: usize = 1 << 16;

/// Opens an event file, detecting its format from its content (or taking `opts.format`).
pub fn open_source(path: &Path, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    if path.is_dir() && path.join("metadata.yaml").is_file() {
        // A rosbag2 folder: its storage file, or its split files one after the other.
        let files = ros::bag_folder_files(path)?;
        if let [one] = files.as_slice() {
            return open_input(Input::open(one)?, opts);
        }
        let ext = |f: &PathBuf| {
            f.extension()
                .and_then(|e| e.to_str())
                .unwrap_or("")
                .to_ascii_lowercase()
        };
        let format = match ext(&files[0]).as_str() {
            "db3" => Format::Db3,
            "mcap" => Format::Mcap,
            _ => Format::Db3,
        };
        if let Some(odd) = files
            .iter()
            .find(|f| !matches!(ext(f).as_str(), "db3" | "mcap") || ext(f) != ext(&files[0]))
        {
            return Err(Error::format(
                path.join("metadata.yaml"),
                "relative_file_paths",
                format!(
                    "lists {} files, '{}' among them: a split rosbag2 recording is all .db3 or all .mcap",
                    files.len(),
                    odd.display()
                ),
            ));
        }
        return ros::open_split(&files, format, opts);
    }
    open_input(Input::open(path)?, opts)
}

/// Opens an event source over an [`Input`] (a file or bytes in memory).
pub fn open_input(mut input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    if let Some((w, h)) = opts.sensor_size {
        check_geometry(&StreamInfo::mono(w, h))?;
    }
    let f = match opts.format {
        Some(f) => f,
        None => {
            let mut head = Vec::with_capacity(DETECT_BYTES);
            (&mut input.reader)
                .take(DETECT_BYTES as u64)
                .read_to_end(&mut head)
                .at(&input.path)?;
            input.reader.seek(std::io::SeekFrom::Start(0)).at(&input.path)?;
            detect_format(&input.path, &head)?
        }
    };
    let path = input.path.clone();
    let source = match f {
        Format::Txt => text::open_text(input, opts),
        Format::Csv => text::open_csv(input, opts),
        Format::Aedat2 => aedat2::open(input, opts),
        Format::Aedat3 => aedat3::open(input, opts),
        Format::Aedat4 => aedat4::open(input, opts),
        Format::Evt2 => evt2::open(input, opts),
        Format::Evt3 => evt3::open(input, opts),
        Format::Dat => dat::open(input, opts),
        Format::H5 | Format::H5V2e | Format::H5Dsec => hdf5::open(input, opts),
        Format::Npy => npy::open_npy(input, opts),
        Format::Npz => npy::open_npz(input, opts),
        Format::Bag => ros::open_bag(input, opts),
        Format::Mcap | Format::McapDvs => ros::open_mcap(input, opts),
        Format::Db3 => ros::open_db3(input, opts),
        Format::Null | Format::Memory => Err(Error::param("--format", format!("'{f}' cannot be read"))),
    }?;
    let info = source.info();
    check_side_of(&path, info.width, info.height)?;
    Ok(source)
}

/// Reads a whole source into one batch (tests and small files; real work streams).
pub fn read_all(source: &mut dyn EventSource) -> Result<EventBatch> {
    let mut all = EventBatch::default();
    while source.read_batch(&mut all, 1 << 16)? > 0 {}
    Ok(all)
}

/// Reads a whole source into one batch, with its APS frames, on two threads: the decoder fills
/// small batches on a scoped thread while this one appends them to the result. For large files the
/// result's first touch (page faults, about a quarter of a fast decoder's time at 13 bytes per
/// event) then overlaps decoding instead of adding to it. Same events as [`read_all`].
pub fn read_all_pipelined(source: &mut dyn EventSource) -> Result<(EventBatch, Vec<ApsFrame>)> {
    const CHUNK: usize = 1 << 16;
    const IN_FLIGHT: usize = 4;
    let (full_tx, full_rx) = std::sync::mpsc::sync_channel::<(EventBatch, Vec<ApsFrame>)>(IN_FLIGHT);
    let (empty_tx, empty_rx) = std::sync::mpsc::channel::<EventBatch>();
    for _ in 0..IN_FLIGHT {
        let _ = empty_tx.send(EventBatch::with_capacity(CHUNK));
    }
    std::thread::scope(|scope| {
        let decoder = scope.spawn(move || -> Result<()> {
            // Buffers come back from the appending side; a closed channel means it stopped.
            while let Ok(mut chunk) = empty_rx.recv() {
                chunk.clear();
                let n = source.read_batch(&mut chunk, CHUNK)?;
                let frames = source.take_frames();
                if (n == 0 && frames.is_empty()) || full_tx.send((chunk, frames)).is_err() {
                    break;
                }
            }
            Ok(())
        });
        let (mut all, mut aps) = (EventBatch::default(), Vec::new());
        for (chunk, frames) in full_rx {
            all.extend_from(&chunk, 0..chunk.len());
            aps.extend(frames);
            let _ = empty_tx.send(chunk);
        }
        drop(empty_tx);
        match decoder.join() {
            Ok(result) => result.map(|()| (all, aps)),
            Err(panic) => std::panic::resume_unwind(panic),
        }
    })
}

/// Applies `opts.sensor_size` and `opts.cfa` over what a file's header said. Readers call this once
/// they have parsed their header.
pub fn apply_overrides(mut info: StreamInfo, opts: &SourceOptions, header_has_cfa: bool) -> StreamInfo {
    if let Some((w, h)) = opts.sensor_size {
        info.width = w;
        info.height = h;
    }
    if let (Some(cfa), false) = (&opts.cfa, header_has_cfa) {
        info.cfa = cfa.clone();
    }
    if let Some((on, off)) = opts
        .thresholds
        .filter(|_| info.theta_on == 0.0 && info.theta_off == 0.0)
    {
        info.theta_on = on;
        info.theta_off = off;
    }
    info
}

/// What writing a stream described by `info` as `format` cannot keep, as a warning to print when the
/// file is written, or None when the format records it all. `csv` and `npy` hold only t, x, y and p: a
/// reader sees a mono sensor without thresholds (and infers the size from the events) unless told with
/// `--sensor` and `--sensor-size`.
pub fn unrecorded(format: Format, info: &StreamInfo) -> Option<String> {
    if format.records_sensor() {
        return None;
    }
    let mut lost = Vec::new();
    if !info.cfa.is_mono() {
        lost.push(format!("the CFA ({})", info.cfa));
    }
    if info.theta_on > 0.0 || info.theta_off > 0.0 {
        lost.push(format!("the thresholds (ON {}, OFF {})", info.theta_on, info.theta_off));
    }
    if lost.is_empty() {
        return None;
    }
    let sensor = if crate::sensor::PRESET_NAMES.contains(&info.sensor_name.as_str()) {
        info.sensor_name.clone()
    } else {
        "NAME|FILE.toml".into()
    };
    Some(format!(
        "{format} records only t, x, y and p: {} and the sensor size ({}x{}) are not kept; read it back with \
         --sensor {sensor} --sensor-size {}x{} (info, render, convert, reconstruct)",
        lost.join(" and "),
        info.width,
        info.height,
        info.width,
        info.height
    ))
}

/// The error for an event outside the sensor, at `place` in `path`.
pub fn off_sensor(path: &Path, place: impl Into<String>, x: u64, y: u64, info: &StreamInfo) -> Error {
    Error::format(
        path,
        place,
        format!(
            "event at x={x}, y={y} lies outside the {}x{} sensor (pass --sensor-size if the header is wrong)",
            info.width, info.height
        ),
    )
}
