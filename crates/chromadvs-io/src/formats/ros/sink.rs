//! What the ROS writers share: how a stream is cut into messages ([`MessageSplit`], [`Windows`]) and
//! the sink skeleton ([`MessageSink`]) that feeds a container writer ([`MessageWriter`]: the bag and MCAP
//! sinks) the runs of each message, closes the open message before each APS frame, checks the times
//! and frames once for both, and ends the stream.

use crate::error::{Error, Result};
use crate::event::{ApsFrame, EventBatch};
use crate::formats::{EventSink, StreamInfo};
use std::ops::Range;
use std::path::PathBuf;

/// How the writers cut a stream into messages: one message per `window_us` of event time (windows
/// aligned to multiples of it), at most `max_events` events each (a longer window is split).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MessageSplit {
    /// Window, µs.
    pub window_us: i64,
    /// Most events per message.
    pub max_events: usize,
}

impl Default for MessageSplit {
    /// 1/30 s windows, `rpg_dvs_ros`' default `streaming_rate` of 30 messages per second (its
    /// `max_events` default, 0, sets no cap; here 2^20 keeps each message a few MiB). The ROS 2 drivers
    /// (`metavision_driver`, `libcaer_driver`) publish by time too, with a default `event_message_time_threshold`
    /// of 1 ms; pass `--message-window 1ms` for their layout.
    fn default() -> Self {
        MessageSplit {
            window_us: 33_333,
            max_events: 1 << 20,
        }
    }
}

/// Most events a message may be given (`N ev`): 2^24, so a message stays under 4 GiB (`uint32` lengths)
/// in every layout (16 bytes per event at most).
pub const MAX_MESSAGE_EVENTS: usize = 1 << 24;

impl MessageSplit {
    /// The split `text` gives (`--message-window`): a time window (`33.333ms`, `1000us`, `0.1s`), a
    /// number of events per message (`5000ev`), or both joined by a comma (`10ms,5000ev`: whichever
    /// closes a message first). A window alone keeps the default cap of 2^20 events; events alone set
    /// no time window.
    pub fn parse(text: &str) -> Result<MessageSplit> {
        let bad = |why: String| Error::param("--message-window", format!("'{text}': {why}"));
        let mut window = None;
        let mut events = None;
        for part in text.split(',').map(str::trim) {
            let num_end = part
                .find(|c: char| !(c.is_ascii_digit() || c == '.'))
                .unwrap_or(part.len());
            let (num, unit) = part.split_at(num_end);
            let v: f64 = num
                .parse()
                .map_err(|_| bad(format!("'{part}' is not a number with a unit (us, ms, s or ev)")))?;
            let scale = match unit.trim() {
                "us" | "µs" => 1.0,
                "ms" => 1e3,
                "s" => 1e6,
                "ev" | "events" => {
                    if v.fract() != 0.0 || !(1.0..=MAX_MESSAGE_EVENTS as f64).contains(&v) {
                        return Err(bad(format!(
                            "{num} events: give a whole number from 1 to {MAX_MESSAGE_EVENTS}"
                        )));
                    }
                    if events.replace(v as usize).is_some() {
                        return Err(bad("two event counts".into()));
                    }
                    continue;
                }
                other => return Err(bad(format!("unit '{other}' (us, ms, s or ev)"))),
            };
            let us = v * scale;
            if us.fract() != 0.0 || !(1.0..=1e12).contains(&us) {
                return Err(bad(format!(
                    "{part}: the window must be a whole number of µs, 1 µs to 10^6 s"
                )));
            }
            if window.replace(us as i64).is_some() {
                return Err(bad("two time windows".into()));
            }
        }
        let d = MessageSplit::default();
        Ok(match (window, events) {
            (Some(w), e) => MessageSplit {
                window_us: w,
                max_events: e.unwrap_or(d.max_events),
            },
            (None, Some(e)) => MessageSplit {
                window_us: i64::MAX,
                max_events: e,
            },
            (None, None) => return Err(bad("give a window (33ms) or events per message (5000ev)".into())),
        })
    }
}

/// Cuts time-ordered events into messages by [`MessageSplit`]: feeds ranges of each batch.
#[derive(Clone, Debug, Default)]
pub struct Windows {
    split: MessageSplit,
    /// Window index of the open message, and its events so far.
    open: Option<i64>,
    n: usize,
}

impl Windows {
    /// Cutting by `split`.
    pub fn new(split: MessageSplit) -> Windows {
        Windows {
            split,
            open: None,
            n: 0,
        }
    }

    /// Splits `t` into runs for messages: calls `f(range, ends_message)` for each run of events of one
    /// message (`ends_message` when the run closes it).
    pub fn cut(&mut self, t: &[i64], mut f: impl FnMut(std::ops::Range<usize>, bool) -> Result<()>) -> Result<()> {
        let w = self.split.window_us.max(1);
        let mut i = 0;
        while i < t.len() {
            let k = t[i].div_euclid(w);
            match self.open {
                Some(o) if k <= o && self.n < self.split.max_events => {}
                Some(_) => {
                    f(i..i, true)?;
                    self.open = Some(k);
                    self.n = 0;
                }
                None => {
                    self.open = Some(k);
                    self.n = 0;
                }
            }
            let o = self.open.expect("an open window");
            let room = self.split.max_events - self.n;
            // Events before the next window's start (one compare per event, no division).
            let end = o.saturating_add(1).saturating_mul(w);
            let stop = t.len().min(i + room);
            let j = i + t[i..stop].iter().position(|&x| x >= end).unwrap_or(stop - i);
            self.n += j - i;
            f(i..j, false)?;
            i = j;
        }
        Ok(())
    }

