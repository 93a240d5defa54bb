//! rosbag2's SQLite store (`.db3`): a read-only walk of two SQLite tables.
//!
//! rosbag2 keeps `topics (id INTEGER PRIMARY KEY, name TEXT, type TEXT, serialization_format TEXT, …)`
//! and `messages (id INTEGER PRIMARY KEY, topic_id INTEGER, timestamp INTEGER, data BLOB)`. Reading them
//! needs only a small part of SQLite's file format (sqlite.org/fileformat2.html): the 100-byte header
//! (page size, reserved bytes per page), the schema table on page 1, table B-trees (interior pages `0x05`,
//! leaf pages `0x0D`, cells with varint payload sizes and row ids), records (a varint header of serial
//! types, then the values) and overflow page chains for payloads larger than a page. That is what this
//! file does, walking the `messages` B-tree in row-id order (the order rosbag2 wrote them) with one page
//! per level in memory and one message assembled at a time, every page number and size checked.
//!
//! Why our own: the only well-kept Rust access to SQLite files is `rusqlite`, a binding to the C library
//! (compiled from its `bundled` amalgamation: 9 MB of C in the build), which reads only from a file path,
//! so the readers' in-memory inputs (tests, the fuzzer) would need temporary files, and whose allocations
//! could not be reserved from [`crate::limits::Limits`]. A pure-Rust reader of the needed subset is about
//! 350 lines. Not read: a write-ahead log (`-wal` file) that was never checkpointed (rosbag2 checkpoints
//! on close), and rows deleted but not vacuumed (never in a recording).

use super::msgs::Ser;
use super::{Container, Held, Topic};
use crate::error::{Error, Result};
use crate::formats::Input;
use std::io::{Read, Seek, SeekFrom};
use std::path::PathBuf;

/// The first bytes of a SQLite file.
pub const MAGIC: &[u8] = b"SQLite format 3\0";
/// Deepest B-tree walked (a real one of a few GB has 4 or 5 levels).
const MAX_DEPTH: usize = 40;

/// A value of a record column.
#[derive(Clone, Debug, PartialEq)]
enum Value {
    Null,
    Int(i64),
    /// Text or blob: the range in the payload.
    Bytes(std::ops::Range<usize>),
    Other,
}

/// Reads a SQLite varint at `b[i..]`: (value, bytes used).
fn varint(b: &[u8], i: usize) -> Option<(u64, usize)> {
    let mut v = 0u64;
    for k in 0..9 {
        let c = *b.get(i + k)?;
        if k == 8 {
            return Some(((v << 8) | c as u64, 9));
        }
        v = (v << 7) | (c & 0x7F) as u64;
        if c & 0x80 == 0 {
            return Some((v, k + 1));
        }
    }
    None
}

/// Parses a record's columns (values as ranges into `p`); columns past the payload's end are an error.
fn record(p: &[u8]) -> std::result::Result<Vec<Value>, String> {
    record_of(p, false)
}

/// Parses the columns of the local part of a record (its first bytes): columns past them are
/// [`Value::Other`].
fn record_prefix(p: &[u8]) -> std::result::Result<Vec<Value>, String> {
    record_of(p, true)
}

fn record_of(p: &[u8], partial: bool) -> std::result::Result<Vec<Value>, String> {
    let (hl, n) = varint(p, 0).ok_or("a record header cut off")?;
    let hl = hl as usize;
    if hl > p.len() || hl < n {
        return Err(format!("a record header of {hl} bytes in a {}-byte record", p.len()));
    }
    let mut i = n;
    let mut at = hl;
    let mut v = Vec::new();
    while i < hl {
        let (t, k) = varint(&p[..hl], i).ok_or("a serial type cut off")?;
        i += k;
        let (size, val): (usize, Option<Value>) = match t {
            0 => (0, Some(Value::Null)),
            1 => (1, None),
            2 => (2, None),
            3 => (3, None),
            4 => (4, None),
            5 => (6, None),
            6 => (8, None),
            7 => (8, Some(Value::Other)),
            8 => (0, Some(Value::Int(0))),
            9 => (0, Some(Value::Int(1))),
            10 | 11 => return Err(format!("reserved serial type {t}")),
            t => (((t - 12) / 2) as usize, Some(Value::Bytes(0..0))),
        };
        if size > p.len() - at.min(p.len()) {
            if partial {
                at = p.len();
                v.push(Value::Other);
                continue;
            }
            return Err(format!(
                "column {} of {size} bytes runs past the record's {} bytes",
                v.len(),
                p.len()
            ));
        }
        let val = match val {
            Some(Value::Bytes(_)) => Value::Bytes(at..at + size),
            Some(x) => x,
            None => {
                let mut x = 0i64;
                for &c in &p[at..at + size] {
                    x = (x << 8) | c as i64;
                }
                let shift = 64 - 8 * size as u32;
                Value::Int((x << shift) >> shift)
            }
        };
        at += size;
        v.push(val);
    }
    Ok(v)
}

