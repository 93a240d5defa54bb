//! The per-row pixel kernels: for one band of rows and one frame interval, turn the new frame into
//! photocurrents and brightness, test every pixel against its thresholds, and time the crossings of
//! the pixels that fire. Two kernels, each compiled alone: [`ideal`] (the paper's Eq. (1) only) and
//! [`general`] (every non-ideality, through [`super::pixel::step`]).

mod general;
mod ideal;

use super::order::KeyCodec;
use super::photocurrent::Photocurrent;
use super::pixel::{Interval, NoiseReset};
use super::EventCounts;
use crate::frames::PixelsView;
use crate::sensor::{Channel, Sensor};

/// The instruction set the kernel is compiled for. Every choice gives identical results: Rust never
/// fuses multiply-adds on its own, and the kernels have no floating-point reductions, so only the
/// vector width changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Isa {
    Portable,
    Avx2,
    Avx512,
}

impl Isa {
    /// The widest instruction set this CPU supports.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::is_x86_feature_detected as has;
            if has!("avx512f") && has!("avx512bw") && has!("avx512dq") && has!("avx512vl") {
                return Isa::Avx512;
            }
            if has!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }

    /// The instruction sets this CPU supports, narrowest first.
    #[cfg(test)]
    pub fn supported() -> Vec<Isa> {
        [Isa::Portable, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .filter(|&i| i <= Isa::detect())
            .collect()
    }
}

/// Per-channel constants of the pixel model.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct ChannelModel {
    /// Nominal ON threshold, log units.
    pub theta_on: f32,
    /// Nominal OFF threshold, log units.
    pub theta_off: f32,
    /// Refractory period, s.
    pub refractory_s: f64,
    /// Photoreceptor cutoff at full scale, Hz (0 = none).
    pub cutoff_hz: f64,
    /// Shot-noise rate in the dark, Hz.
    pub shot_hz: f64,
    /// Event rate of a hot pixel, Hz (0 when the channel has no hot pixels).
    pub hot_hz: f64,
}

/// Everything one band needs about the current interval.
pub(super) struct IntervalCtx<'a> {
    /// Start and length of the interval, µs.
    pub iv: Interval,
    /// Length of the interval, s.
    pub dt_s: f64,
    /// floor(start), µs: event times are packed relative to it.
    pub base_us: i64,
    /// The frame closing the interval.
    pub pixels: PixelsView<'a>,
    /// exp(−λ_max)·2⁶⁴ per channel: a shot-noise candidate exists when the pixel's draw is ≥ this.
    pub shot_threshold: [u64; 4],
    /// Expected shot-noise candidates per pixel in this interval, per channel (λ_max).
    pub shot_lambda: [f64; 4],
    /// Random streams of this frame: shot candidates, their times and polarities, hot-pixel events.
    pub shot_stream: u64,
    pub shot_detail: u64,
    pub hot_stream: u64,
    /// Nominal thresholds per column (ideal kernel).
    pub theta_rows: &'a ThetaRows,
    /// 2π · cutoff_hz per column (a huge value where a channel has no low-pass, so a = 1).
    pub cutoff_rows: &'a ChannelTable,
    /// Some channel has a photoreceptor low-pass.
    pub lowpass: bool,
    /// Input pixels to photocurrent, and the channel of every column.
    pub photo: &'a Photocurrent,
    /// Per-channel model constants, indexed by channel.
    pub channels: &'a [ChannelModel; 4],
    /// Indices of the hot pixels, increasing.
    pub hot: &'a [u32],
    /// ε of L = ln(I + ε).
    pub eps: f32,
    /// Event key packing.
    pub key: KeyCodec,
    /// Events are filed by coarse time slice: slice j holds the times (relative to `base_us`)
    /// j·2^slice_shift to (j + 1)·2^slice_shift − 1 µs.
    pub slice_shift: u32,
    /// Number of slices covering the interval's span.
    pub n_slices: usize,
    /// Sensor width, pixels.
    pub width: usize,
    /// Run the general kernel (some non-ideality is on).
    pub general: bool,
    /// Instruction set of the kernel.
    pub isa: Isa,
}

