//! The paper's computational approach (Sec. III.B): gradient-domain reconstruction with a Poisson
//! solver, per CFA sub-lattice.
//!
//! Each tile position of the CFA (R, G₁, G₂, B of a Bayer tile; R, G, B, W of `RG/BW`) forms a
//! regular sub-image of pixels of one channel, 2 pixels apart; every step below runs on each
//! sub-image, in log brightness, and the results are put back into the mosaic for demosaicking and
//! colour as in the naive method.
//!
//! 1. The noisy estimate I₀: events are integrated from the initial frame as in the naive method, but
//!    only events supported by the time surface ([`super::timesurface`]): an event counts when a
//!    neighbouring pixel fired within `--support-ms` of it (by default two output frame intervals,
//!    at least 10 ms),
//!    so shot noise, leak events and hot pixels, which fire alone, are left out; the events it
//!    leaves out are counted in the run's summary.
//! 2. The gradient G₀ = ∇I₀ (forward differences), the paper's gradient "computed from the event
//!    time surface", containing the noise that survived step 1.
//! 3. Iterate (`--iterations N`, `--blend b`): clean G by soft-thresholding each component at
//!    `--shrink` thresholds (small gradients are where per-pixel noise and threshold mismatch live;
//!    edges are large), solve the Poisson equation ∇²I = div G (or the screened form below) with the
//!    DCT, re-derive ∇I, and blend: G ← b ∇I + (1 − b) G₀.
//!
//!    Without the cleaning step the paper's loop is a fixed point after the first solve: the solve
//!    depends only on the curl-free part of G, and blending with G₀ leaves that part unchanged. The
//!    soft threshold is the nonlinearity that lets iteration make progress (an iterative
//!    shrinkage/projection scheme for a sparse-gradient prior).
//! 4. The solve: with `--screen λ` > 0, the screened Poisson equation of Bhat et al. (2008),
//!    (λ − ∇²) I = λ I₀ − div G, the minimiser of λ‖I − I₀‖² + ‖∇I − G‖², which keeps the result near
//!    the naive estimate; with λ = 0 the plain Poisson equation, its free constant set so that the
//!    mean of I equals the mean of I₀. Both are solved exactly by one DCT-II / DCT-III pair with
//!    Neumann boundaries: the Laplacian of forward differences with zero boundary flux has the
//!    eigenvalues (2 cos(π k / n_x) − 2) + (2 cos(π l / n_y) − 2) on the DCT-II basis.
//!
//! The one-shot screened Poisson form is `--iterations 1 --screen λ` with `--shrink`; with
//! `--shrink 0` it returns I₀ exactly (G₀ is already a gradient).

use super::model::ReconSensor;
use super::thresholds::Thresholds;
use super::timesurface::SupportFilter;
use crate::error::{Error, Result};
use crate::event::EventBatch;
use rayon::prelude::*;
use rustdct::{DctPlanner, TransformType2And3};
use std::ops::Range;
use std::sync::Arc;

/// Default support window in output frame intervals.
pub const SUPPORT_BINS: f64 = 2.0;
/// Shortest default support window, µs: the fixed window of before, which suits short bins
/// (at 2 ms bins, 4 ms left out 6.2 % of an ideal moving scene's events and cost 3.4 dB PSNR).
pub const MIN_SUPPORT_US: i64 = 10_000;

/// Settings of the computational method.
#[derive(Clone, Debug, PartialEq)]
pub struct PoissonOptions {
    /// `--iterations`: solve / re-derive / blend rounds (≥ 1).
    pub iterations: usize,
    /// `--blend`: weight b of the re-derived gradient against the noisy one, 0..=1.
    pub blend: f64,
    /// `--screen`: λ of the screened Poisson equation, per pixel² (0: plain Poisson).
    pub screen: f64,
    /// `--shrink`: soft threshold of the gradient cleaning, in units of the channel's mean threshold
    /// (θ_ON + θ_OFF) / 2 (0: no cleaning).
    pub shrink: f64,
    /// `--support-ms` as µs: window of the time-surface support test (0: keep every event; None:
    /// [`SUPPORT_BINS`] output frame intervals, see [`PoissonOptions::support_for`]).
    pub support_us: Option<i64>,
}

impl Default for PoissonOptions {
    fn default() -> Self {
        PoissonOptions {
            iterations: 5,
            blend: 0.5,
            screen: 0.2,
            shrink: 0.5,
            support_us: None,
        }
    }
}

