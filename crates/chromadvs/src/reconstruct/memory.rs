//! Events already in memory as an [`EventSource`]: tests, benchmarks and in-process simulation feed
//! the reconstruction through it.

use crate::error::Result;
use crate::event::EventBatch;
use crate::formats::{EventSource, StreamInfo};
use crate::simulate::ApsFrame;

/// Events already in memory as an [`EventSource`] (tests, benchmarks, in-process simulation).
pub struct MemorySource {
    info: StreamInfo,
    events: EventBatch,
    frames: Vec<ApsFrame>,
    pos: usize,
}

impl MemorySource {
    /// A source yielding `events` (time-ordered) for a stream described by `info`, with optional APS
    /// frames delivered after the first batch.
    pub fn new(info: StreamInfo, events: EventBatch, frames: Vec<ApsFrame>) -> MemorySource {
        MemorySource {
            info,
            events,
            frames,
            pos: 0,
        }
    }
}

impl EventSource for MemorySource {
    fn format(&self) -> crate::formats::Format {
        crate::formats::Format::Memory
    }

    fn info(&self) -> &StreamInfo {
        &self.info
    }

    fn read_batch(&mut self, out: &mut EventBatch, max: usize) -> Result<usize> {
        let end = (self.pos + max.max(1)).min(self.events.len());
        out.extend_from(&self.events, self.pos..end);
        let n = end - self.pos;
        self.pos = end;
        Ok(n)
    }

    fn take_frames(&mut self) -> Vec<ApsFrame> {
        std::mem::take(&mut self.frames)
    }
}
