//! The summary of a finished reconstruction ([`ReconstructReport`]), built from the resolved setup
//! and what the streaming loop did, and its text form for the terminal.

use super::pipeline::{ReconstructOptions, Resolved};
use super::stream::RunOutcome;
use super::thresholds::BalanceReport;
use crate::io::frames_out::OutputKind;

/// What a finished reconstruction did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ReconstructReport {
    /// Method name.
    pub method: &'static str,
    /// Input file format.
    pub input_format: String,
    /// Output: `folder`, `gif` or `video`.
    pub output_kind: &'static str,
    /// Sensor size.
    pub width: usize,
    /// Sensor height.
    pub height: usize,
    /// CFA.
    pub cfa: String,
    /// Demosaicking used.
    pub demosaic: &'static str,
    /// White balance used.
    pub white_balance: &'static str,
    /// Initial frame.
    pub init: String,
    /// Frames written.
    pub frames: u64,
    /// Time of the first and last frame, s.
    pub t_first_s: f64,
    /// Time of the last frame, s.
    pub t_last_s: f64,
    /// Bin length, ms.
    pub bin_ms: f64,
    /// Events read from the file.
    pub events_read: u64,
    /// Events used.
    pub events_used: u64,
    /// Events before the initial frame or after `--end`.
    pub events_dropped: u64,
    /// Events whose time went backwards (kept).
    pub events_out_of_order: u64,
    /// Nominal θ_ON, θ_OFF per channel (R, G, B, W).
    pub theta_on: [f64; 4],
    /// Nominal θ_OFF per channel.
    pub theta_off: [f64; 4],
    /// The balance estimate, with `--auto-thresholds`.
    pub balance: Option<BalanceReport>,
    /// Wall time, s.
    pub wall_s: f64,
    /// Remarks (fallbacks taken).
    pub notes: Vec<String>,
}

impl ReconstructReport {
    /// The report of a run of `opts` with the resolved `setup` that did `outcome` in `wall_s`.
    pub(super) fn new(opts: &ReconstructOptions, setup: Resolved, outcome: &RunOutcome, wall_s: f64) -> Self {
        let Resolved {
            model,
            demosaic,
            kind,
            grid,
            input_format,
            balance,
            mut notes,
        } = setup;
        if outcome.events_out_of_order > 0 {
            notes.push(format!(
                "{} events came earlier than the event before them; they were kept in the bin being filled",
                outcome.events_out_of_order
            ));
        }
        ReconstructReport {
            method: opts.method.name(),
            input_format,
            output_kind: match kind {
                OutputKind::Folder => "folder",
                OutputKind::Gif => "gif",
                OutputKind::Video => "video",
            },
            width: model.width,
            height: model.height,
            cfa: model.cfa.to_string(),
            demosaic: demosaic.name(),
            white_balance: opts.white_balance.name(),
            init: opts.init.describe(),
            frames: outcome.frames,
            t_first_s: grid.time_s(0),
            t_last_s: grid.time_s(outcome.frames.saturating_sub(1)),
            bin_ms: grid.bin_us as f64 / 1000.0,
            events_read: outcome.events_read,
            events_used: outcome.events_used,
            events_dropped: outcome.events_dropped,
            events_out_of_order: outcome.events_out_of_order,
            theta_on: model.theta_on,
            theta_off: model.theta_off,
            balance,
            wall_s,
            notes,
        }
    }

    /// A few lines for the terminal.
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "{}: {} frames of {}x{} ({} CFA, {} demosaic, {} white balance) from {:.6} s to {:.6} s every {} ms; \
             init {}\n",
            self.method,
            self.frames,
            self.width,
            self.height,
            self.cfa,
            self.demosaic,
            self.white_balance,
            self.t_first_s,
            self.t_last_s,
            self.bin_ms,
            self.init
        );
        s.push_str(&format!(
            "events: {} read ({}), {} used, {} outside the time window",
            self.events_read, self.input_format, self.events_used, self.events_dropped
        ));
        if self.events_out_of_order > 0 {
            s.push_str(&format!(", {} out of time order", self.events_out_of_order));
        }
        s.push_str(&format!(
            "; {:.2} s wall ({:.0} frames/s)\n",
            self.wall_s,
            self.frames as f64 / self.wall_s.max(1e-9)
        ));
        if let Some(b) = &self.balance {
            s.push_str("auto thresholds: theta_off/theta_on pooled per channel");
            for (k, ch) in ["R", "G", "B", "W"].iter().enumerate() {
                if b.own_estimate[k] + b.pooled[k] > 0 {
                    s.push_str(&format!(
                        " {ch} {:.3} ({} pixels own, {} pooled)",
                        b.channel_ratio[k], b.own_estimate[k], b.pooled[k]
                    ));
                }
            }
            s.push('\n');
        }
        for n in &self.notes {
            s.push_str(&format!("note: {n}\n"));
        }
        s
    }
}