impl PoissonOptions {
    /// Checks ranges.
    pub fn validate(&self) -> Result<()> {
        if self.iterations == 0 || self.iterations > 1000 {
            return Err(Error::param(
                "--iterations",
                format!("{} (must be 1 to 1000)", self.iterations),
            ));
        }
        if !(0.0..=1.0).contains(&self.blend) {
            return Err(Error::param("--blend", format!("{} (must be in 0..1)", self.blend)));
        }
        if !(self.screen >= 0.0 && self.screen.is_finite()) {
            return Err(Error::param("--screen", format!("{} (must be >= 0)", self.screen)));
        }
        if !(self.shrink >= 0.0 && self.shrink.is_finite()) {
            return Err(Error::param("--shrink", format!("{} (must be >= 0)", self.shrink)));
        }
        if self.support_us.is_some_and(|w| w < 0) {
            return Err(Error::param("--support-ms", "must be >= 0"));
        }
        Ok(())
    }

    /// The support window, µs, for output frames `frame_us` apart: `--support-ms`, or by default
    /// [`SUPPORT_BINS`] frame intervals, at least [`MIN_SUPPORT_US`]. A scene's change between two
    /// video frames reaches neighbouring pixels anywhere within that interval, so a fixed window
    /// shorter than it drops real events (10 ms dropped 7.8 % of an ideal 30 frames/s video).
    pub fn support_for(&self, frame_us: f64) -> i64 {
        self.support_us
            .unwrap_or_else(|| ((SUPPORT_BINS * frame_us).round() as i64).max(MIN_SUPPORT_US))
    }
}

/// An exact DCT Poisson solver on an `nx × ny` grid with Neumann boundaries.
pub struct DctPoisson {
    nx: usize,
    ny: usize,
    row: Arc<dyn TransformType2And3<f32>>,
    col: Arc<dyn TransformType2And3<f32>>,
    /// Eigenvalues of the Neumann Laplacian, −(2 − 2cos(πk/nx)) − (2 − 2cos(πl/ny)), in the
    /// transposed (column-major) layout of the spectrum.
    lambda: Vec<f32>,
    buf: Vec<f32>,
    tbuf: Vec<f32>,
    scratch: Vec<f32>,
}

impl DctPoisson {
    /// A solver for an `nx × ny` grid (both ≥ 1).
    pub fn new(nx: usize, ny: usize) -> DctPoisson {
        let mut planner = DctPlanner::new();
        let row = planner.plan_dct2(nx);
        let col = planner.plan_dct2(ny);
        let mut lambda = vec![0.0f32; nx * ny];
        for k in 0..nx {
            let lx = 2.0 * (std::f64::consts::PI * k as f64 / nx as f64).cos() - 2.0;
            for l in 0..ny {
                let ly = 2.0 * (std::f64::consts::PI * l as f64 / ny as f64).cos() - 2.0;
                lambda[k * ny + l] = (lx + ly) as f32;
            }
        }
        let scratch_len = row.get_scratch_len().max(col.get_scratch_len());
        DctPoisson {
            nx,
            ny,
            row,
            col,
            lambda,
            buf: vec![0.0; nx * ny],
            tbuf: vec![0.0; nx * ny],
            scratch: vec![0.0; scratch_len],
        }
    }

    /// Solves (λ − ∇²) I = λ I₀ − div G with `div` = div G (row-major nx × ny), into `out`. With
    /// `screen` = 0 the DC term is set so that mean(I) = mean(I₀).
    pub fn solve(&mut self, div: &[f32], i0: &[f32], screen: f32, out: &mut [f32]) {
        let (nx, ny) = (self.nx, self.ny);
        let n = nx * ny;
        for k in 0..n {
            self.buf[k] = screen * i0[k] - div[k];
        }
        // Forward 2-D DCT-II: rows, transpose, rows (the columns).
        for r in self.buf.chunks_exact_mut(nx) {
            self.row.process_dct2_with_scratch(r, &mut self.scratch);
        }
        transpose(&self.buf, &mut self.tbuf, nx, ny);
        for c in self.tbuf.chunks_exact_mut(ny) {
            self.col.process_dct2_with_scratch(c, &mut self.scratch);
        }
        // Divide by the operator's eigenvalues (tbuf[k * ny + l] is frequency (k, l)).
        for (v, &lam) in self.tbuf.iter_mut().zip(&self.lambda) {
            let d = screen - lam;
            *v = if d > 0.0 { *v / d } else { 0.0 };
        }
        if screen == 0.0 {
            // The DC of the unnormalised DCT-II is the sum; the inverse maps it back to the mean.
            self.tbuf[0] = i0.iter().map(|&v| v as f64).sum::<f64>() as f32;
        }
        // Inverse: DCT-III on columns, transpose back, DCT-III on rows, scale by 2/n per axis.
        for c in self.tbuf.chunks_exact_mut(ny) {
            self.col.process_dct3_with_scratch(c, &mut self.scratch);
        }
        transpose(&self.tbuf, &mut self.buf, ny, nx);
        for r in self.buf.chunks_exact_mut(nx) {
            self.row.process_dct3_with_scratch(r, &mut self.scratch);
        }
        let scale = 4.0 / n as f32;
        for (o, &v) in out.iter_mut().zip(&self.buf) {
            *o = v * scale;
        }
    }
}