/// The column names of a `CREATE TABLE` statement, in order.
fn columns(sql: &str) -> Vec<String> {
    let (Some(a), Some(b)) = (sql.find('('), sql.rfind(')')) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut depth = 0;
    let mut cur = String::new();
    for c in sql[a + 1..b.max(a + 1)].chars() {
        match c {
            '(' => depth += 1,
            ')' => depth -= 1,
            ',' if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur);
    out.iter()
        .filter_map(|d| d.split_whitespace().next())
        .map(|n| {
            n.trim_matches(|c| c == '"' || c == '`' || c == '[' || c == ']')
                .to_ascii_lowercase()
        })
        .filter(|n| !matches!(n.as_str(), "primary" | "unique" | "foreign" | "constraint" | "check"))
        .collect()
}

/// One level of a B-tree walk: the page and the next cell (for an interior page, `cells` means the
/// right-most child).
struct Level {
    page: Vec<u8>,
    /// Page number, for messages.
    no: u32,
    next: usize,
}

/// Reads a rosbag2 SQLite file.
pub struct Rosbag2Reader {
    input: Input,
    path: PathBuf,
    page_size: usize,
    usable: usize,
    pages: u32,
    topics: Vec<Topic>,
    /// rosbag2 topic id per topic.
    ids: Vec<i64>,
    messages_root: u32,
    /// Column indexes of topic_id, timestamp and data in `messages`.
    cols: (usize, usize, usize),
    stack: Vec<Level>,
    /// Pages read by the current walk: at most the file's pages in a well-formed tree.
    visited: u64,
    msg: Vec<u8>,
    msg_held: Held,
    data: std::ops::Range<usize>,
    place: String,
}

impl Rosbag2Reader {
    /// Reads the header, the schema and the `topics` table, and counts the messages per topic.
    pub fn open(mut input: Input, limits: &crate::limits::Limits) -> Result<Rosbag2Reader> {
        let path = input.path.clone();
        let mut h = [0u8; 100];
        input.reader.read_exact(&mut h).map_err(|e| eof(&path, 0, e))?;
        if &h[..16] != MAGIC {
            return Err(Error::format(&path, "byte 0", "not a SQLite file"));
        }
        let ps = u16::from_be_bytes([h[16], h[17]]) as usize;
        let page_size = if ps == 1 { 65536 } else { ps };
        if !page_size.is_power_of_two() || !(512..=65536).contains(&page_size) {
            return Err(Error::format(&path, "byte 16", format!("page size {page_size}")));
        }
        let usable = page_size - h[20] as usize;
        if usable < 480 {
            return Err(Error::format(
                &path,
                "byte 20",
                format!("{} reserved bytes per page", h[20]),
            ));
        }
        if u32::from_be_bytes([h[56], h[57], h[58], h[59]]) > 1 {
            return Err(Error::format(&path, "byte 56", "text is not UTF-8"));
        }
        let pages = (input.len / page_size as u64).min(u32::MAX as u64) as u32;
        let mut r = Rosbag2Reader {
            input,
            path: path.clone(),
            page_size,
            usable,
            pages,
            topics: Vec::new(),
            ids: Vec::new(),
            messages_root: 0,
            cols: (1, 2, 3),
            stack: Vec::new(),
            visited: 0,
            msg: Vec::new(),
            msg_held: Held::new(limits),
            data: 0..0,
            place: String::new(),
        };
        // The schema: (type, name, tbl_name, rootpage, sql).
        let mut tables: Vec<(String, u32, String)> = Vec::new();
        r.walk_all(1, |r, _, payload| {
            let v = record(payload).map_err(|p| r.err("the schema table", p))?;
            let text = |i: usize| match v.get(i) {
                Some(Value::Bytes(b)) => String::from_utf8_lossy(&payload[b.clone()]).into_owned(),
                _ => String::new(),
            };
            if text(0) == "table" {
                let root = match v.get(3) {
                    Some(Value::Int(n)) => *n as u32,
                    _ => 0,
                };
                tables.push((text(1), root, text(4)));
            }
            Ok(true)
        })?;
        let find = |name: &str| tables.iter().find(|t| t.0 == name).cloned();
        let (Some(topics), Some(messages)) = (find("topics"), find("messages")) else {
            return Err(Error::format(
                &path,
                "schema",
                "no 'topics' and 'messages' tables: a SQLite file, but not a rosbag2 recording",
            ));
        };
        let tcols = columns(&topics.2);
        let col = |cols: &[String], n: &str, what: &str| {
            cols.iter()
                .position(|c| c == n)
                .ok_or_else(|| Error::format(&path, format!("table {what}"), format!("no column '{n}'")))
        };
        let (tid, tname, ttype, tser) = (
            col(&tcols, "id", "topics")?,
            col(&tcols, "name", "topics")?,
            col(&tcols, "type", "topics")?,
            col(&tcols, "serialization_format", "topics")?,
        );
        let mcols = columns(&messages.2);
        r.cols = (
            col(&mcols, "topic_id", "messages")?,
            col(&mcols, "timestamp", "messages")?,
            col(&mcols, "data", "messages")?,
        );
        let mut found = Vec::new();
        r.walk_all(topics.1, |r, rowid, payload| {
            let v = record(payload).map_err(|p| r.err("the topics table", p))?;
            let text = |i: usize| match v.get(i) {
                Some(Value::Bytes(b)) => String::from_utf8_lossy(&payload[b.clone()]).into_owned(),
                _ => String::new(),
            };
            let id = match v.get(tid) {
                Some(Value::Int(n)) => *n,
                _ => rowid, // INTEGER PRIMARY KEY: the row id, stored as NULL
            };
            found.push((id, text(tname), text(ttype), text(tser)));
            Ok(true)
        })?;
        for (id, name, ty, ser) in found {
            let (ser, ty) = match ser.as_str() {
                "cdr" => (Ser::Cdr, ty),
                "ros1" => (Ser::Ros1, ty),
                other => (Ser::Cdr, format!("{ty} (serialization '{other}', not read)")),
            };
            r.ids.push(id);
            r.topics.push(Topic {
                name,
                msg_type: ty,
                ser,
                definition: String::new(),
                count: 0,
                meta: Vec::new(),
            });
        }
        r.messages_root = messages.1;
        // Count the messages per topic (leaf pages only; no overflow page is read).
        let tcol = r.cols.0;
        let mut counts = vec![0u64; r.topics.len()];
        let ids = r.ids.clone();
        r.walk_all(messages.1, |r, _, payload| {
            let v = record_prefix(payload).map_err(|p| r.err("the messages table", p))?;
            if let Some(Value::Int(t)) = v.get(tcol) {
                if let Some(i) = ids.iter().position(|x| x == t) {
                    counts[i] += 1;
                }
            }
            Ok(true)
        })?;
        for (t, c) in r.topics.iter_mut().zip(counts) {
            t.count = c;
        }
        r.stack.clear();
        r.visited = 0;
        let root = r.page(r.messages_root)?;
        r.stack.push(Level {
            page: root,
            no: r.messages_root,
            next: 0,
        });
        Ok(r)
    }

    fn err(&self, place: &str, problem: impl Into<String>) -> Error {
        Error::format(&self.path, place, problem)
    }

    /// Reads page `no` (1-based).
    fn page(&mut self, no: u32) -> Result<Vec<u8>> {
        if no == 0 || no > self.pages {
            return Err(self.err("B-tree", format!("page {no}, outside the file's {} pages", self.pages)));
        }
        let mut p = vec![0u8; self.page_size];
        let at = (no as u64 - 1) * self.page_size as u64;
        self.input
            .reader
            .seek(SeekFrom::Start(at))
            .map_err(|e| Error::io(&self.path, e))?;
        self.input
            .reader
            .read_exact(&mut p)
            .map_err(|e| eof(&self.path, at, e))?;
        Ok(p)
    }

    /// The page header of `page` (page 1's starts at byte 100): (type, cells, header length).
    fn header(&self, page: &[u8], no: u32) -> Result<(u8, usize, usize)> {
        let o = if no == 1 { 100 } else { 0 };
        let t = page[o];
        let cells = u16::from_be_bytes([page[o + 3], page[o + 4]]) as usize;
        let hl = match t {
            0x0D => 8,
            0x05 => 12,
            _ => {
                return Err(self.err(
                    &format!("page {no}"),
                    format!("page type {t:#04x} is not a table B-tree page"),
                ))
            }
        };
        if o + hl + 2 * cells > self.usable {
            return Err(self.err(&format!("page {no}"), format!("{cells} cells do not fit in the page")));
        }
        Ok((t, cells, o + hl))
    }

    fn cell_at(&self, page: &[u8], no: u32, hl: usize, i: usize) -> Result<usize> {
        let c = u16::from_be_bytes([page[hl + 2 * i], page[hl + 2 * i + 1]]) as usize;
        if c >= self.usable {
            return Err(self.err(&format!("page {no}"), format!("cell {i} at byte {c}, past the page")));
        }
        Ok(c)
    }

    /// The next leaf cell of the walk in `stack`: (page number, its leaf page, cell offset); None at the end.
    fn step(&mut self) -> Result<Option<(u32, usize)>> {
        loop {
            let Some(top) = self.stack.last() else {
                return Ok(None);
            };
            let (t, cells, hl) = self.header(&top.page, top.no)?;
            let no = top.no;
            let next = top.next;
            if t == 0x0D {
                if next >= cells {
                    self.stack.pop();
                    continue;
                }
                let c = self.cell_at(&top.page, no, hl, next)?;
                self.stack.last_mut().expect("a level").next += 1;
                return Ok(Some((no, c)));
            }
            // Interior: children in order, then the right-most one.
            let child = if next < cells {
                let c = self.cell_at(&top.page, no, hl, next)?;
                let b = top
                    .page
                    .get(c..c + 4)
                    .ok_or_else(|| self.err(&format!("page {no}"), "a cell cut off"))?;
                u32::from_be_bytes([b[0], b[1], b[2], b[3]])
            } else if next == cells {
                let o = hl - 4;
                u32::from_be_bytes([top.page[o], top.page[o + 1], top.page[o + 2], top.page[o + 3]])
            } else {
                self.stack.pop();
                continue;
            };
            self.stack.last_mut().expect("a level").next += 1;
            self.visited += 1;
            if self.visited > self.pages as u64 {
                return Err(self.err(&format!("page {no}"), "the B-tree visits more pages than the file has"));
            }
            if self.stack.len() >= MAX_DEPTH || self.stack.iter().any(|l| l.no == child) {
                return Err(self.err(
                    &format!("page {no}"),
                    format!("child page {child} makes a loop or too deep a tree"),
                ));
            }
            let page = self.page(child)?;
            self.stack.push(Level {
                page,
                no: child,
                next: 0,
            });
        }
    }

    /// The leaf cell at `c` of the top page: (row id, payload size, local payload range, first overflow
    /// page or 0).
    fn leaf_cell(&self, c: usize) -> Result<(i64, u64, std::ops::Range<usize>, u32)> {
        let top = self.stack.last().expect("a level");
        let p = &top.page[..self.usable];
        let place = format!("page {}, cell at byte {c}", top.no);
        let (size, k1) = varint(p, c).ok_or_else(|| self.err(&place, "a cell cut off"))?;
        let (rowid, k2) = varint(p, c + k1).ok_or_else(|| self.err(&place, "a cell cut off"))?;
        let start = c + k1 + k2;
        let u = self.usable as u64;
        let x = u - 35;
        let local = if size <= x {
            size
        } else {
            let m = ((u - 12) * 32 / 255) - 23;
            let k = m + (size - m) % (u - 4);
            if k <= x {
                k
            } else {
                m
            }
        };
        let end = start as u64 + local;
        let over = if local < size {
            let b = p
                .get(end as usize..end as usize + 4)
                .ok_or_else(|| self.err(&place, "the overflow page number runs past the page"))?;
            u32::from_be_bytes([b[0], b[1], b[2], b[3]])
        } else {
            0
        };
        if end > p.len() as u64 {
            return Err(self.err(&place, format!("a payload of {local} bytes runs past the page")));
        }
        Ok((rowid as i64, size, start..end as usize, over))
    }

    /// Walks every row of the table at `root`, calling `f(self, rowid, local payload)` (payloads larger
    /// than their page are cut to their local part: enough for the leading columns read at open).
    fn walk_all(&mut self, root: u32, mut f: impl FnMut(&Self, i64, &[u8]) -> Result<bool>) -> Result<()> {
        let page = self.page(root)?;
        self.visited = 0;
        self.stack = vec![Level {
            page,
            no: root,
            next: 0,
        }];
        while let Some((_, c)) = self.step()? {
            let (rowid, _, local, _) = self.leaf_cell(c)?;
            let top = self.stack.last().expect("a level");
            let payload = top.page[local].to_vec();
            if !f(self, rowid, &payload)? {
                break;
            }
        }
        self.stack.clear();
        Ok(())
    }

    /// The whole payload of the leaf cell at `c` into `msg`.
    fn full_payload(&mut self, c: usize) -> Result<()> {
        let (_, size, local, mut over) = self.leaf_cell(c)?;
        let place = self.place.clone();
        if size > self.input.len {
            return Err(self.err(&place, format!("a row of {size} bytes, larger than the file")));
        }
        let path = self.path.clone();
        self.msg_held
            .grow(size, || format!("{}: a message of {size} bytes", path.display()))?;
        self.msg.clear();
        let top = self.stack.last().expect("a level");
        self.msg.extend_from_slice(&top.page[local]);
        let mut hops = 0u64;
        while (self.msg.len() as u64) < size {
            hops += 1;
            if over == 0 || hops > self.pages as u64 {
                return Err(self.err(&place, "the overflow chain ends before the row does"));
            }
            let p = self.page(over)?;
            over = u32::from_be_bytes([p[0], p[1], p[2], p[3]]);
            let n = ((size - self.msg.len() as u64) as usize).min(self.usable - 4);
            self.msg.extend_from_slice(&p[4..4 + n]);
        }
        Ok(())
    }
}

impl Container for Rosbag2Reader {
    fn topics(&self) -> &[Topic] {
        &self.topics
    }

    fn next(&mut self, want: &[usize]) -> Result<Option<(usize, i64)>> {
        while let Some((no, c)) = self.step()? {
            let (rowid, _, local, _) = self.leaf_cell(c)?;
            self.place = format!("messages row {rowid} (page {no})");
            let top = self.stack.last().expect("a level");
            let v = record_prefix(&top.page[local]).map_err(|p| self.err(&self.place, p))?;
            let tid = match v.get(self.cols.0) {
                Some(Value::Int(t)) => Some(*t),
                _ => None,
            };
            let Some(topic) = want
                .iter()
                .copied()
                .find(|&w| tid.is_some() && self.ids.get(w).copied() == tid)
            else {
                continue;
            };
            self.full_payload(c)?;
            let v = record(&self.msg).map_err(|p| self.err(&self.place, p))?;
            let time = match v.get(self.cols.1) {
                Some(Value::Int(t)) => *t,
                _ => 0,
            };
            match v.get(self.cols.2) {
                Some(Value::Bytes(b)) => self.data = b.clone(),
                _ => return Err(self.err(&self.place, "the data column is not a blob")),
            }
            return Ok(Some((topic, time)));
        }
        Ok(None)
    }

    fn message(&self) -> &[u8] {
        &self.msg[self.data.clone()]
    }

    fn place(&self) -> String {
        self.place.clone()
    }
}

fn eof(path: &std::path::Path, pos: u64, e: std::io::Error) -> Error {
    if e.kind() == std::io::ErrorKind::UnexpectedEof {
        Error::truncated(path, format!("byte {pos}"), "the file ends inside a page")
    } else {
        Error::io(path, e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_and_records_follow_the_file_format() {
        assert_eq!(varint(&[0x7F], 0), Some((127, 1)));
        assert_eq!(varint(&[0x81, 0x00], 0), Some((128, 2)));
        assert_eq!(varint(&[0xFF; 9], 0), Some((u64::MAX, 9)));
        assert_eq!(varint(&[0x81], 0), None);
        // Header of 4 bytes: NULL, a 1-byte int, a 3-byte blob; then -2 and the blob.
        let rec = [4u8, 0, 1, 18, 0xFE, 7, 8, 9];
        assert_eq!(
            record(&rec).unwrap(),
            vec![Value::Null, Value::Int(-2), Value::Bytes(5..8)]
        );
        assert!(record(&rec[..7]).is_err());
        assert_eq!(
            columns("CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,timestamp INTEGER NOT NULL, data BLOB NOT NULL)"),
            vec!["id", "topic_id", "timestamp", "data"]
        );
    }
}