pub(super) use ideal::exp_for_pretest;

/// A per-channel constant laid out per column, for each row of the CFA tile, so row loops read it
/// as a plain slice (and vectorise).
pub(super) struct ChannelTable {
    rows: Vec<Vec<f32>>,
}

impl ChannelTable {
    pub fn new(sensor: &Sensor, value: impl Fn(Channel) -> f32) -> ChannelTable {
        ChannelTable {
            rows: (0..sensor.cfa.tile_height())
                .map(|y| (0..sensor.width).map(|x| value(sensor.channel_at(x, y))).collect())
                .collect(),
        }
    }

    #[inline]
    pub fn row(&self, y: usize) -> &[f32] {
        &self.rows[y % self.rows.len()]
    }
}

/// Nominal thresholds of every column (the ideal model has no per-pixel mismatch), and the factors
/// of the ideal kernel's linear-domain pre-test; read per row with [`ChannelTable::row`].
pub(super) struct ThetaRows {
    /// θ_ON, log units.
    pub on: ChannelTable,
    /// θ_OFF, log units.
    pub off: ChannelTable,
    /// e^θ_ON · (1 − margin).
    pub pretest_on: ChannelTable,
    /// e^−θ_OFF · (1 + margin).
    pub pretest_off: ChannelTable,
}

impl ThetaRows {
    pub fn new(sensor: &Sensor, channels: &[ChannelModel; 4]) -> ThetaRows {
        let margin = ideal::PRETEST_MARGIN;
        ThetaRows {
            on: ChannelTable::new(sensor, |c| channels[c.index()].theta_on),
            off: ChannelTable::new(sensor, |c| channels[c.index()].theta_off),
            pretest_on: ChannelTable::new(sensor, |c| {
                ((channels[c.index()].theta_on as f64).exp() * (1.0 - margin)) as f32
            }),
            pretest_off: ChannelTable::new(sensor, |c| {
                ((-channels[c.index()].theta_off as f64).exp() * (1.0 + margin)) as f32
            }),
        }
    }
}

/// A horizontal band of the pixel array: rows y0.. with their state.
pub(super) struct Band<'a> {
    pub y0: usize,
    pub state: PixelRows<'a>,
}

/// A band's output and working memory, kept between frames so nothing is reallocated per frame.
#[derive(Default)]
pub(super) struct BandBuffers {
    /// The band's events of this interval as sort keys, filed by coarse time slice (see
    /// [`IntervalCtx::slice_shift`]); in each slice in (y, x) order, each pixel's in time order.
    pub slices: Vec<Vec<u64>>,
    /// Events of this interval per channel and polarity.
    pub counts: EventCounts,
    pub(super) scratch: Scratch,
}

/// Per-row working arrays of the kernels (length: the sensor width, or more).
#[derive(Default)]
pub(super) struct Scratch {
    /// Photocurrent of each pixel of the row (ideal kernel: plus ε).
    current: Vec<f32>,
    /// General kernel: brightness L, L after the low-pass, reference drop from leak, and 1 where a
    /// pixel needs its slow path, per pixel of the row; the shot-noise resets of one pixel; the
    /// row's events as sort keys, in x order, before they are filed by time slice.
    bright: Vec<f32>,
    sig: Vec<f32>,
    drop: Vec<f32>,
    flag: Vec<u8>,
    noise: Vec<NoiseReset>,
    row_keys: Vec<u64>,
    /// Ideal kernel: the candidates' working arrays.
    candidates: ideal::Candidates,
}

impl Scratch {
    fn fit(&mut self, width: usize) {
        for v in [&mut self.current, &mut self.bright, &mut self.sig, &mut self.drop] {
            v.resize(width, 0.0);
        }
        self.flag.resize(width, 0);
        self.candidates.fit(width);
    }
}