/// `src` is `rows × cols` stored row-major as `cols` per row... here: src has rows of length `w`
/// and `h` rows; dst gets rows of length `h` and `w` rows.
fn transpose(src: &[f32], dst: &mut [f32], w: usize, h: usize) {
    const B: usize = 16;
    for by in (0..h).step_by(B) {
        for bx in (0..w).step_by(B) {
            for y in by..(by + B).min(h) {
                for x in bx..(bx + B).min(w) {
                    dst[x * h + y] = src[y * w + x];
                }
            }
        }
    }
}

/// Forward-difference gradient with zero flux across the last column and row.
pub fn gradient(i: &[f32], nx: usize, ny: usize, gx: &mut [f32], gy: &mut [f32]) {
    for y in 0..ny {
        for x in 0..nx {
            let k = y * nx + x;
            gx[k] = if x + 1 < nx { i[k + 1] - i[k] } else { 0.0 };
            gy[k] = if y + 1 < ny { i[k + nx] - i[k] } else { 0.0 };
        }
    }
}

/// Divergence by backward differences (the adjoint of [`gradient`], so div ∇ is the Neumann
/// Laplacian the DCT diagonalises).
pub fn divergence(gx: &[f32], gy: &[f32], nx: usize, ny: usize, div: &mut [f32]) {
    for y in 0..ny {
        for x in 0..nx {
            let k = y * nx + x;
            let mut d = gx[k] + gy[k];
            if x > 0 {
                d -= gx[k - 1];
            }
            if y > 0 {
                d -= gy[k - nx];
            }
            div[k] = d;
        }
    }
}

/// Soft threshold: shrinks |v| by `t`, keeping the sign.
#[inline]
fn shrink(v: f32, t: f32) -> f32 {
    if v > t {
        v - t
    } else if v < -t {
        v + t
    } else {
        0.0
    }
}

/// One CFA tile position's sub-image and its buffers.
struct SubLattice {
    /// Offset of the sub-lattice in the tile.
    ox: usize,
    oy: usize,
    nx: usize,
    ny: usize,
    /// Soft threshold, log units.
    shrink: f32,
    solver: DctPoisson,
    i0: Vec<f32>,
    i: Vec<f32>,
    g0x: Vec<f32>,
    g0y: Vec<f32>,
    gx: Vec<f32>,
    gy: Vec<f32>,
    div: Vec<f32>,
}

impl SubLattice {
    fn run(&mut self, opts: &PoissonOptions) {
        let (nx, ny) = (self.nx, self.ny);
        gradient(&self.i0, nx, ny, &mut self.g0x, &mut self.g0y);
        self.gx.copy_from_slice(&self.g0x);
        self.gy.copy_from_slice(&self.g0y);
        let b = opts.blend as f32;
        for it in 0..opts.iterations {
            if self.shrink > 0.0 {
                for v in self.gx.iter_mut().chain(self.gy.iter_mut()) {
                    *v = shrink(*v, self.shrink);
                }
            }
            divergence(&self.gx, &self.gy, nx, ny, &mut self.div);
            self.solver.solve(&self.div, &self.i0, opts.screen as f32, &mut self.i);
            if it + 1 < opts.iterations {
                gradient(&self.i, nx, ny, &mut self.gx, &mut self.gy);
                for (g, g0) in self.gx.iter_mut().zip(&self.g0x) {
                    *g = b * *g + (1.0 - b) * g0;
                }
                for (g, g0) in self.gy.iter_mut().zip(&self.g0y) {
                    *g = b * *g + (1.0 - b) * g0;
                }
            }
        }
    }
}

/// State of the computational method: the supported-event integration and the per-sub-lattice
/// solvers.
pub struct PoissonState {
    width: usize,
    height: usize,
    opts: PoissonOptions,
    thresholds: Thresholds,
    /// I₀ over the whole mosaic.
    log: Vec<f32>,
    filter: Option<SupportFilter>,
    lattices: Vec<SubLattice>,
    tile: (usize, usize),
    out: Vec<f32>,
}

