//! Plain text and CSV events: readers and writers.
//!
//! **Text** (`.txt`, the ECD / RPG `events.txt` and v2e convention): one `t x y p` line per event, fields
//! separated by spaces or tabs, t in seconds (decimal, integer or scientific notation, rounded to the
//! nearest µs, ties away from zero), p `1` = ON, `0` or `-1` = OFF. Lines starting with `#` are comments
//! anywhere in the file. [`TextSink`] writes a `#` header recording the sensor, its CFA (so the channel of
//! every event can be recovered), thresholds and every parameter used, as `# key: value` lines; the reader
//! restores them from the comment block at the start of the file (`width`, `height`, `cfa`, `sensor`,
//! `theta_on`, `theta_off`, and, in files we wrote, every other key as a parameter). v2e files start with
//! `#!events.txt`; ECD files have no header at all.
//!
//! **CSV** (`.csv`): a header row naming the columns, in any order, comma separated: time as `t`,
//! `timestamp` or `t_us` (µs) or `t_s` (seconds); `x` and `y` (faery's `x@W` and `y@H` also give the sensor
//! size); polarity as `p`, `polarity` or `on` with `1`/`0`/`-1`/`true`/`false`. Other columns are ignored.
//! Our writer writes `t,x,y,p` with t in integer µs and nothing else (no comments), so plain CSV readers
//! (pandas, numpy, faery) load it; it therefore records no sensor metadata.
//!
//! **Geometry** of a file without one in its header: `SourceOptions::sensor_size` if given, else a first
//! streaming pass over the whole file for the largest x and y (width = max x + 1, height = max y + 1; 1×1
//! for a file without events), after which reading starts again from the first event.
//!
//! Reading parses bytes in place from a 1 MiB window (no allocation per line); every error names the line
//! number.

use super::{apply_overrides, off_sensor, EventSink, EventSource, Format, Input, ReadSeek, SourceOptions, StreamInfo};
use crate::error::{Error, Result, ResultExt};
use crate::event::EventBatch;
use crate::io::buffered::{SinkFile, WRITE_CHUNK};
use crate::io::output::Outputs;
use crate::limits::{Limits, Reservation};
use crate::sensor::{Cfa, MAX_SENSOR_SIDE};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Writes events as text.
pub struct TextSink {
    out: SinkFile,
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
    pub fn create(path: &Path, info: &StreamInfo, outputs: &Outputs) -> Result<TextSink> {
        let mut out = SinkFile::create(path, outputs, WRITE_CHUNK)?;
        for l in header_lines(info) {
            out.buf.extend_from_slice(l.as_bytes());
            out.buf.push(b'\n');
        }
        Ok(TextSink { out })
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
        let out = &mut self.out;
        for i in 0..batch.len() {
            push_seconds(&mut out.buf, batch.t[i]);
            out.buf.push(b' ');
            push_u64(&mut out.buf, batch.x[i] as u64);
            out.buf.push(b' ');
            push_u64(&mut out.buf, batch.y[i] as u64);
            out.buf.extend_from_slice(if batch.p[i] { b" 1\n" } else { b" 0\n" });
            if out.buf.len() > WRITE_CHUNK - 64 {
                // One line is at most 64 bytes: the buffer never grows past its capacity.
                out.flush()?;
            }
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<()> {
        self.out.finish()
    }
}

// ---------------------------------------------------------------------------------------------------------
// CSV writer

/// Writes events as CSV: a `t,x,y,p` header row, then t in integer µs, x, y and p 1 = ON, 0 = OFF.
pub struct CsvSink {
    out: SinkFile,
}

/// Creates a CSV writer for `path` (through a temporary file). The format has no room for metadata, so
/// `_info` is not recorded (the columns are what every CSV reader expects).
pub fn create_csv(path: &Path, _info: &StreamInfo, outputs: &Outputs) -> Result<Box<dyn EventSink>> {
    let mut out = SinkFile::create(path, outputs, WRITE_CHUNK)?;
    out.buf.extend_from_slice(b"t,x,y,p\n");
    Ok(Box::new(CsvSink { out }))
}

impl EventSink for CsvSink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        let out = &mut self.out;
        for i in 0..batch.len() {
            let t = batch.t[i];
            if t < 0 {
                out.buf.push(b'-');
            }
            push_u64(&mut out.buf, t.unsigned_abs());
            out.buf.push(b',');
            push_u64(&mut out.buf, batch.x[i] as u64);
            out.buf.push(b',');
            push_u64(&mut out.buf, batch.y[i] as u64);
            out.buf.extend_from_slice(if batch.p[i] { b",1\n" } else { b",0\n" });
            if out.buf.len() > WRITE_CHUNK - 64 {
                // One line is at most 64 bytes: the buffer never grows past its capacity.
                out.flush()?;
            }
        }
        Ok(())
    }

    fn finish(self: Box<Self>) -> Result<()> {
        self.out.finish()
    }
}

// ---------------------------------------------------------------------------------------------------------
// Readers

/// Bytes read from the file at a time.
const READ_CHUNK: usize = 1 << 20;
/// Longest line accepted, bytes: a longer one is an error rather than an ever-growing buffer.
const MAX_LINE: usize = 1 << 20;
/// Events per batch during the geometry scan.
const SCAN_BATCH: usize = 1 << 16;

/// A window over the file holding whole lines: `buf[pos..lines_end]` is a run of complete lines (each
/// ending in `\n`, except the last line of the file), `buf[lines_end..end]` the start of the next one.
struct LineBuf {
    reader: Box<dyn ReadSeek>,
    buf: Vec<u8>,
    pos: usize,
    lines_end: usize,
    end: usize,
    eof: bool,
    /// File offset of `buf[0]`.
    file_off: u64,
    /// `buf`'s memory, held against the run's budget.
    _held: Reservation,
}

impl LineBuf {
    /// A window of [`READ_CHUNK`] + [`MAX_LINE`] bytes, reserved from `limits` first.
    fn new(reader: Box<dyn ReadSeek>, file_off: u64, limits: &Limits, path: &Path) -> Result<LineBuf> {
        let n = READ_CHUNK + MAX_LINE;
        let _held = limits.hold(n as u64, format!("{}: a {n}-byte line buffer", path.display()))?;
        Ok(LineBuf {
            _held,
            reader,
            buf: vec![0; n],
            pos: 0,
            lines_end: 0,
            end: 0,
            eof: false,
            file_off,
        })
    }

