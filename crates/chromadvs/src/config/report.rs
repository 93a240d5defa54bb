//! The report of a finished simulation: the summary printed on stderr and written by
//! `--summary-json`.

use super::PreparedSimulation;
use crate::simulate::run::RunSummary;
use serde::Serialize;

/// Events of one channel.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChannelCounts {
    /// Channel letter.
    pub channel: String,
    /// ON events.
    pub on: u64,
    /// OFF events.
    pub off: u64,
}

/// What a finished simulation did, for the summary on stderr and `--summary-json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SimulationReport {
    /// Sensor name.
    pub sensor: String,
    /// Sensor width, pixels.
    pub width: usize,
    /// Sensor height, pixels.
    pub height: usize,
    /// CFA tile.
    pub cfa: String,
    /// Input description.
    pub input: String,
    /// Event file.
    pub output: String,
    /// Output format.
    pub format: String,
    /// Events per channel present in the CFA.
    pub channels: Vec<ChannelCounts>,
    /// All ON events.
    pub events_on: u64,
    /// All OFF events.
    pub events_off: u64,
    /// All events.
    pub events_total: u64,
    /// Simulated time from first to last frame, s.
    pub simulated_s: f64,
    /// Events per second of simulated time.
    pub event_rate_hz: f64,
    /// Throughput, Mpixel/s of wall time.
    pub mpixels_per_s: f64,
    /// Remarks (sensor resized, ...).
    pub notes: Vec<String>,
    /// What the output format could not record (CFA, thresholds).
    pub warnings: Vec<String>,
    /// The library's run summary.
    pub run: RunSummary,
}

impl SimulationReport {
    pub(super) fn new(p: &PreparedSimulation, run: RunSummary) -> SimulationReport {
        let channels: Vec<ChannelCounts> = p
            .sensor
            .cfa
            .channels()
            .into_iter()
            .map(|c| ChannelCounts {
                channel: c.to_string(),
                on: run.counts.on[c.index()],
                off: run.counts.off[c.index()],
            })
            .collect();
        SimulationReport {
            sensor: p.sensor.name.clone(),
            width: p.sensor.width,
            height: p.sensor.height,
            cfa: p.sensor.cfa.to_string(),
            input: p.input_description.clone(),
            output: p.output.to_string_lossy().into_owned(),
            format: p.format.to_string(),
            events_on: run.counts.on.iter().sum(),
            events_off: run.counts.off.iter().sum(),
            events_total: run.counts.total(),
            channels,
            simulated_s: run.t_last_s - run.t_first_s,
            event_rate_hz: run.event_rate(),
            mpixels_per_s: run.mpixels_per_s(),
            notes: p.notes.clone(),
            warnings: p.warnings.clone(),
            run,
        }
    }

    /// The human-readable summary, several lines, each ending in a newline.
    pub fn to_text(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!("input:    {}\n", self.input));
        s.push_str(&format!(
            "sensor:   {} {}x{}, CFA {}\n",
            self.sensor, self.width, self.height, self.cfa
        ));
        for n in &self.notes {
            s.push_str(&format!("note:     {n}\n"));
        }
        s.push_str(&format!(
            "frames:   {} ({} s simulated){}\n",
            self.run.frames,
            fmt_sig(self.simulated_s),
            if self.run.aps_frames > 0 {
                format!(", {} APS frames", self.run.aps_frames)
            } else {
                String::new()
            }
        ));
        for c in &self.channels {
            s.push_str(&format!("events {}: {} ON, {} OFF\n", c.channel, c.on, c.off));
        }
        s.push_str(&format!(
            "total:    {} events ({} ON, {} OFF), {} events/s\n",
            self.events_total,
            self.events_on,
            self.events_off,
            fmt_sig(self.event_rate_hz)
        ));
        s.push_str(&format!(
            "wall:     {:.3} s, {:.1} Mpixel/s\n",
            self.run.wall_s, self.mpixels_per_s
        ));
        s.push_str(&format!("output:   {} ({})\n", self.output, self.format));
        s
    }
}

/// A number with about four significant digits, without exponent for ordinary magnitudes.
fn fmt_sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let mag = v.abs().log10().floor() as i32;
    let decimals = (3 - mag).clamp(0, 9) as usize;
    format!("{v:.decimals$}")
}
