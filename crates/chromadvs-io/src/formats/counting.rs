//! A sink that only counts: for benchmarks and dry runs (`--format null`).

use super::EventSink;
use crate::error::Result;
use crate::event::ApsFrame;
use crate::event::EventBatch;

/// Counts events and ON events; keeps nothing.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct CountingSink {
    /// Events seen.
    pub events: u64,
    /// ON events seen.
    pub on: u64,
    /// APS frames seen.
    pub frames: u64,
    /// Time of the last event, µs.
    pub t_last: Option<i64>,
}

impl EventSink for CountingSink {
    fn write_batch(&mut self, batch: &EventBatch) -> Result<()> {
        self.events += batch.len() as u64;
        self.on += batch.p.iter().filter(|&&p| p).count() as u64;
        if let Some(&t) = batch.t.last() {
            self.t_last = Some(t);
        }
        Ok(())
    }

    fn write_aps_frame(&mut self, _frame: &ApsFrame) -> Result<()> {
        self.frames += 1;
        Ok(())
    }

    fn supports_frames(&self) -> bool {
        true
    }

    fn finish(self: Box<Self>) -> Result<()> {
        Ok(())
    }
}
