//! The summary of a finished reconstruction ([`ReconstructReport`]), built from the resolved setup
//! and what the streaming loop did, and its text form for the terminal.

use super::integrate::InitSpec;
use super::pipeline::{ReconstructOptions, Resolved};
use super::stream::RunOutcome;
use super::thresholds::BalanceReport;
use super::Method;
use crate::denoise::DenoiseReport;
use crate::io::frames_out::OutputKind;

/// Events one stage left out.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct StageDropped {
    /// The stage.
    pub stage: String,
    /// Events it left out.
    pub events: u64,
}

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
    /// Whether the sensor's channel crosstalk was undone before the white balance (`--crosstalk`;
    /// false also where the CFA lacks one of R, G, B).
    pub crosstalk_undone: bool,
    /// Initial frame.
    pub init: String,
    /// True when the initial frame is a guess (`white`, `gray`) rather than known (a file, APS).
    pub init_is_guess: bool,
    /// Frames written.
    pub frames: u64,
    /// Time of the first and last frame, s.
    pub t_first_s: f64,
    /// Time of the last frame, s.
    pub t_last_s: f64,
    /// Bin length, ms (with `--frame-times`, the mean interval).
    pub bin_ms: f64,
    /// Where the frame times came from (`--frame-times`), if not from the bins.
    pub frame_times: Option<String>,
    /// Events read from the file.
    pub events_read: u64,
    /// Events the method used: read, less every event a stage left out.
    pub events_used: u64,
    /// Events read but not used: the sum of `dropped`.
    pub events_dropped: u64,
    /// Events each stage left out, in order: `denoise: FILTER` (`--denoise`), `outside the time
    /// window` (at or before the initial frame, after `--end` or the last `--frame-times`), the
    /// method's own (the Poisson support test).
    pub dropped: Vec<StageDropped>,
    /// The `--denoise` filters and what each removed.
    pub denoise: Option<DenoiseReport>,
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
        let learned = opts.method == Method::Learned;
        // The learned method has no initial frame: it starts blind, which is a guess as well.
        let guess = learned || matches!(opts.init, InitSpec::White | InitSpec::Gray);
        if learned {
            notes.push(
                "learned: no initial frame; the network infers the scene from the events alone (a blind \
                 start), so what never changes is not recovered; a known start (--method naive, poisson or \
                 complementary with --init FILE or --init aps) gives more"
                    .into(),
            );
        } else if opts.init_defaulted {
            notes.push(format!(
                "no --init: started from the default for events alone ({}, method {})",
                opts.init.describe(),
                opts.method.name()
            ));
        }
        if guess && !learned {
            notes.push(format!(
                "the initial frame is a guess ({}): events carry only changes, so what never changes is \
                 not recovered; a known start (--init FILE, e.g. a first frame, or --init aps) gives more",
                opts.init.describe()
            ));
        }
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
            demosaic: if learned { "network" } else { demosaic.name() },
            white_balance: if learned { "network" } else { opts.white_balance.name() },
            crosstalk_undone: !learned && opts.undo_crosstalk && super::colour::Ccm::from_sensor(&model).is_ok(),
            init: if learned {
                "none (blind)".into()
            } else {
                opts.init.describe()
            },
            init_is_guess: guess,
            frames: outcome.frames,
            t_first_s: grid.time_s(0),
            t_last_s: grid.time_s(outcome.frames.saturating_sub(1)),
            bin_ms: grid.bin_us() / 1000.0,
            frame_times: opts.frame_times.as_ref().map(|f| f.describe()),
            events_read: outcome.events_read,
            events_used: outcome.events_used,
            events_dropped: outcome.dropped.iter().map(|d| d.1).sum(),
            dropped: outcome
                .dropped
                .iter()
                .map(|(stage, events)| StageDropped {
                    stage: stage.clone(),
                    events: *events,
                })
                .collect(),
            denoise: outcome.denoise.clone(),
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
        let spacing = match &self.frame_times {
            Some(f) => format!("at the times of {f} (mean interval {:.4} ms)", self.bin_ms),
            None => format!("every {} ms", self.bin_ms),
        };
        let mut s = format!(
            "{}: {} frames of {}x{} ({} CFA, {} demosaic, {}{} white balance) from {:.6} s to {:.6} s {spacing}; \
             init {}\n",
            self.method,
            self.frames,
            self.width,
            self.height,
            self.cfa,
            self.demosaic,
            if self.crosstalk_undone {
                "crosstalk undone, "
            } else {
                ""
            },
            self.white_balance,
            self.t_first_s,
            self.t_last_s,
            self.init
        );
        s.push_str(&format!(
            "events: {} read ({}), {} used",
            self.events_read, self.input_format, self.events_used
        ));
        let left_out: Vec<String> = self
            .dropped
            .iter()
            .filter(|d| d.events > 0)
            .map(|d| {
                format!(
                    "{} {} ({:.2} %)",
                    d.events,
                    d.stage,
                    100.0 * d.events as f64 / self.events_read.max(1) as f64
                )
            })
            .collect();
        if !left_out.is_empty() {
            s.push_str(&format!("; left out: {}", left_out.join(", ")));
        }
        if self.events_out_of_order > 0 {
            s.push_str(&format!(", {} out of time order", self.events_out_of_order));
        }
        s.push_str(&format!(
            "; {:.2} s wall ({:.0} frames/s)\n",
            self.wall_s,
            self.frames as f64 / self.wall_s.max(1e-9)
        ));
        if let Some(d) = &self.denoise {
            s.push_str(&format!("denoise: {}", d.filters));
            if d.hot_pixels > 0 {
                s.push_str(&format!(
                    "; {} hot pixels removed and filled from their neighbours",
                    d.hot_pixels
                ));
            }
            s.push('\n');
        }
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
