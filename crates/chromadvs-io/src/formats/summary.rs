//! `chromadvs info`: one streaming pass over an event file, counting what it holds.

use super::{open_source, EventSource, Extras, SourceOptions};
use crate::error::Result;
use crate::event::EventBatch;
use crate::sensor::Channel;
use std::collections::BTreeMap;
use std::path::Path;

/// ON/OFF counts of one CFA channel.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ChannelCounts {
    /// Events of the channel.
    pub events: u64,
    /// ON events.
    pub on: u64,
    /// OFF events.
    pub off: u64,
}

/// Everything `chromadvs info` reports about a file.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FileSummary {
    /// The file.
    pub path: String,
    /// Canonical format name.
    pub format: String,
    /// Sensor width, pixels.
    pub width: usize,
    /// Sensor height, pixels.
    pub height: usize,
    /// CFA tile, e.g. `RG/BW` (`W` for mono).
    pub cfa: String,
    /// Sensor name from the file, if any.
    pub sensor: String,
    /// Number of events.
    pub events: u64,
    /// ON events.
    pub on: u64,
    /// OFF events.
    pub off: u64,
    /// First event time, µs (None for an empty file).
    pub t_first_us: Option<i64>,
    /// Last event time, µs.
    pub t_last_us: Option<i64>,
    /// Earliest and latest event times, µs (differ from first/last when time steps backwards).
    pub t_min_us: Option<i64>,
    /// Latest event time, µs.
    pub t_max_us: Option<i64>,
    /// t_max − t_min, seconds.
    pub duration_s: f64,
    /// Events per second over the duration.
    pub mean_rate_hz: f64,
    /// Highest event count in one 1 ms window (aligned to whole milliseconds), times 1000: events/s.
    pub peak_rate_hz: f64,
    /// Number of times an event's time is earlier than the one before it.
    pub backward_steps: u64,
    /// Counts per CFA channel, in the order R, G, B, W (as `simulate` prints them; JSON keys are
    /// the letters).
    pub per_channel: BTreeMap<Channel, ChannelCounts>,
    /// Largest x and y seen.
    pub x_max: Option<u16>,
    /// Largest y seen.
    pub y_max: Option<u16>,
    /// What else the file holds.
    pub extras: Extras,
    /// Thresholds recorded in the file (0 when unknown), log units.
    pub theta_on: f64,
    /// OFF threshold, log units.
    pub theta_off: f64,
    /// Topics of a ROS bag or MCAP file, with types and message counts (other formats: none).
    pub topics: Vec<super::ros::TopicSummary>,
}

/// Reads the whole file once and summarises it.
pub fn summarize(path: &Path, opts: &SourceOptions) -> Result<FileSummary> {
    let mut src = open_source(path, opts)?;
    summarize_source(path, src.as_mut())
}

/// Summarises an already opened source.
pub fn summarize_source(path: &Path, src: &mut dyn EventSource) -> Result<FileSummary> {
    let info = src.info().clone();
    let cfa = info.cfa.clone();
    let (tw, th) = (cfa.tile_width(), cfa.tile_height());
    // Per tile position: [on, off].
    let mut tile_counts = vec![[0u64; 2]; tw * th];
    let mut s = FileSummary {
        path: path.display().to_string(),
        format: src.format().to_string(),
        width: info.width,
        height: info.height,
        cfa: cfa.to_string(),
        sensor: info.sensor_name.clone(),
        events: 0,
        on: 0,
        off: 0,
        t_first_us: None,
        t_last_us: None,
        t_min_us: None,
        t_max_us: None,
        duration_s: 0.0,
        mean_rate_hz: 0.0,
        peak_rate_hz: 0.0,
        backward_steps: 0,
        per_channel: BTreeMap::new(),
        x_max: None,
        y_max: None,
        extras: Extras::default(),
        theta_on: info.theta_on,
        theta_off: info.theta_off,
        topics: Vec::new(),
    };
    let mut batch = EventBatch::with_capacity(1 << 16);
    let (mut tmin, mut tmax) = (i64::MAX, i64::MIN);
    let mut prev: Option<i64> = None;
    let (mut bin, mut bin_count, mut peak) = (i64::MIN, 0u64, 0u64);
    let (mut xmax, mut ymax) = (0u16, 0u16);
    loop {
        batch.clear();
        if src.read_batch(&mut batch, 1 << 16)? == 0 {
            break;
        }
        // Frames are counted in the extras; dropping them keeps memory bounded on long recordings.
        drop(src.take_frames());
        for i in 0..batch.len() {
            let (t, x, y, p) = (batch.t[i], batch.x[i], batch.y[i], batch.p[i]);
            if s.t_first_us.is_none() {
                s.t_first_us = Some(t);
            }
            if let Some(pt) = prev {
                if t < pt {
                    s.backward_steps += 1;
                }
            }
            prev = Some(t);
            tmin = tmin.min(t);
            tmax = tmax.max(t);
            let b = t.div_euclid(1000);
            if b != bin {
                peak = peak.max(bin_count);
                bin = b;
                bin_count = 0;
            }
            bin_count += 1;
            xmax = xmax.max(x);
            ymax = ymax.max(y);
            tile_counts[(y as usize % th) * tw + (x as usize % tw)][usize::from(!p)] += 1;
        }
        s.events += batch.len() as u64;
    }
    peak = peak.max(bin_count);
    s.t_last_us = prev;
    if s.events > 0 {
        s.t_min_us = Some(tmin);
        s.t_max_us = Some(tmax);
        s.x_max = Some(xmax);
        s.y_max = Some(ymax);
        // Divided, not multiplied by 1e-6: the quotient is the double nearest the exact number of
        // seconds, so it prints as µs (3.970536, not 3.9705359999999996).
        s.duration_s = (tmax - tmin) as f64 / 1e6;
        s.mean_rate_hz = if tmax > tmin {
            s.events as f64 / s.duration_s
        } else {
            0.0
        };
        s.peak_rate_hz = peak as f64 * 1000.0;
    }
    for ty in 0..th {
        for tx in 0..tw {
            let ch: Channel = cfa.channel_at(tx, ty);
            let [on, off] = tile_counts[ty * tw + tx];
            let e = s.per_channel.entry(ch).or_default();
            e.on += on;
            e.off += off;
            e.events += on + off;
            s.on += on;
            s.off += off;
        }
    }
    s.extras = src.extras();
    s.topics = src.topics();
    Ok(s)
}
