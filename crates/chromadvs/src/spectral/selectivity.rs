//! How well a sensor's colour channels tell the ColorChecker's colours apart under an illuminant
//! (the paper's remark that an NIR-blocking filter "could increase color selectivity").
//!
//! The response matrix P is 24 × K (K = the channels of the sensor's CFA): P[i][c] is patch i's
//! photocurrent on channel c divided by that of a perfect white, P[i][c] = ∫ ρ_i S QE_c dλ /
//! ∫ S QE_c dλ over 300–1100 nm (so every channel is white balanced to 1). Two figures:
//!
//! * **condition number** κ = σ_max / σ_min of the singular values of the colour columns (R, G, B)
//!   of P: how much measurement noise is amplified when the patches' colours are recovered from the
//!   channels (1 is perfect; channels that see the same thing make σ_min, and so 1/κ, go to 0). The
//!   W channel is left out of this figure on purpose: an unfiltered pixel sees roughly the sum of
//!   the filtered ones, so any filter that makes R, G and B more distinct also makes W more nearly
//!   their combination, and κ of all four columns rises (it is given too, as `condition_number_all`);
//! * **chromaticity spread**: with r = R / (R + G + B), g = G / (R + G + B) from the white-balanced
//!   R, G, B responses, the root-mean-square distance of the 24 patches' (r, g) from their mean
//!   (0 when the channels cannot tell colours apart; larger is more selective).

use super::{reflectance, Illuminant, Spectrum};
use crate::sensor::{Channel, Sensor};

/// The selectivity of a sensor under one illuminant.
#[derive(Clone, Debug, PartialEq)]
pub struct Selectivity {
    /// The channels, in the column order of `response`.
    pub channels: Vec<Channel>,
    /// 24 rows (patches in chart order) of white-balanced responses.
    pub response: Vec<Vec<f64>>,
    /// κ of the R, G, B columns, dimensionless; None without R, G and B channels.
    pub condition_number: Option<f64>,
    /// κ of every column (W included), dimensionless.
    pub condition_number_all: f64,
    /// RMS spread of the (r, g) chromaticities; None without R, G and B channels.
    pub chromaticity_spread: Option<f64>,
}

/// The selectivity of `sensor` (its CFA's channels and QE, with any IR cut already applied) for
/// the 24 ColorChecker reflectances under `illuminant`.
pub fn selectivity(sensor: &Sensor, illuminant: Illuminant) -> Selectivity {
    let patches = reflectance::colorchecker();
    selectivity_of(sensor, &illuminant.spectrum(), &patches)
}

/// [`selectivity`] for any reflectances under the spectrum `light`.
pub fn selectivity_of(sensor: &Sensor, light: &Spectrum, reflectances: &[Spectrum]) -> Selectivity {
    let channels: Vec<Channel> = Channel::ALL
        .into_iter()
        .filter(|c| sensor.cfa.channels().contains(c))
        .collect();
    let qe: Vec<Spectrum> = channels
        .iter()
        .map(|&c| Spectrum::from_fn(|nm| sensor.qe.value(c, nm)))
        .collect();
    let white: Vec<f64> = qe.iter().map(|q| light.dot(q)).collect();
    let response: Vec<Vec<f64>> = reflectances
        .iter()
        .map(|r| {
            let radiance = light.times(r);
            qe.iter()
                .zip(&white)
                .map(|(q, w)| if *w > 0.0 { radiance.dot(q) / w } else { 0.0 })
                .collect()
        })
        .collect();
    let condition_number_all = condition_number(&response);
    let idx = |c| channels.iter().position(|&x| x == c);
    let rgb = match (idx(Channel::R), idx(Channel::G), idx(Channel::B)) {
        (Some(r), Some(g), Some(b)) => Some([r, g, b]),
        _ => None,
    };
    let colour_columns = |cols: [usize; 3]| -> Vec<Vec<f64>> {
        response
            .iter()
            .map(|row| cols.iter().map(|&k| row[k]).collect())
            .collect()
    };
    Selectivity {
        condition_number: rgb.map(|cols| condition_number(&colour_columns(cols))),
        chromaticity_spread: rgb.map(|cols| spread(&response, cols)),
        channels,
        response,
        condition_number_all,
    }
}

/// RMS distance of the rows' (r, g) chromaticities from their mean.
fn spread(rows: &[Vec<f64>], [r, g, b]: [usize; 3]) -> f64 {
    let xy: Vec<(f64, f64)> = rows
        .iter()
        .map(|p| {
            let s = p[r] + p[g] + p[b];
            (p[r] / s, p[g] / s)
        })
        .collect();
    let n = xy.len() as f64;
    let (mx, my) = xy.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
    (xy.iter().map(|p| (p.0 - mx).powi(2) + (p.1 - my).powi(2)).sum::<f64>() / n).sqrt()
}

/// σ_max / σ_min of a matrix with more rows than columns (∞ when it is rank-deficient), from the
/// eigenvalues of PᵀP.
pub fn condition_number(rows: &[Vec<f64>]) -> f64 {
    let k = rows.first().map_or(0, Vec::len);
    let mut a = vec![vec![0.0; k]; k];
    for r in rows {
        for i in 0..k {
            for j in 0..k {
                a[i][j] += r[i] * r[j];
            }
        }
    }
    let eig = symmetric_eigenvalues(a);
    let max = eig.iter().cloned().fold(0.0, f64::max);
    let min = eig.iter().cloned().fold(f64::INFINITY, f64::min);
    if min <= max * 1e-15 {
        f64::INFINITY
    } else {
        (max / min).sqrt()
    }
}