impl PoissonState {
    /// Starts from `init` with per-pixel `thresholds`, for output frames `frame_us` apart (the
    /// default support window follows them).
    pub fn new(
        model: &ReconSensor,
        init: Vec<f32>,
        thresholds: Thresholds,
        opts: &PoissonOptions,
        frame_us: f64,
    ) -> Result<PoissonState> {
        opts.validate()?;
        let (w, h) = (model.width, model.height);
        let (tw, th) = (model.cfa.tile_width(), model.cfa.tile_height());
        let mut lattices = Vec::new();
        for oy in 0..th.min(h) {
            for ox in 0..tw.min(w) {
                let nx = (w - ox).div_ceil(tw);
                let ny = (h - oy).div_ceil(th);
                let ch = model.cfa.channel_at(ox, oy).index();
                let mean_theta = 0.5 * (model.theta_on[ch] + model.theta_off[ch]);
                let n = nx * ny;
                lattices.push(SubLattice {
                    ox,
                    oy,
                    nx,
                    ny,
                    shrink: (opts.shrink * mean_theta) as f32,
                    solver: DctPoisson::new(nx, ny),
                    i0: vec![0.0; n],
                    i: vec![0.0; n],
                    g0x: vec![0.0; n],
                    g0y: vec![0.0; n],
                    gx: vec![0.0; n],
                    gy: vec![0.0; n],
                    div: vec![0.0; n],
                });
            }
        }
        Ok(PoissonState {
            width: w,
            height: h,
            opts: opts.clone(),
            thresholds,
            out: init.clone(),
            log: init,
            filter: {
                let window = opts.support_for(frame_us);
                (window > 0).then(|| SupportFilter::new(w, h, window))
            },
            lattices,
            tile: (tw, th),
        })
    }

    /// Integrates events `range` of `batch` (supported ones only, when the support test is on).
    pub fn events(&mut self, batch: &EventBatch, range: Range<usize>) {
        match &mut self.filter {
            Some(f) => f.events(batch, range, &self.thresholds, &mut self.log),
            None => {
                let w = self.width;
                for i in range {
                    let k = batch.y[i] as usize * w + batch.x[i] as usize;
                    if let Some(l) = self.log.get_mut(k) {
                        *l += if batch.p[i] {
                            self.thresholds.on[k]
                        } else {
                            -self.thresholds.off[k]
                        };
                    }
                }
            }
        }
    }

    /// The reconstructed mosaic log brightness now.
    pub fn frame(&mut self, _t_us: i64) -> &[f32] {
        let (w, (tw, th)) = (self.width, self.tile);
        let log = &self.log;
        for s in &mut self.lattices {
            for y in 0..s.ny {
                for x in 0..s.nx {
                    s.i0[y * s.nx + x] = log[(s.oy + y * th) * w + s.ox + x * tw];
                }
            }
        }
        let opts = &self.opts;
        self.lattices.par_iter_mut().for_each(|s| s.run(opts));
        for s in &self.lattices {
            for y in 0..s.ny {
                for x in 0..s.nx {
                    self.out[(s.oy + y * th) * w + s.ox + x * tw] = s.i[y * s.nx + x];
                }
            }
        }
        let _ = self.height;
        &self.out
    }

    /// Events kept and discarded by the support test (those still waiting for support count as
    /// discarded).
    pub fn support_counts(&self) -> (u64, u64) {
        self.filter.as_ref().map_or((0, 0), |f| f.counts())
    }

