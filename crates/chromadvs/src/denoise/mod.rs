//! Event denoising: filters over a time-ordered stream of [`EventBatch`]es that remove shot noise,
//! leak events and hot pixels, keeping the order of the events they keep.
//!
//! | file | what it owns |
//! |---|---|
//! | [`neighbours`] | a pixel's neighbours: its own CFA channel's (default) or the 8 adjacent |
//! | [`activity`] | the background-activity (spatio-temporal correlation) filter |
//! | [`refractory`] | the refractory filter |
//! | [`hot`] | hot-pixel detection from per-pixel counts, and removal |
//! | [`counts`] | per-pixel event counts, gathered in a first pass |
//! | `bands` | row bands: each filter runs on every core with the same result |
//! | [`score`] | kept and removed events per class, against the simulator's noise labels |
//! | [`run`] | `chromadvs filter`: a file through the filters to any format |
//!
//! A [`Denoiser`] runs the filters of [`DenoiseOptions`] in the order given; each sees only the
//! events the ones before it kept, and counts what it removes ([`DenoiseReport`]). Hot-pixel
//! removal needs the pixels' event counts first ([`DenoiseOptions::needs_counts`]): a file is read
//! twice, the first time only to count. The same [`Denoiser`] is the `--denoise` stage of
//! `chromadvs reconstruct`.
//!
//! ```
//! use chromadvs::denoise::{DenoiseOptions, Denoiser, FilterKind};
//! use chromadvs::sensor::Cfa;
//! use chromadvs::{Event, EventBatch, Polarity};
//!
//! let opts = DenoiseOptions { filters: vec![FilterKind::Activity], ..DenoiseOptions::default() };
//! let cfa = Cfa::parse("RG/GB").unwrap();
//! let mut denoiser = Denoiser::new(&opts, 64, 48, &cfa, None).unwrap();
//! // Two red pixels two apart fire 1 ms apart: the first has no support yet, the second has.
//! let batch: EventBatch = [(0, 10), (1000, 12)]
//!     .iter()
//!     .map(|&(t, x)| Event { t, x, y: 20, p: Polarity::On })
//!     .collect();
//! let mut kept = EventBatch::default();
//! denoiser.filter(&batch, &mut kept);
//! assert_eq!(kept.t, [1000]);
//! assert_eq!(denoiser.report().removed[0].events, 1);
//! ```

pub mod activity;
mod bands;
pub mod counts;
pub mod hot;
pub mod neighbours;
pub mod refractory;
pub mod run;
pub mod score;

pub use counts::PixelCounts;
pub use hot::HotOptions;
pub use neighbours::Neighbourhood;
pub use run::{filter_file, reserve_state, FilterOptions, FilterReport, STATE_BYTES_PER_PIXEL};
pub use score::LabelScore;

use crate::error::{Error, Result};
use crate::event::EventBatch;
use crate::sensor::Cfa;
use activity::{Activity, ActivitySettings};
use hot::HotPixelFilter;
use refractory::Refractory;

/// One filter of the chain.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterKind {
    /// Hot-pixel detection and removal ([`hot`]).
    Hot,
    /// The refractory filter ([`refractory`]).
    Refractory,
    /// The background-activity filter ([`activity`]).
    Activity,
}

impl FilterKind {
    /// The name as written on the command line.
    pub fn name(self) -> &'static str {
        match self {
            FilterKind::Hot => "hot",
            FilterKind::Refractory => "refractory",
            FilterKind::Activity => "activity",
        }
    }
}

/// The filters run by default: hot pixels first (so that they support no neighbour), then the
/// background-activity filter.
pub const DEFAULT_FILTERS: [FilterKind; 2] = [FilterKind::Hot, FilterKind::Activity];

/// Which filters run, in order, and their settings.
#[derive(Clone, Debug, PartialEq)]
pub struct DenoiseOptions {
    /// The filters, in the order they run.
    pub filters: Vec<FilterKind>,
    /// `--ba-window-ms` as µs: the background-activity filter's window.
    pub window_us: i64,
    /// `--ba-neighbours`.
    pub neighbourhood: Neighbourhood,
    /// `--ba-support`: neighbours that must have fired within the window.
    pub support: usize,
    /// `--ba-polarity same`: only same-polarity neighbour events support an event.
    pub same_polarity: bool,
    /// `--refractory-ms` as µs: the refractory filter's period.
    pub refractory_us: i64,
    /// The hot-pixel test.
    pub hot: HotOptions,
}