    /// Closes the open message, if any: calls `f` with an empty run ending it.
    pub fn finish(&mut self, mut f: impl FnMut(std::ops::Range<usize>, bool) -> Result<()>) -> Result<()> {
        if self.open.take().is_some() {
            f(0..0, true)?;
        }
        Ok(())
    }
}

/// A container writer the skeleton drives.
pub trait MessageWriter: Sized {
    /// Adds events `r` of `b` to the open message (a new one when none is open).
    fn add_events(&mut self, b: &EventBatch, r: Range<usize>) -> Result<()>;
    /// Ends the open message, if it holds events.
    fn end_message(&mut self) -> Result<()>;
    /// Writes an APS frame (checked; the open message was ended).
    fn write_image(&mut self, f: &ApsFrame) -> Result<()>;
    /// Writes the container's end (the open message was ended) and commits the file.
    fn finish(self) -> Result<()>;
}

/// The [`EventSink`] of a ROS writer: cuts events into messages, checks them and the frames, and
/// hands both to its [`MessageWriter`].
pub struct MessageSink<W: MessageWriter> {
    w: W,
    windows: Windows,
    path: PathBuf,
    info: StreamInfo,
    /// The times a message can hold: 0 to `max_s` seconds, named `what` in errors.
    max_s: i64,
    what: &'static str,
    /// The depth of the first frame: all frames of a file share it.
    frame_bits: Option<u32>,
}

impl<W: MessageWriter> MessageSink<W> {
    /// A sink writing through `w` with `split`; its times must fit 0 to `max_s` s (`what` names them).
    pub fn new(w: W, split: MessageSplit, path: PathBuf, info: StreamInfo, max_s: i64, what: &'static str) -> Self {
        MessageSink {
            w,
            windows: Windows::new(split),
            path,
            info,
            max_s,
            what,
            frame_bits: None,
        }
    }
}

impl<W: MessageWriter> EventSink for MessageSink<W> {
    fn write_batch(&mut self, b: &EventBatch) -> Result<()> {
        let n = b.len();
        super::check_ros_times(&self.path, &b.t[..n], self.max_s, self.what)?;
        let w = &mut self.w;
        self.windows.cut(&b.t[..n], |r, ends| {
            if !r.is_empty() {
                w.add_events(b, r)?;
            }
            if ends {
                w.end_message()?;
            }
            Ok(())
        })
    }

    fn write_aps_frame(&mut self, f: &ApsFrame) -> Result<()> {
        super::image::check_frame(&self.path, f, &self.info, self.max_s, self.what)?;
        let bits = *self.frame_bits.get_or_insert(f.bits);
        if f.bits != bits {
            return Err(Error::param(
                "APS frame",
                format!(
                    "{}-bit after {bits}-bit frames: a file's frames share one depth",
                    f.bits
                ),
            ));
        }
        // Events before the frame go out first, so the messages stay in the stream's order.
        let w = &mut self.w;
        self.windows.finish(|_, _| w.end_message())?;
        self.w.write_image(f)
    }

    fn supports_frames(&self) -> bool {
        true
    }

    fn finish(self: Box<Self>) -> Result<()> {
        let MessageSink { mut w, mut windows, .. } = *self;
        windows.finish(|_, _| w.end_message())?;
        w.end_message()?;
        w.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_windows_parse() {
        let ms = |w, n| MessageSplit {
            window_us: w,
            max_events: n,
        };
        assert_eq!(MessageSplit::parse("33ms").unwrap(), ms(33_000, 1 << 20));
        assert_eq!(MessageSplit::parse("33.333ms").unwrap(), ms(33_333, 1 << 20));
        assert_eq!(MessageSplit::parse("1000us").unwrap(), ms(1000, 1 << 20));
        assert_eq!(MessageSplit::parse("0.5s").unwrap(), ms(500_000, 1 << 20));
        assert_eq!(MessageSplit::parse("5000ev").unwrap(), ms(i64::MAX, 5000));
        assert_eq!(MessageSplit::parse("10ms, 5000ev").unwrap(), ms(10_000, 5000));
        assert_eq!(MessageSplit::parse("5000events,1ms").unwrap(), ms(1000, 5000));
        for bad in [
            "",
            "33",
            "0ms",
            "0.5us",
            "1.5ev",
            "0ev",
            "17000000ev",
            "1ms,2ms",
            "3h",
            "-1ms",
        ] {
            let e = MessageSplit::parse(bad).unwrap_err();
            assert_eq!(e.kind(), crate::error::ErrorKind::Parameter, "{bad}");
            assert!(e.to_string().contains("--message-window"), "{e}");
        }
    }
}