impl Band<'_> {
    /// Processes the band's rows into `out` (keys filed by time slice, counts), with the widest
    /// instruction set the CPU has (identical results: Rust never fuses multiply-adds on its own).
    pub fn run(self, ctx: &IntervalCtx<'_>, out: &mut BandBuffers) {
        out.slices.resize_with(ctx.n_slices, Vec::new);
        for s in &mut out.slices {
            s.clear();
        }
        out.counts = EventCounts::default();
        out.scratch.fit(ctx.width);
        match (ctx.isa, ctx.general) {
            // SAFETY: `Isa::detect` chose these only where the CPU supports them.
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx512, true) => unsafe { self.run_avx512::<true>(ctx, out) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx512, false) => unsafe { self.run_avx512::<false>(ctx, out) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, true) => unsafe { self.run_avx2::<true>(ctx, out) },
            #[cfg(target_arch = "x86_64")]
            (Isa::Avx2, false) => unsafe { self.run_avx2::<false>(ctx, out) },
            (_, true) => self.run_portable::<true>(ctx, out),
            (_, false) => self.run_portable::<false>(ctx, out),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl")]
    unsafe fn run_avx512<const GENERAL: bool>(self, ctx: &IntervalCtx<'_>, out: &mut BandBuffers) {
        self.run_portable::<GENERAL>(ctx, out);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2<const GENERAL: bool>(self, ctx: &IntervalCtx<'_>, out: &mut BandBuffers) {
        self.run_portable::<GENERAL>(ctx, out);
    }

    #[inline(always)]
    fn run_portable<const GENERAL: bool>(mut self, ctx: &IntervalCtx<'_>, out: &mut BandBuffers) {
        let width = ctx.width;
        let st = &mut self.state;
        let n_rows = st.reference.len() / width;
        for r in 0..n_rows {
            let y = self.y0 + r;
            let row = r * width..(r + 1) * width;
            if GENERAL {
                general::row(ctx, y, &mut st.rows(row), out);
            } else {
                // The next row's reference, I + ε and e^reference, which its candidates will read
                // at scattered columns: prefetched while this row is processed (a band's first row
                // is not, as bands run in any order).
                let (reference, next_reference) = st.reference[row.start..].split_at_mut(width);
                let (linear, next_linear) = st.signal[row.start..].split_at_mut(width);
                let (exp_reference, next_exp) = st.exp_reference[row.start..].split_at_mut(width);
                let next = (r + 1 < n_rows).then(|| ideal::NextRow {
                    reference: &next_reference[..width],
                    linear: &next_linear[..width],
                    exp_reference: &next_exp[..width],
                });
                ideal::row(
                    ctx,
                    y,
                    ideal::RowState {
                        reference,
                        exp_reference,
                        linear,
                    },
                    next,
                    out,
                );
            }
        }
    }
}

/// The per-pixel state of some rows (a band, or one row of it), row-major. The arrays a model lacks
/// are empty (e.g. `exp_reference` for the general kernel, `leak` without leak).
pub(super) struct PixelRows<'a> {
    /// Memorised reference brightness, log units, in f64 so that threshold steps are exact (see
    /// [`super::pixel`]).
    pub reference: &'a mut [f64],
    pub signal: &'a mut [f32],
    pub exp_reference: &'a mut [f32],
    pub theta_on: &'a [f32],
    pub theta_off: &'a [f32],
    pub leak: &'a [f32],
    pub blind_until: &'a mut [f64],
}

impl PixelRows<'_> {
    /// The state of the pixels `range` (indices within these rows); empty arrays stay empty.
    #[inline(always)]
    pub fn rows(&mut self, range: std::ops::Range<usize>) -> PixelRows<'_> {
        fn part<'a, T>(v: &'a [T], range: &std::ops::Range<usize>) -> &'a [T] {
            if v.is_empty() {
                v
            } else {
                &v[range.clone()]
            }
        }
        fn part_mut<'a, T>(v: &'a mut [T], range: &std::ops::Range<usize>) -> &'a mut [T] {
            if v.is_empty() {
                v
            } else {
                &mut v[range.clone()]
            }
        }
        PixelRows {
            reference: part_mut(self.reference, &range),
            signal: part_mut(self.signal, &range),
            exp_reference: part_mut(self.exp_reference, &range),
            theta_on: part(self.theta_on, &range),
            theta_off: part(self.theta_off, &range),
            leak: part(self.leak, &range),
            blind_until: part_mut(self.blind_until, &range),
        }
    }
}
