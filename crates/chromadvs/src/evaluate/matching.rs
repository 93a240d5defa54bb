//! Pairing of reconstructed frames with truth frames by time.
//!
//! Each reconstruction frame is paired with the truth frame nearest to it in time (a tie goes to
//! the earlier truth frame, as in EVREAL's `get_closest_frame_index`), and the pair is kept when
//! the two times differ by at most the tolerance (default [`DEFAULT_TOLERANCE_S`], EVREAL's
//! `ts_tol_ms` = 1 ms). Reconstruction frames with no truth frame that close are left out and
//! counted. Matching is one to one: when several reconstruction frames fall within the tolerance of
//! the same truth frame, only the nearest one (the earlier on a tie) is paired with it, so no truth
//! frame is scored twice.
//!
//! Times are seconds; `timestamps.txt` stores them to the nanosecond, so the comparison allows
//! [`TIME_SLACK_S`] on top of the tolerance to absorb the decimal-to-binary rounding of two
//! such times (0.003 − 0.002 is not exactly 0.001 in binary).

/// Default tolerance, seconds (1 ms).
pub const DEFAULT_TOLERANCE_S: f64 = 1e-3;
/// Rounding allowance added to the tolerance, seconds (1 ns, the resolution of `timestamps.txt`).
pub const TIME_SLACK_S: f64 = 1e-9;

/// One reconstruction frame paired with a truth frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FramePair {
    /// Index of the reconstruction frame (line of its `timestamps.txt`, from 0).
    pub recon: usize,
    /// Index of the truth frame.
    pub truth: usize,
    /// Reconstruction time minus truth time, seconds.
    pub dt_s: f64,
}

/// The index of the element of `sorted` (non-decreasing) nearest to `t`; ties go to the earlier
/// one. None for an empty slice.
pub fn nearest(sorted: &[f64], t: f64) -> Option<usize> {
    if sorted.is_empty() {
        return None;
    }
    let pos = sorted.partition_point(|&v| v < t);
    if pos == 0 {
        return Some(0);
    }
    if pos == sorted.len() {
        return Some(pos - 1);
    }
    let (before, after) = (sorted[pos - 1], sorted[pos]);
    Some(if after - t < t - before { pos } else { pos - 1 })
}

/// Pairs every reconstruction time in `recon` with the nearest time in `truth` (non-decreasing)
/// within `tolerance_s` seconds. Returns the pairs in reconstruction order.
pub fn match_by_time(truth: &[f64], recon: &[f64], tolerance_s: f64) -> Vec<FramePair> {
    let candidates = recon.iter().enumerate().filter_map(|(r, &t)| {
        let k = nearest(truth, t)?;
        let dt = t - truth[k];
        (dt.abs() <= tolerance_s + TIME_SLACK_S).then_some(FramePair {
            recon: r,
            truth: k,
            dt_s: dt,
        })
    });
    // Times are sorted, so the candidates of one truth frame are consecutive: keep the nearest.
    let mut out: Vec<FramePair> = Vec::new();
    for p in candidates {
        match out.last_mut() {
            Some(last) if last.truth == p.truth => {
                if p.dt_s.abs() < last.dt_s.abs() {
                    *last = p;
                }
            }
            _ => out.push(p),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_with_ties_to_earlier() {
        let t = [0.0, 1.0, 2.0];
        assert_eq!(nearest(&t, -5.0), Some(0));
        assert_eq!(nearest(&t, 0.4), Some(0));
        assert_eq!(nearest(&t, 0.5), Some(0));
        assert_eq!(nearest(&t, 0.6), Some(1));
        assert_eq!(nearest(&t, 9.0), Some(2));
        assert_eq!(nearest(&[], 1.0), None);
    }

    /// Truth at 1 kHz, reconstruction at 500 Hz offset by 0.3 ms: every reconstruction frame meets
    /// the truth frame 0.3 ms before it.
    #[test]
    fn finer_truth() {
        let truth: Vec<f64> = (0..100).map(|k| k as f64 * 1e-3).collect();
        let recon: Vec<f64> = (0..50).map(|k| k as f64 * 2e-3 + 3e-4).collect();
        let m = match_by_time(&truth, &recon, DEFAULT_TOLERANCE_S);
        assert_eq!(m.len(), 50);
        for p in &m {
            assert_eq!(p.truth, 2 * p.recon);
            assert!((p.dt_s - 3e-4).abs() < 1e-12);
        }
    }

    /// Truth at 100 Hz, reconstruction at 500 Hz: only the reconstruction frames within 1 ms of a
    /// truth frame count (one in five here); the boundary case of exactly 1 ms counts.
    #[test]
    fn coarser_truth_and_tolerance_boundary() {
        let truth: Vec<f64> = (0..10).map(|k| k as f64 * 0.01).collect();
        let recon: Vec<f64> = (0..50).map(|k| k as f64 * 0.002).collect();
        let m = match_by_time(&truth, &recon, DEFAULT_TOLERANCE_S);
        assert_eq!(
            m.iter().map(|p| p.recon).collect::<Vec<_>>(),
            (0..50).step_by(5).collect::<Vec<_>>()
        );
        let m = match_by_time(&[0.002], &[0.003, 0.0031], 0.001);
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].recon, 0);
    }

    /// Two reconstruction frames within the tolerance of one truth frame: only the nearer is
    /// scored, so 120 truth frames are matched at most 120 times.
    #[test]
    fn one_to_one() {
        let m = match_by_time(&[0.010, 0.020], &[0.0095, 0.0101, 0.0199, 0.0204], 0.001);
        assert_eq!(
            m.iter().map(|p| (p.recon, p.truth)).collect::<Vec<_>>(),
            vec![(1, 0), (2, 1)]
        );
        // A tie goes to the earlier reconstruction frame.
        let m = match_by_time(&[0.5], &[0.25, 0.75], 0.3);
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].recon, 0);
        let truth: Vec<f64> = (0..120).map(|k| k as f64 / 30.0).collect();
        let recon: Vec<f64> = (0..122).map(|k| k as f64 * (119.0 / 30.0) / 121.0).collect();
        let m = match_by_time(&truth, &recon, 0.02);
        assert!(m.len() <= 120);
        let mut seen = std::collections::HashSet::new();
        assert!(m.iter().all(|p| seen.insert(p.truth)));
    }

    #[test]
    fn nothing_in_range() {
        assert!(match_by_time(&[0.0, 0.001], &[5.0], DEFAULT_TOLERANCE_S).is_empty());
        assert!(match_by_time(&[], &[0.0], DEFAULT_TOLERANCE_S).is_empty());
    }
}