    /// Restarts at file offset `off`.
    fn seek(&mut self, off: u64, path: &Path) -> Result<()> {
        self.reader.seek(SeekFrom::Start(off)).at(path)?;
        self.pos = 0;
        self.lines_end = 0;
        self.end = 0;
        self.eof = false;
        self.file_off = off;
        Ok(())
    }

    /// File offset of the next unconsumed byte.
    fn offset(&self) -> u64 {
        self.file_off + self.pos as u64
    }

    /// Makes `buf[pos..lines_end]` non-empty; false at the end of the file. `line` (the number of the next
    /// line) is for the error about an over-long line.
    fn fill(&mut self, path: &Path, line: u64) -> Result<bool> {
        if self.pos < self.lines_end {
            return Ok(true);
        }
        // What is left is part of one line: move it to the front and read more after it.
        self.buf.copy_within(self.pos..self.end, 0);
        self.file_off += self.pos as u64;
        self.end -= self.pos;
        self.pos = 0;
        self.lines_end = 0;
        loop {
            if self.eof {
                self.lines_end = self.end;
                return Ok(self.end > 0);
            }
            if self.end == self.buf.len() {
                return Err(Error::format(
                    path,
                    format!("line {line}"),
                    format!("line longer than {MAX_LINE} bytes (is this a text event file?)"),
                ));
            }
            let old = self.end;
            let want = (old + READ_CHUNK).min(self.buf.len());
            let n = loop {
                match self.reader.read(&mut self.buf[old..want]) {
                    Ok(n) => break n,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    Err(e) => return Err(Error::io(path, e)),
                }
            };
            self.end = old + n;
            if n == 0 {
                self.eof = true;
                continue;
            }
            if let Some(k) = self.buf[old..self.end].iter().rposition(|&b| b == b'\n') {
                self.lines_end = old + k + 1;
                return Ok(true);
            }
        }
    }
}

/// What a column holds.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Col {
    /// Time; the value times 10^shift is µs (6 for seconds, 0 for µs).
    T(i32),
    X,
    Y,
    P,
    /// A column we do not use.
    Skip,
}

/// The byte at `i`, or `\n` past the end (the region always ends at a line end).
#[inline(always)]
fn at(s: &[u8], i: usize) -> u8 {
    *s.get(i).unwrap_or(&b'\n')
}

#[inline(always)]
fn skip_blanks(s: &[u8], j: &mut usize) {
    while matches!(at(s, *j), b' ' | b'\t') {
        *j += 1;
    }
}

/// True for a byte that may follow a value.
#[inline(always)]
fn is_delim(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b',' | b'\r' | b'\n')
}

const POW10: [u64; 20] = [
    1,
    10,
    100,
    1_000,
    10_000,
    100_000,
    1_000_000,
    10_000_000,
    100_000_000,
    1_000_000_000,
    10_000_000_000,
    100_000_000_000,
    1_000_000_000_000,
    10_000_000_000_000,
    100_000_000_000_000,
    1_000_000_000_000_000,
    10_000_000_000_000_000,
    100_000_000_000_000_000,
    1_000_000_000_000_000_000,
    10_000_000_000_000_000_000,
];

/// `m / p` rounded to the nearest integer, ties away from zero.
#[inline(always)]
fn div_round(m: u64, p: u64) -> u64 {
    let q = m / p;
    let r = m - q * p;
    if r >= p - r {
        q + 1
    } else {
        q
    }
}

/// `m / 10^k` rounded, with constant divisors for the common cases (a division by a constant compiles to
/// a multiplication).
#[inline(always)]
fn div_pow10(m: u64, k: usize) -> u64 {
    match k {
        1 => div_round(m, 10),
        2 => div_round(m, 100),
        3 => div_round(m, 1_000),
        4 => div_round(m, 10_000),
        5 => div_round(m, 100_000),
        6 => div_round(m, 1_000_000),
        9 => div_round(m, 1_000_000_000),
        k if k <= 19 => div_round(m, POW10[k]),
        // m < 10^19 is less than half of 10^20.
        _ => 0,
    }
}

/// The run of ASCII digits at the start of `s[j..j + 8]`: its length (0 to 8) and value, found with a few
/// word operations instead of a multiply per digit; None when fewer than 8 bytes remain.
#[inline(always)]
fn digit_chunk(s: &[u8], j: usize) -> Option<(usize, u64)> {
    let b: [u8; 8] = s.get(j..j + 8)?.try_into().ok()?;
    // Digit values in each byte, the first character in the lowest byte.
    let t = u64::from_le_bytes(b) ^ 0x3030_3030_3030_3030;
    // A byte that is not 0..=9 gets its top bit set (a carry out of it only disturbs later bytes).
    let non_digit = (t | t.wrapping_add(0x7676_7676_7676_7676)) & 0x8080_8080_8080_8080;
    let k = (non_digit.trailing_zeros() / 8) as usize;
    if k == 0 {
        return Some((0, 0));
    }
    // Move the k digits to the top (shifting the rest out), zeros below as leading zeros, and combine
    // pairs, then pairs of pairs, then halves.
    let v = if k == 8 { t } else { t << (8 * (8 - k)) };
    let v = (v.wrapping_mul(10 * 256 + 1) >> 8) & 0x00FF_00FF_00FF_00FF;
    let v = (v.wrapping_mul(100 * 65_536 + 1) >> 16) & 0x0000_FFFF_0000_FFFF;
    Some((k, v.wrapping_mul(10_000 * (1 << 32) + 1) >> 32))
}

