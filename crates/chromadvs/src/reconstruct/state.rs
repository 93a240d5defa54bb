//! The per-pixel state of the chosen method: one variant per [`Method`], built from the checked
//! options by [`State::new`]; the streaming loop ([`super::stream`]) only calls its three methods.
//! A new method is one variant here and one arm in each match.

use super::binning::TimeGrid;
use super::complementary::{Anchor, Complementary};
use super::integrate::Integrator;
use super::learned::LearnedState;
use super::model::ReconSensor;
use super::pipeline::ReconstructOptions;
use super::poisson::PoissonState;
use super::thresholds::Thresholds;
use super::Method;
use crate::error::Result;
use crate::event::EventBatch;
use std::ops::Range;

/// The per-pixel state of the chosen method.
pub(super) enum State {
    Naive(Integrator),
    Poisson(Box<PoissonState>),
    Complementary(Box<Complementary>),
    Learned(Box<LearnedState>),
}

impl State {
    /// The state of `opts.method` for `model`, starting from `init` (one L per pixel) at the first
    /// time of `grid` (the learned method starts blind: it takes no `init`).
    pub fn new(
        opts: &ReconstructOptions,
        model: &ReconSensor,
        init: Vec<f32>,
        thresholds: Thresholds,
        anchor: Anchor,
        grid: &TimeGrid,
    ) -> Result<State> {
        let t0_us = grid.origin_us();
        Ok(match opts.method {
            Method::Naive => State::Naive(Integrator::new(init, thresholds, model.width)),
            Method::Poisson => State::Poisson(Box::new(PoissonState::new(
                model,
                init,
                thresholds,
                &opts.poisson,
                grid.bin_us(),
            )?)),
            Method::Complementary => State::Complementary(Box::new(Complementary::new(
                model,
                init,
                thresholds,
                opts.cutoff_hz,
                anchor,
                t0_us,
            ))),
            Method::Learned => State::Learned(Box::new(LearnedState::new(model, rayon::current_num_threads())?)),
        })
    }

    /// Integrates events `r` of `b` (all in the bin being filled).
    pub fn events(&mut self, b: &EventBatch, r: Range<usize>) {
        match self {
            State::Naive(s) => s.add(b, r),
            State::Poisson(s) => s.events(b, r),
            State::Complementary(s) => s.events(b, r),
            State::Learned(s) => s.events(b, r),
        }
    }

    /// An APS frame's log mosaic, taking effect at `t_us` (only the complementary filter uses it).
    pub fn aps(&mut self, log: &[f32], t_us: i64) {
        if let State::Complementary(s) = self {
            s.set_anchor(log, t_us);
        }
    }

    /// Events the method was given but left out, by stage (the Poisson support test's).
    pub fn dropped(&self) -> Vec<(String, u64)> {
        match self {
            State::Poisson(s) if s.support_window_us() > 0 => vec![(
                format!("poisson support test ({} ms)", s.support_window_us() as f64 / 1000.0),
                s.support_counts().1,
            )],
            _ => Vec::new(),
        }
    }

    /// The reconstructed mosaic log brightness at `t_us`, and the method's own sRGB frame where
    /// it renders its colour itself (the learned method); else the renderer makes it from the log.
    pub fn frame(&mut self, t_us: i64) -> Result<(&[f32], Option<&[u8]>)> {
        Ok(match self {
            State::Naive(s) => (&s.log, None),
            State::Poisson(s) => (s.frame(t_us), None),
            State::Complementary(s) => (s.frame(t_us), None),
            State::Learned(s) => {
                s.frame(t_us)?;
                (s.log(), Some(s.rgb()))
            }
        })
    }
}