    /// The support test's window, µs (0: off).
    pub fn support_window_us(&self) -> i64 {
        self.filter.as_ref().map_or(0, |f| f.window_us())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default window follows the output frame interval, never below the old fixed 10 ms; a
    /// window given is used as it is (0: off).
    #[test]
    fn the_default_support_window_follows_the_frame_interval() {
        let d = PoissonOptions::default();
        assert_eq!(d.support_for(2_000.0), 10_000);
        assert_eq!(d.support_for(1e6 / 29.97), 66_733);
        let set = |ms: i64| PoissonOptions {
            support_us: Some(ms * 1000),
            ..PoissonOptions::default()
        };
        assert_eq!(set(0).support_for(1e6 / 29.97), 0);
        assert_eq!(set(3).support_for(1e6 / 29.97), 3_000);
    }

    fn field(nx: usize, ny: usize) -> Vec<f32> {
        (0..nx * ny)
            .map(|k| {
                let (x, y) = ((k % nx) as f32, (k / nx) as f32);
                (0.3 * x).sin() + 0.1 * y * y / ny as f32 + if x > 4.0 { 0.5 } else { 0.0 }
            })
            .collect()
    }

    #[test]
    fn poisson_recovers_a_field_from_its_own_gradient() {
        // ∇²I = div ∇I has I as its solution up to a constant; the mean is pinned to I₀'s.
        for (nx, ny) in [(13, 7), (16, 16), (1, 9), (173, 130)] {
            let truth = field(nx, ny);
            let (mut gx, mut gy, mut div) = (vec![0.0; nx * ny], vec![0.0; nx * ny], vec![0.0; nx * ny]);
            gradient(&truth, nx, ny, &mut gx, &mut gy);
            divergence(&gx, &gy, nx, ny, &mut div);
            let mut s = DctPoisson::new(nx, ny);
            let mut out = vec![0.0; nx * ny];
            s.solve(&div, &truth, 0.0, &mut out);
            let worst = out.iter().zip(&truth).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(worst < 2e-3, "{nx}x{ny}: {worst}");
        }
    }

    #[test]
    fn screened_solve_minimises_the_energy() {
        // With G = 0 the screened solution satisfies (λ − ∇²) I = λ I₀ exactly: check the residual.
        let (nx, ny) = (11, 6);
        let i0 = field(nx, ny);
        let zero = vec![0.0; nx * ny];
        let lam = 0.7f32;
        let mut s = DctPoisson::new(nx, ny);
        let mut out = vec![0.0; nx * ny];
        s.solve(&zero, &i0, lam, &mut out);
        let (mut gx, mut gy, mut lap) = (zero.clone(), zero.clone(), zero.clone());
        gradient(&out, nx, ny, &mut gx, &mut gy);
        divergence(&gx, &gy, nx, ny, &mut lap);
        for k in 0..nx * ny {
            let r = lam * out[k] - lap[k] - lam * i0[k];
            assert!(r.abs() < 1e-4, "residual {r} at {k}");
        }
    }

    #[test]
    fn without_cleaning_the_paper_loop_returns_the_noisy_estimate() {
        // G₀ = ∇I₀ is conservative, so projecting and blending changes nothing: I = I₀.
        let (nx, ny) = (9, 8);
        let i0 = field(nx, ny);
        let n = nx * ny;
        let mut s = SubLattice {
            ox: 0,
            oy: 0,
            nx,
            ny,
            shrink: 0.0,
            solver: DctPoisson::new(nx, ny),
            i0: i0.clone(),
            i: vec![0.0; n],
            g0x: vec![0.0; n],
            g0y: vec![0.0; n],
            gx: vec![0.0; n],
            gy: vec![0.0; n],
            div: vec![0.0; n],
        };
        let opts = PoissonOptions {
            iterations: 4,
            shrink: 0.0,
            screen: 0.0,
            ..Default::default()
        };
        s.run(&opts);
        let worst = s.i.iter().zip(&i0).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
        assert!(worst < 1e-3, "{worst}");
    }

    #[test]
    fn cleaning_removes_an_isolated_spike_but_keeps_a_step() {
        // A step of 2.0 (an edge) plus a single-pixel spike of 0.2 (one noise event): soft
        // thresholds of 0.15 shrink the spike's four small gradients and barely touch the step.
        let (nx, ny) = (16, 12);
        let mut i0: Vec<f32> = (0..nx * ny).map(|k| if k % nx >= 8 { 2.0 } else { 0.0 }).collect();
        i0[5 * nx + 3] += 0.2;
        let n = nx * ny;
        let mut s = SubLattice {
            ox: 0,
            oy: 0,
            nx,
            ny,
            shrink: 0.15,
            solver: DctPoisson::new(nx, ny),
            i0: i0.clone(),
            i: vec![0.0; n],
            g0x: vec![0.0; n],
            g0y: vec![0.0; n],
            gx: vec![0.0; n],
            gy: vec![0.0; n],
            div: vec![0.0; n],
        };
        s.run(&PoissonOptions {
            iterations: 3,
            screen: 0.05,
            shrink: 1.0,
            ..Default::default()
        });
        let spike = s.i[5 * nx + 3] - s.i[5 * nx + 2];
        assert!(spike.abs() < 0.1, "spike {spike}");
        let step = s.i[5 * nx + 8] - s.i[5 * nx + 7];
        assert!(step > 1.5, "step {step}");
    }
}