/// Parses a decimal number (`-12`, `0.000011001`, `1e-06`, `.5`) at `s[*i..]` and returns it times
/// 10^`shift`, rounded to the nearest integer (ties away from zero), exactly: the digits are kept as an
/// integer (up to 19 significant digits; later ones only decide the rounding), never as a binary float.
#[inline]
fn parse_scaled(s: &[u8], i: &mut usize, shift: i32) -> std::result::Result<i64, &'static str> {
    const OUT_OF_RANGE: &str = "time out of range (more than 2^63 µs)";
    let mut j = *i;
    let neg = match at(s, j) {
        b'-' => {
            j += 1;
            true
        }
        b'+' => {
            j += 1;
            false
        }
        _ => false,
    };
    let mut m: u64 = 0;
    let mut exp: i32 = 0;
    let mut digits = 0usize;
    // The first digit not kept (10: none), for rounding when the kept digits end exactly at the µs.
    let mut first_dropped = 10u8;
    // Eight bytes at a time while the digits kept stay below 10^18 (the byte loop's rule), then byte by byte.
    while m < POW10[10] {
        let Some((k, v)) = digit_chunk(s, j) else { break };
        m = m * POW10[k] + v;
        j += k;
        digits += k;
        if k < 8 {
            break;
        }
    }
    while let d @ b'0'..=b'9' = at(s, j) {
        if m < POW10[18] {
            m = m * 10 + (d - b'0') as u64;
        } else {
            exp += 1; // beyond the digits kept: only the magnitude counts
            if first_dropped == 10 {
                first_dropped = d - b'0';
            }
        }
        digits += 1;
        j += 1;
    }
    if at(s, j) == b'.' {
        j += 1;
        while m < POW10[10] {
            let Some((k, v)) = digit_chunk(s, j) else { break };
            m = m * POW10[k] + v;
            exp -= k as i32;
            j += k;
            digits += k;
            if k < 8 {
                break;
            }
        }
        while let d @ b'0'..=b'9' = at(s, j) {
            if m < POW10[18] {
                m = m * 10 + (d - b'0') as u64;
                exp -= 1;
            } else if first_dropped == 10 {
                first_dropped = d - b'0';
            }
            digits += 1;
            j += 1;
        }
    }
    if digits == 0 {
        return Err("expected a number");
    }
    if matches!(at(s, j), b'e' | b'E') {
        j += 1;
        let eneg = match at(s, j) {
            b'-' => {
                j += 1;
                true
            }
            b'+' => {
                j += 1;
                false
            }
            _ => false,
        };
        let (mut e, mut ed) = (0i32, 0usize);
        while let d @ b'0'..=b'9' = at(s, j) {
            if e < 100_000 {
                e = e * 10 + (d - b'0') as i32;
            }
            ed += 1;
            j += 1;
        }
        if ed == 0 {
            return Err("expected digits after the exponent mark");
        }
        exp += if eneg { -e } else { e };
    }
    if !is_delim(at(s, j)) {
        return Err("expected a number");
    }
    let k = exp + shift;
    let mag = if m == 0 {
        0
    } else if k >= 0 {
        if k > 19 {
            return Err(OUT_OF_RANGE);
        }
        // Digits dropped past the 19th significant one only matter here when the kept ones end at the µs
        // (k = 0); for k > 0 the value is beyond 2^63 anyway.
        let up = (k == 0 && (5..10).contains(&first_dropped)) as u64;
        m.checked_mul(POW10[k as usize])
            .and_then(|v| v.checked_add(up))
            .ok_or(OUT_OF_RANGE)?
    } else {
        div_pow10(m, (-k) as usize)
    };
    let v = if neg {
        if mag > 1 << 63 {
            return Err(OUT_OF_RANGE);
        }
        (mag as i64).wrapping_neg()
    } else {
        if mag > i64::MAX as u64 {
            return Err(OUT_OF_RANGE);
        }
        mag as i64
    };
    *i = j;
    Ok(v)
}

/// Parses a pixel coordinate (0 to 65535).
#[inline(always)]
fn parse_coord(s: &[u8], i: &mut usize, what: &'static str) -> std::result::Result<u16, &'static str> {
    let mut j = *i;
    let mut v: u32 = 0;
    if let Some((k, c)) = digit_chunk(s, j).filter(|&(k, _)| k < 8) {
        if c > u16::MAX as u64 {
            return Err("pixel coordinate larger than 65535");
        }
        v = c as u32;
        j += k;
    }
    while let d @ b'0'..=b'9' = at(s, j) {
        v = v * 10 + (d - b'0') as u32;
        if v > u16::MAX as u32 {
            return Err("pixel coordinate larger than 65535");
        }
        j += 1;
    }
    if j == *i || !is_delim(at(s, j)) {
        return Err(what);
    }
    *i = j;
    Ok(v as u16)
}

/// Parses a polarity: `1` (or `+1`, `true`) = ON, `0`, `-1` (or `false`) = OFF.
#[inline(always)]
fn parse_polarity(s: &[u8], i: &mut usize) -> std::result::Result<bool, &'static str> {
    const BAD: &str = "expected a polarity: 1 = ON, 0 or -1 = OFF (or true / false)";
    let j = *i;
    let (v, len) = match at(s, j) {
        b'1' => (true, 1),
        b'0' => (false, 1),
        b'-' if at(s, j + 1) == b'1' => (false, 2),
        b'+' if at(s, j + 1) == b'1' => (true, 2),
        b't' | b'T' if s.len() >= j + 4 && s[j..j + 4].eq_ignore_ascii_case(b"true") => (true, 4),
        b'f' | b'F' if s.len() >= j + 5 && s[j..j + 5].eq_ignore_ascii_case(b"false") => (false, 5),
        _ => return Err(BAD),
    };
    if !is_delim(at(s, j + len)) {
        return Err(BAD);
    }
    *i = j + len;
    Ok(v)
}

/// Skips an unused CSV field (a quoted one may hold commas).
fn skip_field(s: &[u8], j: &mut usize) {
    if at(s, *j) == b'"' {
        *j += 1;
        while *j < s.len() && s[*j] != b'\n' {
            if s[*j] == b'"' {
                if at(s, *j + 1) == b'"' {
                    *j += 2;
                    continue;
                }
                *j += 1;
                break;
            }
            *j += 1;
        }
    }
    while !matches!(at(s, *j), b',' | b'\n' | b'\r') {
        *j += 1;
    }
}

/// One parsed line.
enum Line {
    /// Blank or comment.
    Skip,
    Event(i64, u16, u16, bool),
}

