//! Row bands: the per-event filters run on both cores by giving each task a horizontal band of the
//! sensor. Every task reads the whole batch but decides only for the events in its own rows, keeping
//! the state of its rows plus a halo of the rows its neighbourhood reaches (updated by the events
//! there, so the halo state is the same as the owner's). A decision depends only on the events in
//! its neighbourhood, in stream order, so the output is the same for any number of bands.

use crate::event::EventBatch;
use rayon::prelude::*;

/// Batches smaller than this are run band by band on the calling thread (same result).
const PARALLEL_MIN_EVENTS: usize = 4096;
/// Fewest rows a band owns.
const MIN_BAND_ROWS: usize = 8;

/// Rows `[y0, y1)` of each band for a sensor `height` rows high, one band per rayon thread.
pub(super) fn split(height: usize) -> Vec<(usize, usize)> {
    let parts = rayon::current_num_threads().min(height / MIN_BAND_ROWS).max(1);
    (0..parts)
        .map(|b| (b * height / parts, (b + 1) * height / parts))
        .collect()
}

/// One band's part of a filter.
pub(super) trait Band: Send {
    /// Decides for the events of `batch` still kept (`keep`) in its rows, pushing the index of each
    /// event it removes to `removed`.
    fn run(&mut self, batch: &EventBatch, keep: &[bool], removed: &mut Vec<u32>);
}

/// The bands of one filter and their scratch lists.
pub(super) struct Bands<B> {
    bands: Vec<B>,
    removed: Vec<Vec<u32>>,
}

impl<B: Band> Bands<B> {
    /// Bands made by `make(y0, y1)` for each row range of [`split`].
    pub fn new(height: usize, make: impl Fn(usize, usize) -> B) -> Bands<B> {
        let bands: Vec<B> = split(height).into_iter().map(|(a, b)| make(a, b)).collect();
        let removed = bands.iter().map(|_| Vec::new()).collect();
        Bands { bands, removed }
    }

    /// Runs every band over `batch`; clears `keep` for the events they remove and returns how many.
    pub fn run(&mut self, batch: &EventBatch, keep: &mut [bool]) -> u64 {
        let shared: &[bool] = keep;
        if self.bands.len() == 1 || batch.len() < PARALLEL_MIN_EVENTS {
            for (b, r) in self.bands.iter_mut().zip(&mut self.removed) {
                b.run(batch, shared, r);
            }
        } else {
            self.bands
                .par_iter_mut()
                .zip(self.removed.par_iter_mut())
                .for_each(|(b, r)| b.run(batch, shared, r));
        }
        let mut n = 0;
        for r in &mut self.removed {
            for &i in r.iter() {
                keep[i as usize] = false;
            }
            n += r.len() as u64;
            r.clear();
        }
        n
    }
}