impl Default for DenoiseOptions {
    fn default() -> Self {
        DenoiseOptions {
            filters: DEFAULT_FILTERS.to_vec(),
            window_us: activity::DEFAULT_WINDOW_US,
            neighbourhood: Neighbourhood::SameChannel,
            support: activity::DEFAULT_SUPPORT,
            same_polarity: activity::DEFAULT_SAME_POLARITY,
            refractory_us: refractory::DEFAULT_PERIOD_US,
            hot: HotOptions::default(),
        }
    }
}

impl DenoiseOptions {
    /// Parses a list of filters: `default` (hot,activity), `all` (hot,refractory,activity), `none`,
    /// or names separated by commas (`hot`, `refractory`, `activity` or `ba`), run in that order.
    /// `flag` names the option in errors.
    pub fn parse_filters(s: &str, flag: &str) -> Result<Vec<FilterKind>> {
        match s.trim().to_ascii_lowercase().as_str() {
            "default" => return Ok(DEFAULT_FILTERS.to_vec()),
            "all" => return Ok(vec![FilterKind::Hot, FilterKind::Refractory, FilterKind::Activity]),
            "none" | "" => return Ok(Vec::new()),
            _ => {}
        }
        let mut out = Vec::new();
        for name in s.split(',') {
            let f = match name.trim().to_ascii_lowercase().as_str() {
                "hot" | "hot-pixels" => FilterKind::Hot,
                "refractory" => FilterKind::Refractory,
                "activity" | "ba" | "background-activity" => FilterKind::Activity,
                other => {
                    return Err(Error::param(
                        flag,
                        format!("'{other}' (use hot, refractory, activity, or default, all, none)"),
                    ))
                }
            };
            if out.contains(&f) {
                return Err(Error::param(flag, format!("'{}' is listed twice", f.name())));
            }
            out.push(f);
        }
        Ok(out)
    }

    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        if !(1..=activity::MAX_WINDOW_US).contains(&self.window_us) {
            return Err(Error::param(
                "--ba-window-ms",
                format!(
                    "{} ms (must be from 1 µs to {} s)",
                    self.window_us as f64 / 1000.0,
                    activity::MAX_WINDOW_US / 1_000_000
                ),
            ));
        }
        if !(1..=8).contains(&self.support) {
            return Err(Error::param(
                "--ba-support",
                format!("{} (must be 1 to 8)", self.support),
            ));
        }
        if self.refractory_us < 1 {
            return Err(Error::param("--refractory-ms", "must be at least 1 µs"));
        }
        self.hot.validate()
    }

    /// The background-activity filter's part of these options.
    pub fn activity_settings(&self) -> ActivitySettings {
        ActivitySettings {
            neighbourhood: self.neighbourhood,
            window_us: self.window_us,
            support: self.support,
            same_polarity: self.same_polarity,
        }
    }

    /// True when the filters need per-pixel counts of the whole stream first (hot pixels).
    pub fn needs_counts(&self) -> bool {
        self.filters.contains(&FilterKind::Hot)
    }

    /// The filters and their settings, for summaries and file metadata.
    pub fn describe(&self) -> String {
        if self.filters.is_empty() {
            return "none".into();
        }
        self.filters
            .iter()
            .map(|f| match f {
                FilterKind::Hot => format!("hot (factor {}, min {} Hz)", self.hot.factor, self.hot.min_rate_hz),
                FilterKind::Refractory => format!("refractory ({} ms)", self.refractory_us as f64 / 1000.0),
                FilterKind::Activity => format!(
                    "activity ({} ms, {}, support {}{})",
                    self.window_us as f64 / 1000.0,
                    self.neighbourhood.name(),
                    self.support,
                    if self.same_polarity { ", same polarity" } else { "" }
                ),
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

enum Stage {
    Hot(HotPixelFilter),
    Refractory(Refractory),
    Activity(Activity),
}

/// Events one filter removed.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct StageRemoved {
    /// The filter.
    pub filter: &'static str,
    /// Events it removed.
    pub events: u64,
}

/// What a [`Denoiser`] did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DenoiseReport {
    /// The filters and their settings.
    pub filters: String,
    /// Events given to the first filter.
    pub events_in: u64,
    /// Events kept by all of them.
    pub events_kept: u64,
    /// Events each filter removed, in order.
    pub removed: Vec<StageRemoved>,
    /// Pixels found hot (with the hot-pixel filter).
    pub hot_pixels: usize,
}

/// The filter chain of a [`DenoiseOptions`] over one stream.
pub struct Denoiser {
    opts: DenoiseOptions,
    stages: Vec<Stage>,
    removed: Vec<u64>,
    keep: Vec<bool>,
    events_in: u64,
    hot_pixels: Vec<u32>,
}

impl Denoiser {
    /// The filters of `opts` for a `width × height` sensor with `cfa`. `counts` (the whole
    /// stream's per-pixel counts) is needed for hot-pixel removal.
    pub fn new(
        opts: &DenoiseOptions,
        width: usize,
        height: usize,
        cfa: &Cfa,
        counts: Option<&PixelCounts>,
    ) -> Result<Denoiser> {
        opts.validate()?;
        let mut hot_pixels = Vec::new();
        let mut stages = Vec::new();
        for f in &opts.filters {
            stages.push(match f {
                FilterKind::Hot => {
                    let counts = counts.ok_or_else(|| {
                        Error::param("hot", "hot-pixel removal needs the stream's per-pixel counts first")
                    })?;
                    hot_pixels = hot::detect(counts, cfa, width, height, &opts.hot);
                    Stage::Hot(HotPixelFilter::new(width, height, hot_pixels.clone()))
                }
                FilterKind::Refractory => Stage::Refractory(Refractory::new(width, height, opts.refractory_us)),
                FilterKind::Activity => Stage::Activity(Activity::new(width, height, cfa, opts.activity_settings())),
            });
        }
        Ok(Denoiser {
            removed: vec![0; stages.len()],
            opts: opts.clone(),
            stages,
            keep: Vec::new(),
            events_in: 0,
            hot_pixels,
        })
    }

    /// Decides for every event of `batch` (the next of the stream): true where it is kept.
    pub fn decide(&mut self, batch: &EventBatch) -> &[bool] {
        self.keep.clear();
        self.keep.resize(batch.len(), true);
        self.events_in += batch.len() as u64;
        for (s, n) in self.stages.iter_mut().zip(&mut self.removed) {
            *n += match s {
                Stage::Hot(f) => f.run(batch, &mut self.keep),
                Stage::Refractory(f) => f.run(batch, &mut self.keep),
                Stage::Activity(f) => f.run(batch, &mut self.keep),
            };
        }
        &self.keep
    }

    /// Appends the events of `batch` that every filter keeps to `out`, in order.
    pub fn filter(&mut self, batch: &EventBatch, out: &mut EventBatch) {
        self.decide(batch);
        if self.keep.iter().all(|&k| k) {
            out.extend_from(batch, 0..batch.len());
        } else {
            out.extend_kept(batch, &self.keep);
        }
    }

    /// The decisions of the last batch: true where an event was kept.
    pub fn decisions(&self) -> &[bool] {
        &self.keep
    }

    /// The pixels found hot (empty without the hot-pixel filter), indices y · width + x.
    pub fn hot_pixels(&self) -> &[u32] {
        &self.hot_pixels
    }

    /// True when no filter runs.
    pub fn is_empty(&self) -> bool {
        self.stages.is_empty()
    }

    /// What the filters did so far.
    pub fn report(&self) -> DenoiseReport {
        let removed: Vec<StageRemoved> = self
            .opts
            .filters
            .iter()
            .zip(&self.removed)
            .map(|(f, &events)| StageRemoved {
                filter: f.name(),
                events,
            })
            .collect();
        DenoiseReport {
            filters: self.opts.describe(),
            events_in: self.events_in,
            events_kept: self.events_in - removed.iter().map(|r| r.events).sum::<u64>(),
            removed,
            hot_pixels: self.hot_pixels.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::labels::EventLabel;

    #[test]
    fn filter_lists_parse() {
        let p = |s| DenoiseOptions::parse_filters(s, "--method");
        assert_eq!(p("default").unwrap(), DEFAULT_FILTERS);
        assert_eq!(p("none").unwrap(), []);
        assert_eq!(
            p("ba, refractory").unwrap(),
            [FilterKind::Activity, FilterKind::Refractory]
        );
        assert_eq!(p("all").unwrap().len(), 3);
        assert!(p("hot,hot").is_err());
        assert!(p("median").unwrap_err().to_string().contains("median"));
    }

    /// The issue's target, against the simulator's own labels: a moving ColorChecker
    /// (davis346-color at 346 × 260, `--realism typical`) mixed with the noise of the same pixels
    /// watching the chart held still (another seed: every one of its events is noise). The default
    /// filters keep ≥ 95 % of the signal and remove ≥ 80 % of the noise.
    #[test]
    fn defaults_keep_the_signal_and_remove_the_noise_of_a_mixed_scene() {
        use crate::frames::stimulus::StimulusSource;
        use crate::frames::{Frame, FrameSource};
        use crate::sensor::presets::preset;
        use crate::simulate::{SimulationConfig, Simulator};
        let (w, h, duration) = (346, 260, 0.3);
        let mut sensor = preset("davis346-color").unwrap().with_size(w, h);
        sensor.pixel = sensor.pixel.with_typical_realism();
        let run = |frames: &mut dyn FnMut() -> Option<Frame>, seed: u64| {
            let cfg = SimulationConfig {
                seed,
                ..SimulationConfig::default()
            };
            let mut sim = Simulator::new(sensor.clone(), cfg).unwrap();
            sim.record_labels();
            let (mut out, mut aps, mut labels) = (EventBatch::default(), Vec::new(), Vec::new());
            while let Some(f) = frames() {
                sim.process_frame(&f, &mut out, &mut aps).unwrap();
            }
            sim.finish(&mut out);
            sim.take_labels(&mut labels);
            (out, labels)
        };
        let mut src = StimulusSource::new("checker", w, h, duration, 1000.0).unwrap();
        let first = src.next_frame().unwrap().unwrap();
        let mut src = StimulusSource::new("checker", w, h, duration, 1000.0).unwrap();
        let moving = run(&mut || src.next_frame().unwrap(), 1);
        let mut k = 0;
        let still = run(
            &mut || {
                k += 1;
                (k as f64 <= duration * 100.0 + 1.0).then(|| Frame {
                    t_s: (k - 1) as f64 / 100.0,
                    ..first.clone()
                })
            },
            2,
        );
        assert!(
            still.1.iter().all(|&l| l != EventLabel::Signal as u8),
            "a still scene has no signal"
        );
        // Merge by time, labels alongside.
        let (mut mixed, mut labels) = (EventBatch::default(), Vec::new());
        let (mut i, mut j) = (0, 0);
        while i < moving.0.len() || j < still.0.len() {
            let from_moving = j == still.0.len() || (i < moving.0.len() && moving.0.t[i] <= still.0.t[j]);
            let (b, l, n) = if from_moving {
                (&moving.0, &moving.1, &mut i)
            } else {
                (&still.0, &still.1, &mut j)
            };
            mixed.extend_from(b, *n..*n + 1);
            labels.push(l[*n]);
            *n += 1;
        }
        let mut counts = PixelCounts::new(w, h);
        counts.add(&mixed, i64::MIN, i64::MAX);
        let mut d = Denoiser::new(&DenoiseOptions::default(), w, h, &sensor.cfa, Some(&counts)).unwrap();
        let mut score = LabelScore::default();
        for a in (0..mixed.len()).step_by(1 << 16) {
            let mut b = EventBatch::default();
            b.extend_from(&mixed, a..(a + (1 << 16)).min(mixed.len()));
            d.decide(&b);
            score.add(&labels[a..a + b.len()], d.decisions());
        }
        let noise = labels.iter().filter(|&&l| l != 0).count();
        assert!(
            noise > 10_000 && mixed.len() > 20 * noise,
            "{noise} noise events of {}",
            mixed.len()
        );
        let kept = score.signal_kept_fraction.unwrap();
        let removed = score.noise_removed_fraction.unwrap();
        assert!(
            kept >= 0.95 && removed >= 0.80,
            "signal kept {kept}, noise removed {removed}"
        );
    }

    #[test]
    fn hot_removal_needs_counts() {
        let cfa = Cfa::mono();
        assert!(Denoiser::new(&DenoiseOptions::default(), 4, 4, &cfa, None).is_err());
        let c = PixelCounts::new(4, 4);
        assert!(Denoiser::new(&DenoiseOptions::default(), 4, 4, &cfa, Some(&c)).is_ok());
    }
}