/// Parses one column at `s[*j..]` (after its separator when `sep`) into `ev` (t, x, y, p).
#[inline(always)]
fn column(
    s: &[u8],
    j: &mut usize,
    sep: bool,
    col: Col,
    comma: bool,
    ev: &mut (i64, u16, u16, bool),
) -> std::result::Result<(), &'static str> {
    if sep {
        if comma {
            skip_blanks(s, j);
            if at(s, *j) != b',' {
                return Err(if matches!(at(s, *j), b'\n' | b'\r') {
                    "fewer columns than the header row names"
                } else {
                    "expected ',' between columns"
                });
            }
            *j += 1;
            skip_blanks(s, j);
        } else {
            if !matches!(at(s, *j), b' ' | b'\t') {
                return Err("expected 4 columns `t x y p` separated by spaces");
            }
            skip_blanks(s, j);
        }
    }
    match col {
        Col::T(shift) => {
            ev.0 = parse_scaled(s, j, shift).map_err(|e| {
                if e == "expected a number" {
                    if shift == 6 {
                        "expected a time in seconds"
                    } else {
                        "expected a time in microseconds"
                    }
                } else {
                    e
                }
            })?
        }
        Col::X => ev.1 = parse_coord(s, j, "expected an x coordinate (a non-negative integer)")?,
        Col::Y => ev.2 = parse_coord(s, j, "expected a y coordinate (a non-negative integer)")?,
        Col::P => ev.3 = parse_polarity(s, j)?,
        Col::Skip => skip_field(s, j),
    }
    Ok(())
}

/// Parses the line at `s[*i..]` and moves `*i` past its end. `standard` is `Some(shift)` when the columns
/// are `[T(shift), X, Y, P]`. The error is the problem.
#[inline]
fn parse_line(
    s: &[u8],
    i: &mut usize,
    cols: &[Col],
    standard: Option<i32>,
    comma: bool,
) -> std::result::Result<Line, &'static str> {
    let mut j = *i;
    skip_blanks(s, &mut j);
    match at(s, j) {
        b'\n' => {
            *i = (j + 1).min(s.len());
            return Ok(Line::Skip);
        }
        b'\r' if at(s, j + 1) == b'\n' => {
            *i = (j + 2).min(s.len());
            return Ok(Line::Skip);
        }
        b'#' => {
            while at(s, j) != b'\n' {
                j += 1;
            }
            *i = (j + 1).min(s.len());
            return Ok(Line::Skip);
        }
        _ => {}
    }
    let mut ev = (0i64, 0u16, 0u16, false);
    match standard {
        // The usual `t x y p` order, spelled out so that each column's parser is known at compile time.
        Some(shift) => {
            column(s, &mut j, false, Col::T(shift), comma, &mut ev)?;
            column(s, &mut j, true, Col::X, comma, &mut ev)?;
            column(s, &mut j, true, Col::Y, comma, &mut ev)?;
            column(s, &mut j, true, Col::P, comma, &mut ev)?;
        }
        None => {
            for (k, col) in cols.iter().enumerate() {
                column(s, &mut j, k > 0, *col, comma, &mut ev)?;
            }
        }
    }
    let (t, x, y, p) = ev;
    skip_blanks(s, &mut j);
    if at(s, j) == b'\r' {
        j += 1;
    }
    if at(s, j) != b'\n' {
        return Err(if comma {
            "more columns than the header row names"
        } else {
            "unexpected text after the 4 columns `t x y p`"
        });
    }
    *i = (j + 1).min(s.len());
    Ok(Line::Event(t, x, y, p))
}

/// The line starting at `s[start..]`, shortened for a message.
fn snippet(s: &[u8], start: usize) -> String {
    let start = start.min(s.len());
    let end = s[start..]
        .iter()
        .position(|&b| b == b'\n')
        .map_or(s.len(), |k| start + k);
    let line = String::from_utf8_lossy(&s[start..end]);
    let line = line.trim_end_matches('\r');
    if line.chars().count() > 80 {
        format!("{}…", line.chars().take(80).collect::<String>())
    } else {
        line.to_string()
    }
}

/// A text or CSV event file being read.
pub struct TextSource {
    format: crate::formats::Format,
    path: PathBuf,
    info: StreamInfo,
    lines: LineBuf,
    cols: Vec<Col>,
    comma: bool,
    /// Lines consumed so far (the number of the last one).
    line_no: u64,
    /// Check that events lie on the sensor (off during the geometry scan).
    check: bool,
}

impl TextSource {
    /// Parses up to `max` events into `out`.
    fn parse(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let (w, h) = (self.info.width, self.info.height);
        let standard = match self.cols[..] {
            [Col::T(shift), Col::X, Col::Y, Col::P] => Some(shift),
            _ => None,
        };
        let mut n = 0;
        while n < max {
            if !self.lines.fill(&self.path, self.line_no + 1)? {
                break;
            }
            let s = &self.lines.buf[..self.lines.lines_end];
            let mut i = self.lines.pos;
            while i < s.len() && n < max {
                self.line_no += 1;
                let start = i;
                match parse_line(s, &mut i, &self.cols, standard, self.comma) {
                    Ok(Line::Skip) => {}
                    Ok(Line::Event(t, x, y, p)) => {
                        if self.check && (x as usize >= w || y as usize >= h) {
                            self.lines.pos = i;
                            return Err(off_sensor(
                                &self.path,
                                format!("line {}", self.line_no),
                                x as u64,
                                y as u64,
                                &self.info,
                            ));
                        }
                        out.t.push(t);
                        out.x.push(x);
                        out.y.push(y);
                        out.p.push(p);
                        n += 1;
                    }
                    Err(problem) => {
                        return Err(Error::format(
                            &self.path,
                            format!("line {}", self.line_no),
                            format!("{problem}: `{}`", snippet(s, start)),
                        ))
                    }
                }
            }
            self.lines.pos = i;
        }
        Ok(n)
    }

    /// The geometry: the largest x and y over the whole file (+1), then back to the first event.
    fn scan_geometry(&mut self) -> Result<(usize, usize)> {
        let (off, line) = (self.lines.offset(), self.line_no);
        self.check = false;
        let mut batch = EventBatch::with_capacity(SCAN_BATCH);
        let (mut mx, mut my, mut any) = (0u16, 0u16, false);
        loop {
            batch.clear();
            if self.parse(&mut batch, SCAN_BATCH)? == 0 {
                break;
            }
            any = true;
            mx = mx.max(batch.x.iter().copied().max().unwrap_or(0));
            my = my.max(batch.y.iter().copied().max().unwrap_or(0));
        }
        self.lines.seek(off, &self.path)?;
        self.line_no = line;
        self.check = true;
        // Without events there is no largest pixel: the smallest sensor, 1×1.
        Ok(if any {
            (mx as usize + 1, my as usize + 1)
        } else {
            (1, 1)
        })
    }
}