/// Eigenvalues of a small symmetric matrix by cyclic Jacobi rotations.
fn symmetric_eigenvalues(mut a: Vec<Vec<f64>>) -> Vec<f64> {
    let n = a.len();
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j].powi(2))
            .sum();
        let diag: f64 = (0..n).map(|i| a[i][i].powi(2)).sum();
        if off <= 1e-30 * diag.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                if a[p][q] == 0.0 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let (c, s) = (1.0 / (t * t + 1.0).sqrt(), t / (t * t + 1.0).sqrt());
                // A ← Jᵀ A J: columns p and q, then rows p and q.
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (rp, rq) = (a[p].clone(), a[q].clone());
                a[p] = rp.iter().zip(&rq).map(|(x, y)| c * x - s * y).collect();
                a[q] = rp.iter().zip(&rq).map(|(x, y)| s * x + c * y).collect();
            }
        }
    }
    (0..n).map(|i| a[i][i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::presets::preset;

    #[test]
    fn condition_number_of_known_matrices() {
        // diag(3, 1) stacked with zero rows: singular values 3 and 1.
        let m = vec![vec![3.0, 0.0], vec![0.0, 1.0], vec![0.0, 0.0]];
        assert!((condition_number(&m) - 3.0).abs() < 1e-12);
        // Rows [1, 1] and [0.5, −0.5]: PᵀP = [[1.25, 0.75], [0.75, 1.25]], eigenvalues 2 and 0.5,
        // so κ = √(2 / 0.5) = 2.
        let m = vec![vec![1.0, 1.0], vec![0.5, -0.5]];
        assert!((condition_number(&m) - 2.0).abs() < 1e-12);
        let m = vec![vec![1.0, 1.0], vec![1.0, -1.0]];
        assert!((condition_number(&m) - 1.0).abs() < 1e-12);
        // Identical columns: rank 1.
        let m = vec![vec![1.0, 1.0], vec![2.0, 2.0], vec![0.3, 0.3]];
        assert!(condition_number(&m).is_infinite());
        // A 4 × 4 symmetric case with known eigenvalues: [[2,1],[1,2]] ⊕ [[5,0],[0,1]] has 1, 3, 5, 1.
        let e = symmetric_eigenvalues(vec![
            vec![2.0, 1.0, 0.0, 0.0],
            vec![1.0, 2.0, 0.0, 0.0],
            vec![0.0, 0.0, 5.0, 0.0],
            vec![0.0, 0.0, 0.0, 1.0],
        ]);
        let mut e = e;
        e.sort_by(f64::total_cmp);
        for (g, w) in e.iter().zip([1.0, 1.0, 3.0, 5.0]) {
            assert!((g - w).abs() < 1e-12, "{e:?}");
        }
    }

    /// Under A (rich in near infrared) the SDAVIS192's channels, which all respond up to 1100 nm,
    /// see a common NIR signal; an IR cut at 700 nm removes it, so the chromaticities spread out
    /// and the colour columns are better conditioned. The LED emits nothing above 700 nm (its
    /// phosphor band is 3.4 σ below there), so the cut changes its figures by less than 1 %.
    #[test]
    fn an_ir_cut_raises_selectivity_under_incandescent_light() {
        let mut s = preset("sdavis192").unwrap();
        let open = selectivity(&s, Illuminant::A);
        let open_led = selectivity(&s, Illuminant::Led);
        s.qe = s.qe.with_ir_cut(700.0).unwrap();
        let cut = selectivity(&s, Illuminant::A);
        let cut_led = selectivity(&s, Illuminant::Led);
        assert_eq!(open.channels, vec![Channel::R, Channel::G, Channel::B, Channel::W]);
        assert!(
            cut.chromaticity_spread.unwrap() > 1.2 * open.chromaticity_spread.unwrap(),
            "{cut:?} {open:?}"
        );
        assert!(
            cut.condition_number.unwrap() < open.condition_number.unwrap(),
            "{cut:?} {open:?}"
        );
        let rel = |a: f64, b: f64| (a / b - 1.0).abs();
        assert!(rel(cut_led.condition_number.unwrap(), open_led.condition_number.unwrap()) < 0.01);
        assert!(
            rel(
                cut_led.chromaticity_spread.unwrap(),
                open_led.chromaticity_spread.unwrap()
            ) < 0.01
        );
        // White is 1 on every channel; black is dark.
        assert!(open.response[18].iter().all(|&v| v > 0.8 && v < 1.0));
        assert!(open.response[23].iter().all(|&v| v < 0.06));
    }

    /// A flat reflectance ρ gives ρ on every channel, whatever the light and QE.
    #[test]
    fn greys_respond_by_their_reflectance() {
        let s = preset("sdavis192").unwrap();
        let greys: Vec<Spectrum> = [0.1, 0.5, 0.9].iter().map(|&v| Spectrum::flat(v)).collect();
        let sel = selectivity_of(&s, &Illuminant::D65.spectrum(), &greys);
        for (row, want) in sel.response.iter().zip([0.1, 0.5, 0.9]) {
            assert!(row.iter().all(|&v| (v - want).abs() < 1e-12), "{row:?}");
        }
        // All greys share one chromaticity, so nothing spreads; the columns are identical.
        assert!(sel.chromaticity_spread.unwrap() < 1e-12);
        assert!(sel.condition_number_all.is_infinite() || sel.condition_number_all > 1e6);
        let k = sel.condition_number.unwrap();
        assert!(k.is_infinite() || k > 1e6);
        // A mono sensor has no colour columns.
        let mono = selectivity(&preset("mono").unwrap(), Illuminant::D65);
        assert_eq!((mono.condition_number, mono.chromaticity_spread), (None, None));
    }
}
