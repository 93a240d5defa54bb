//! The rosbag2 SQLite store.

use super::{Container, Topic};
use crate::error::{Error, Result};
use crate::formats::Input;
use crate::limits::Limits;

/// The first bytes of a SQLite file.
pub const MAGIC: &[u8] = b"SQLite format 3\0";

/// Reads a SQLite file, chunk by chunk.
pub struct Rosbag2Reader {
    topics: Vec<Topic>,
}

impl Rosbag2Reader {
    /// Reads the summary.
    pub fn open(input: Input, _limits: &Limits) -> Result<Rosbag2Reader> {
        Err(Error::format(&input.path, "byte 0", "SQLite is not read yet"))
    }
}

impl Container for Rosbag2Reader {
    fn topics(&self) -> &[Topic] {
        &self.topics
    }
    fn next(&mut self, _want: usize) -> Result<Option<i64>> {
        Ok(None)
    }
    fn message(&self) -> &[u8] {
        &[]
    }
    fn place(&self) -> String {
        String::new()
    }
}