impl EventSource for TextSource {
    fn format(&self) -> crate::formats::Format {
        self.format
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let before = out.len();
        let r = self.parse(out, max.max(1));
        if r.is_err() {
            // Leave the caller's batch as it was.
            out.t.truncate(before);
            out.x.truncate(before);
            out.y.truncate(before);
            out.p.truncate(before);
        }
        r
    }
}

/// What the leading comment block of a text file said.
#[derive(Default)]
struct TextHeader {
    width: Option<usize>,
    height: Option<usize>,
    cfa: Option<Cfa>,
    sensor_name: Option<String>,
    theta_on: Option<f64>,
    theta_off: Option<f64>,
    /// `Some(tool)` when the first line is the one [`TextSink`] writes.
    ours: Option<String>,
    /// Every other `key: value` line, in order.
    other: Vec<(String, String)>,
    v2e: bool,
}

impl TextHeader {
    /// Takes in one comment line (`text` is what follows the `#`).
    fn line(&mut self, path: &Path, line_no: u64, text: &str) -> Result<()> {
        let text = text.trim();
        if line_no == 1 && text.starts_with("!events.txt") {
            self.v2e = true;
            return Ok(());
        }
        if text.contains("created by v2e") {
            self.v2e = true;
        }
        let Some((key, value)) = text.split_once(':') else {
            return Ok(());
        };
        let (key, value) = (key.trim(), value.trim());
        let bad = |what: &str| {
            Error::format(
                path,
                format!("line {line_no}"),
                format!("header `{key}: {value}`: {what}"),
            )
        };
        let size = |v: &str| -> Result<usize> {
            v.parse::<usize>()
                .ok()
                .filter(|n| (1..=MAX_SENSOR_SIDE).contains(n))
                .ok_or_else(|| bad(&format!("expected a sensor size from 1 to {MAX_SENSOR_SIDE}")))
        };
        let theta = |v: &str| -> Result<f64> {
            v.parse::<f64>()
                .ok()
                .filter(|t| t.is_finite())
                .ok_or_else(|| bad("expected a number"))
        };
        if self.ours.is_none() && (key == "events" || key.ends_with(" events")) && value.starts_with("t x y p") {
            self.ours = Some(key.strip_suffix("events").unwrap_or("").trim().to_string());
            return Ok(());
        }
        match key {
            "width" => self.width = Some(size(value)?),
            "height" => self.height = Some(size(value)?),
            "cfa" => self.cfa = Some(Cfa::parse(value).map_err(|e| bad(&e.to_string()))?),
            "sensor" => self.sensor_name = Some(value.to_string()),
            "theta_on" => self.theta_on = Some(theta(value)?),
            "theta_off" => self.theta_off = Some(theta(value)?),
            _ => self.other.push((key.to_string(), value.to_string())),
        }
        Ok(())
    }
}

/// Opens a text event file (`t x y p` per line, t in seconds) over `input`.
pub fn open_text(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let mut src = start(
        input,
        Format::Txt,
        vec![Col::T(6), Col::X, Col::Y, Col::P],
        false,
        &opts.limits,
    )?;
    // The leading comment block is the header.
    let mut hdr = TextHeader::default();
    loop {
        if !src.lines.fill(&src.path, src.line_no + 1)? {
            break;
        }
        let s = &src.lines.buf[..src.lines.lines_end];
        let mut j = src.lines.pos;
        skip_blanks(s, &mut j);
        let first = at(s, j);
        if first != b'#' && first != b'\n' && !(first == b'\r' && at(s, j + 1) == b'\n') {
            break;
        }
        src.line_no += 1;
        let end = s[j..].iter().position(|&b| b == b'\n').map_or(s.len(), |k| j + k);
        if first == b'#' {
            let text = String::from_utf8_lossy(&s[j + 1..end]).into_owned();
            hdr.line(&src.path, src.line_no, text.trim_end_matches('\r'))?;
        }
        src.lines.pos = (end + 1).min(s.len());
    }
    let mut info = StreamInfo::mono(0, 0);
    info.tool = match (&hdr.ours, hdr.v2e) {
        (Some(tool), _) => tool.clone(),
        (None, true) => "v2e".to_string(),
        (None, false) => String::new(),
    };
    if let Some(c) = &hdr.cfa {
        info.cfa = c.clone();
    }
    info.sensor_name = hdr.sensor_name.clone().unwrap_or_default();
    info.theta_on = hdr.theta_on.unwrap_or(0.0);
    info.theta_off = hdr.theta_off.unwrap_or(0.0);
    if hdr.ours.is_some() {
        info.params = std::mem::take(&mut hdr.other);
    }
    let header_size = hdr.width.zip(hdr.height);
    finish_open(src, info, header_size, hdr.cfa.is_some(), opts)
}

/// Opens a CSV event file with a header row naming its columns over `input`.
pub fn open_csv(input: Input, opts: &SourceOptions) -> Result<Box<dyn EventSource>> {
    let mut src = start(input, Format::Csv, Vec::new(), true, &opts.limits)?;
    // The first line that is neither blank nor a `#` comment is the header row.
    let (mut width, mut height) = (None, None);
    loop {
        if !src.lines.fill(&src.path, src.line_no + 1)? {
            return Err(Error::format(
                &src.path,
                format!("line {}", src.line_no + 1),
                "empty CSV file: expected a header row naming the columns (e.g. `t,x,y,p`)",
            ));
        }
        let s = &src.lines.buf[..src.lines.lines_end];
        let mut j = src.lines.pos;
        skip_blanks(s, &mut j);
        src.line_no += 1;
        let end = s[j..].iter().position(|&b| b == b'\n').map_or(s.len(), |k| j + k);
        src.lines.pos = (end + 1).min(s.len());
        let first = at(s, j);
        if first == b'#' || first == b'\n' || (first == b'\r' && j + 1 == end) {
            continue;
        }
        let row = String::from_utf8_lossy(&s[j..end]).trim_end_matches('\r').to_string();
        let place = format!("line {}", src.line_no);
        let bad = |problem: String| Error::format(&src.path, &place, problem);
        let mut seen = [false; 4];
        for name in row.split(',') {
            let name = name.trim().trim_matches('"').trim().to_ascii_lowercase();
            let (base, size) = match name.split_once('@') {
                Some((b, s)) => (b.to_string(), Some(s.to_string())),
                None => (name.clone(), None),
            };
            let col = match base.as_str() {
                "t" | "timestamp" | "t_us" => Col::T(0),
                "t_s" => Col::T(6),
                "x" => Col::X,
                "y" => Col::Y,
                "p" | "polarity" | "on" => Col::P,
                _ => Col::Skip,
            };
            let k = match col {
                Col::T(_) => 0,
                Col::X => 1,
                Col::Y => 2,
                Col::P => 3,
                Col::Skip => {
                    src.cols.push(col);
                    continue;
                }
            };
            if seen[k] {
                return Err(bad(format!("header row `{row}` names column `{base}` twice")));
            }
            seen[k] = true;
            if let Some(sz) = size {
                // faery writes `x@W,y@H`: the sensor size.
                let v = sz
                    .parse::<usize>()
                    .ok()
                    .filter(|n| (1..=MAX_SENSOR_SIDE).contains(n))
                    .ok_or_else(|| {
                        bad(format!(
                            "header row `{row}`: `{name}` has a bad sensor size (sides from 1 to {MAX_SENSOR_SIDE})"
                        ))
                    })?;
                match col {
                    Col::X => width = Some(v),
                    Col::Y => height = Some(v),
                    _ => return Err(bad(format!("header row `{row}`: `{name}` cannot carry a size"))),
                }
            }
            src.cols.push(col);
        }
        if seen != [true; 4] {
            return Err(bad(format!(
                "expected a header row naming the columns t (or t_s, timestamp, t_us), x, y and p (or polarity, \
                 on), found `{row}`"
            )));
        }
        break;
    }
    let mut info = StreamInfo::mono(0, 0);
    info.tool = String::new();
    finish_open(src, info, width.zip(height), false, opts)
}

fn start(mut input: Input, format: Format, cols: Vec<Col>, comma: bool, limits: &Limits) -> Result<TextSource> {
    input.reader.seek(SeekFrom::Start(0)).at(&input.path)?;
    let lines = LineBuf::new(input.reader, 0, limits, &input.path)?;
    let mut src = TextSource {
        format,
        path: input.path,
        info: StreamInfo::mono(0, 0),
        lines,
        cols,
        comma,
        line_no: 0,
        check: true,
    };
    // A UTF-8 byte order mark (spreadsheet programs write one) is not part of the first line.
    if src.lines.fill(&src.path, 1)? && src.lines.buf[..src.lines.lines_end].starts_with(b"\xEF\xBB\xBF") {
        src.lines.pos = 3;
    }
    Ok(src)
}

/// Sets the geometry (header, else options, else a scan) and the overrides.
fn finish_open(
    mut src: TextSource,
    mut info: StreamInfo,
    header_size: Option<(usize, usize)>,
    header_has_cfa: bool,
    opts: &SourceOptions,
) -> Result<Box<dyn EventSource>> {
    let (w, h) = match (header_size, opts.sensor_size) {
        (_, Some(s)) | (Some(s), None) => s,
        (None, None) => src.scan_geometry()?,
    };
    info.width = w;
    info.height = h;
    src.info = apply_overrides(info, opts, header_has_cfa);
    Ok(Box::new(src))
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
        let mut s = Box::new(TextSink::create(&path, &info, &Outputs::default()).unwrap());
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

    use crate::formats::{create_sink, open_input, read_all, Input, SinkOptions, SourceOptions};
    use proptest::prelude::*;

    fn read_str(name: &str, text: &str, size: Option<(usize, usize)>) -> Result<(StreamInfo, EventBatch)> {
        let opts = SourceOptions {
            sensor_size: size,
            format: Some(if name.ends_with(".csv") {
                Format::Csv
            } else {
                Format::Txt
            }),
            ..Default::default()
        };
        let mut s = open_input(Input::from_bytes(name, text.as_bytes().to_vec()), &opts)?;
        let b = read_all(s.as_mut())?;
        Ok((s.info().clone(), b))
    }

    use crate::event::batch_of as batch;

    #[test]
    fn reads_ecd_text_without_header() {
        // ECD events.txt: 9 decimals, no header; geometry from the largest x and y.
        let text = "0.000000000 33 39 1\n0.000011001 158 145 1\n0.000050500 88 143 0\n1.999999499 239 0 0\n";
        let (info, b) = read_str("events.txt", text, None).unwrap();
        assert_eq!(
            b,
            batch(&[
                (0, 33, 39, true),
                (11, 158, 145, true),
                (51, 88, 143, false),
                (1_999_999, 239, 0, false)
            ])
        );
        assert_eq!((info.width, info.height), (240, 146));
        assert!(info.cfa.is_mono());
        assert_eq!(info.tool, "");
        // With a sensor size given, no scan and that size.
        let (info, _) = read_str("events.txt", text, Some((240, 180))).unwrap();
        assert_eq!((info.width, info.height), (240, 180));
    }

    #[test]
    fn reads_v2e_text_with_scientific_times() {
        // What v2e writes: a `#!events.txt` line, comments, Python float reprs, p 0/1.
        let text = "#!events.txt\n# This is a text DVS created by v2e (see https://github.com/SensorsINI/v2e)\n\
                    # Format is time (float s), x, y, polarity (0=off, 1=on)\n# Creation time: 01:02PM May 01 2024\n\
                    0.0 1 2 1\n1e-06 3 4 0\n3.0000000000000004e-06 5 6 1\n1.5e-05 0 0 0\n12 7 1 1\n";
        let (info, b) = read_str("v2e.txt", text, None).unwrap();
        assert_eq!(
            b,
            batch(&[
                (0, 1, 2, true),
                (1, 3, 4, false),
                (3, 5, 6, true),
                (15, 0, 0, false),
                (12_000_000, 7, 1, true)
            ])
        );
        assert_eq!(info.tool, "v2e");
        assert!(info.params.is_empty(), "comments of other tools are not our parameters");
    }

    #[test]
    fn rounding_signs_separators_and_comments() {
        let text = "# a comment\n\n  0.0000005\t1  1  -1\r\n0.00000049 1 1 +1\n# mid-file comment\n\
                    -0.0000015 1 1 0 \n.5 1 1 1\n2. 1 1 1\n1E-3 1 1 0\n9223372036854.775807 1 1 1\n";
        let (_, b) = read_str("r.txt", text, Some((2, 2))).unwrap();
        assert_eq!(
            b.t,
            vec![1, 0, -2, 500_000, 2_000_000, 1_000, i64::MAX],
            "nearest µs, ties away from zero, exact decimal arithmetic"
        );
        assert_eq!(b.p, vec![false, true, false, true, true, false, true]);
    }

    #[test]
    fn errors_name_the_line() {
        let cases = [
            ("0.1 1 2 1\n0.2 1 2\n", "line 2", "expected 4 columns"),
            ("0.1 1 2 1\n\n# c\nabc 1 2 1\n", "line 4", "expected a time in seconds"),
            ("0.1 1 2 1 9\n", "line 1", "unexpected text after"),
            ("0.1 1 2 2\n", "line 1", "expected a polarity"),
            ("0.1 -1 2 1\n", "line 1", "expected an x coordinate"),
            ("0.1 1 70000 1\n", "line 1", "larger than 65535"),
            ("0.1 1 2.5 1\n", "line 1", "expected a y coordinate"),
            ("1e30 1 2 1\n", "line 1", "out of range"),
            ("0.1 1 2 1\n0.2 3 3 1\n", "line 2", "outside the 3x3 sensor"),
            ("# width: 0\n0.1 1 2 1\n", "line 1", "sensor size"),
            ("# cfa: XYZ\n0.1 1 2 1\n", "line 1", "cfa"),
        ];
        for (text, line, want) in cases {
            let size = if want.contains("sensor") && !want.contains("size") {
                Some((3, 3))
            } else {
                None
            };
            let e = read_str("bad.txt", text, size).unwrap_err().to_string();
            assert!(
                e.contains("bad.txt") && e.contains(line) && e.contains(want),
                "{text:?}: {e}"
            );
        }
        // A line longer than the window is an error, not an unbounded buffer.
        let long = format!("0.1 1 2 1\n{}\n", "9".repeat(3 << 20));
        let e = read_str("long.txt", &long, None).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("longer than"), "{e}");
        // The last line may lack its newline; if it is cut short it is an error.
        assert_eq!(read_str("n.txt", "0.1 1 2 1", None).unwrap().1.len(), 1);
        let e = read_str("n.txt", "0.1 1 2 1\n0.2 1", None).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
    }

    #[test]
    fn our_header_restores_stream_info() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("h.txt");
        let mut info = StreamInfo::new(346, 260, Cfa::parse("RG/BW").unwrap());
        info.sensor_name = "davis346-color".into();
        info.theta_on = 0.2;
        info.theta_off = 0.30000000000000004;
        info.params = vec![
            ("seed".into(), "3".into()),
            ("input".into(), "stimulus:rainbow: x".into()),
        ];
        let b = batch(&[(0, 345, 259, true), (1_000_001, 0, 0, false)]);
        let mut s = create_sink(&path, &SinkOptions::default(), &info).unwrap();
        s.write_batch(&b).unwrap();
        s.finish().unwrap();
        let mut src = crate::formats::open_source(&path, &SourceOptions::default()).unwrap();
        assert_eq!(src.format(), "txt");
        assert_eq!(src.info(), &info);
        assert_eq!(read_all(src.as_mut()).unwrap(), b);
        // --sensor-size overrides the header's size; a CFA option does not override the header's CFA.
        let opts = SourceOptions {
            sensor_size: Some((400, 300)),
            cfa: Some(Cfa::mono()),
            ..Default::default()
        };
        let src = crate::formats::open_source(&path, &opts).unwrap();
        assert_eq!((src.info().width, src.info().height), (400, 300));
        assert_eq!(src.info().cfa, info.cfa);
    }

    #[test]
    fn csv_columns_in_any_order_and_faery_sizes() {
        // faery's CSV: `t,x@W,y@H,on`, t in µs.
        let (info, b) = read_str("f.csv", "t,x@10,y@8,on\n0,1,0,1\n5,2,1,0\n1234567,9,7,1\n", None).unwrap();
        assert_eq!(
            read_str("bom.csv", "\u{feff}t,x,y,p\r\n0,1,0,1\r\n", None)
                .unwrap()
                .1
                .len(),
            1
        );
        assert_eq!(
            read_str("bom.txt", "\u{feff}# width: 3\n# height: 3\n0 1 0 1\n", None)
                .unwrap()
                .0
                .width,
            3
        );
        assert_eq!(b, batch(&[(0, 1, 0, true), (5, 2, 1, false), (1_234_567, 9, 7, true)]));
        assert_eq!((info.width, info.height), (10, 8));
        // Other orders, names, an ignored quoted column, seconds, true/false, spaces.
        let text = "# note\nPolarity, \"label\", y ,t_s,x\ntrue,\"a,b\",3,0.5,4\nFALSE,c, 2 , 1.25e-3 , 0\n";
        let (info, b) = read_str("o.csv", text, None).unwrap();
        assert_eq!(b, batch(&[(500_000, 4, 3, true), (1_250, 0, 2, false)]));
        assert_eq!((info.width, info.height), (5, 4));
        for (text, want) in [
            ("x,y,p\n1,2,1\n", "expected a header row"),
            ("t,x,y,p,t_us\n", "twice"),
            ("1,2,3,1\n", "expected a header row"),
            ("", "empty CSV"),
            ("t,x,y,p\n1,2,3\n", "line 2: fewer columns"),
            ("t,x,y,p\n1,2,3,1,5\n", "line 2: more columns"),
            ("t,x,y,p\n1;2;3;1\n", "line 2"),
        ] {
            let e = read_str("bad.csv", text, None).unwrap_err().to_string();
            assert!(e.contains("bad.csv") && e.contains(want), "{text:?}: {e}");
        }
    }

    #[test]
    fn csv_writer_writes_plain_microsecond_rows() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e.csv");
        let mut s = create_csv(&path, &StreamInfo::mono(4, 4), &Outputs::default()).unwrap();
        s.write_batch(&batch(&[(-5, 1, 2, true), (1 << 40, 3, 0, false)]))
            .unwrap();
        assert!(!path.exists());
        s.finish().unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "t,x,y,p\n-5,1,2,1\n1099511627776,3,0,0\n"
        );
    }

    #[test]
    fn small_batches_and_rescan_restart() {
        let mut text = String::from("# only a comment\n");
        for i in 0..500 {
            text.push_str(&format!(
                "{}.{:06} {} {} {}\n",
                i / 7,
                i % 1_000_000,
                i % 13,
                i % 11,
                i % 2
            ));
        }
        let opts = SourceOptions {
            format: Some("txt".parse().unwrap()),
            ..Default::default()
        };
        let mut s = open_input(Input::from_bytes("s.txt", text.clone().into_bytes()), &opts).unwrap();
        assert_eq!((s.info().width, s.info().height), (13, 11));
        let all = crate::formats::test_support::read_in_batches(s.as_mut(), 3);
        assert_eq!(all.len(), 500);
        assert_eq!((all.t[8], all.x[8], all.y[8], all.p[8]), (1_000_008, 8, 8, false));
    }

    fn events() -> impl Strategy<Value = (usize, usize, EventBatch)> {
        (1usize..=65_535, 1usize..=65_535, 0usize..200).prop_flat_map(|(w, h, n)| {
            let ev = (
                prop_oneof![any::<i64>(), -10_000_000i64..10_000_000],
                0..=(w - 1) as u16,
                0..=(h - 1) as u16,
                any::<bool>(),
                any::<bool>(),
            );
            (Just(w), Just(h), proptest::collection::vec(ev, n)).prop_map(|(w, h, v)| {
                let mut b = EventBatch::default();
                for (t, x, y, p, edge) in v {
                    let (x, y) = if edge { ((w - 1) as u16, (h - 1) as u16) } else { (x, y) };
                    b.t.push(t);
                    b.x.push(x);
                    b.y.push(y);
                    b.p.push(p);
                }
                b.t.sort();
                (w, h, b)
            })
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        #[test]
        fn text_and_csv_round_trip_exactly((w, h, b) in events()) {
            let dir = tempfile::tempdir().unwrap();
            let info = StreamInfo::new(w, h, Cfa::parse("RG/GB").unwrap());
            for name in ["r.txt", "r.csv"] {
                let p = dir.path().join(name);
                let mut s = create_sink(&p, &SinkOptions::default(), &info).unwrap();
                s.write_batch(&b).unwrap();
                s.finish().unwrap();
                let opts = SourceOptions { sensor_size: name.ends_with("csv").then_some((w, h)), ..Default::default() };
                let mut src = crate::formats::open_source(&p, &opts).unwrap();
                prop_assert_eq!(&read_all(src.as_mut()).unwrap(), &b);
                prop_assert_eq!((src.info().width, src.info().height), (w, h));
                if name.ends_with("txt") {
                    prop_assert_eq!(src.info(), &info);
                }
            }
        }

        #[test]
        fn any_text_parses_or_errors(bytes in proptest::collection::vec(
            prop_oneof![Just(b' '), Just(b'\n'), Just(b'#'), Just(b'.'), Just(b'-'), Just(b','), Just(b'e'), b'0'..=b'9', any::<u8>()],
            0..400,
        ), csv in any::<bool>()) {
            let opts = SourceOptions { format: Some(if csv { Format::Csv } else { Format::Txt }), ..Default::default() };
            let mut head = if csv { b"t,x,y,p\n".to_vec() } else { Vec::new() };
            head.extend_from_slice(&bytes);
            if let Ok(mut s) = open_input(Input::from_bytes("g", head), &opts) {
                let _ = read_all(s.as_mut());
            }
        }

        #[test]
        fn seconds_parse_like_exact_decimals(us in any::<i64>(), extra in 0u32..4) {
            // t written with 6 decimals plus trailing zeros parses back to the same µs.
            let mut b = Vec::new();
            push_seconds(&mut b, us);
            b.extend(std::iter::repeat_n(b'0', extra as usize));
            b.push(b' ');
            let mut i = 0;
            prop_assert_eq!(parse_scaled(&b, &mut i, 6), Ok(us));
        }
    }

    /// Digit by digit with u128 arithmetic: the reference for [`parse_scaled`]'s word-at-a-time digits.
    fn reference(int: &str, frac: &str, shift: i32) -> Option<i64> {
        let digits = format!("{int}{frac}");
        let m: u128 = digits.parse().ok()?;
        let k = shift - frac.len() as i32;
        let v = if k >= 0 {
            m.checked_mul(10u128.checked_pow(k as u32)?)?
        } else {
            let p = 10u128.pow((-k) as u32);
            let (q, r) = (m / p, m % p);
            if r >= p - r {
                q + 1
            } else {
                q
            }
        };
        i64::try_from(v).ok()
    }

    proptest! {
        #[test]
        fn long_numbers_round_like_exact_ones(int in "[1-9][0-9]{11,12}", frac in "[0-9]{6,12}") {
            let text = format!("{int}.{frac} ");
            let mut i = 0;
            prop_assert_eq!(parse_scaled(text.as_bytes(), &mut i, 6).ok(), reference(&int, &frac, 6), "{:?}", text);
        }

        #[test]
        fn word_digits_match_digit_by_digit(int in "[0-9]{0,13}", frac in "[0-9]{0,9}", tail in "[ ,\n]{0,9}", csv in any::<bool>()) {
            prop_assume!(!int.is_empty() || !frac.is_empty());
            let shift = if csv { 0 } else { 6 };
            let text = if frac.is_empty() { format!("{int}{tail}") } else { format!("{int}.{frac}{tail}") };
            let mut i = 0;
            let got = parse_scaled(text.as_bytes(), &mut i, shift).ok();
            prop_assert_eq!(got, reference(&int, &frac, shift), "{:?}", text);
            let mut i = 0;
            let coord = parse_coord(format!("{int}{tail}").as_bytes(), &mut i, "x").ok();
            let want = int.parse::<u64>().ok().filter(|&v| v <= 65_535).map(|v| v as u16);
            prop_assert_eq!(coord, want, "{:?}", int);
        }
    }

    #[test]
    fn digit_chunks() {
        assert_eq!(digit_chunk(b"12345678", 0), Some((8, 12_345_678)));
        assert_eq!(digit_chunk(b"1700000000.1", 0), Some((8, 17_000_000)));
        assert_eq!(digit_chunk(b"00.12345 1", 0), Some((2, 0)));
        assert_eq!(digit_chunk(b"123456 1 2 3", 0), Some((6, 123_456)));
        assert_eq!(digit_chunk(b"9\xff9999999", 0), Some((1, 9)));
        assert_eq!(digit_chunk(b"/:123456", 0), Some((0, 0)));
        assert_eq!(digit_chunk(b"1234567", 0), None);
        let mut i = 0;
        assert_eq!(
            parse_scaled(b"1234567890123.4567895 ", &mut i, 6),
            Ok(1_234_567_890_123_456_790)
        );
    }
}
