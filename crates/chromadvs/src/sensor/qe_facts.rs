//! Checks that the built-in QE tables say what the founding paper says.
//!
//! The SDAVIS192 table (`data/sdavis192_qe.csv`) is a model, not a measurement: the paper
//! ("Color Temporal Contrast Sensitivity in Dynamic Vision Sensors", Sec. II, Fig. 3) only plots the
//! measured curves. Each test below takes one sentence of the paper about Fig. 3 and turns its words
//! into a tolerance ("about 70 %" becomes 0.65–0.75, "at 600 nm" becomes 590–610 nm, ...), never into
//! the numbers of the table, so a regenerated table must still satisfy them. The last test checks
//! the luma-matched curve of the `mono` preset (`data/mono_luma_qe.csv`).
//!
//! Compiled only for tests (`#[cfg(test)] mod qe_facts;` in `sensor/mod.rs`).

use super::cfa::Channel;
use super::qe::QeCurves;

const COLOURS: [Channel; 3] = [Channel::R, Channel::G, Channel::B];

fn sdavis() -> QeCurves {
    QeCurves::sdavis192()
}

/// `(nm, QE)` at 1 nm steps over `from..=to` nm.
fn scan(q: &QeCurves, ch: Channel, from: u32, to: u32) -> Vec<(f64, f64)> {
    (from..=to).map(|nm| (nm as f64, q.value(ch, nm as f64))).collect()
}

/// Location and height of the highest point of `ch` over `from..=to` nm (1 nm steps).
fn peak(q: &QeCurves, ch: Channel, from: u32, to: u32) -> (f64, f64) {
    scan(q, ch, from, to).into_iter().fold(
        (f64::NAN, f64::NEG_INFINITY),
        |best, p| {
            if p.1 > best.1 {
                p
            } else {
                best
            }
        },
    )
}

/// The main (global) peak of `ch` over the whole table range.
fn main_peak(q: &QeCurves, ch: Channel) -> (f64, f64) {
    peak(q, ch, 300, 1100)
}

/// Local maxima of `ch` whose location lies in `from..=to` nm: points higher than the point 1 nm
/// before and at least as high as the point 1 nm after.
fn local_maxima(q: &QeCurves, ch: Channel, from: u32, to: u32) -> Vec<(f64, f64)> {
    (from.max(301)..=to.min(1099))
        .map(|nm| nm as f64)
        .filter_map(|nm| {
            let (a, v, b) = (q.value(ch, nm - 1.0), q.value(ch, nm), q.value(ch, nm + 1.0));
            (v > a && v >= b).then_some((nm, v))
        })
        .collect()
}

/// Full width at half maximum of the lobe around the peak at `at` nm, in nm (1 nm resolution).
fn fwhm(q: &QeCurves, ch: Channel, at: f64) -> f64 {
    let half = q.value(ch, at) / 2.0;
    let mut lo = at;
    while lo > 300.0 && q.value(ch, lo - 1.0) >= half {
        lo -= 1.0;
    }
    let mut hi = at;
    while hi < 1100.0 && q.value(ch, hi + 1.0) >= half {
        hi += 1.0;
    }
    hi - lo
}

/// "The cut-off at 300 nm is caused by the UV absorption of the cover glass."
#[test]
fn cut_off_at_300_nm() {
    let q = sdavis();
    for ch in Channel::ALL {
        let at300 = q.value(ch, 300.0);
        assert!(
            at300 <= 1e-3,
            "{ch}: QE {at300} at 300 nm, expected ~0 (cover glass cut-off)"
        );
        assert!(
            q.value(ch, 320.0) > at300,
            "{ch}: QE does not rise above the 300 nm cut-off"
        );
    }
    // The unfiltered response recovers quickly above the cut-off.
    let (_, w_peak) = main_peak(&q, Channel::W);
    assert!(q.value(Channel::W, 350.0) > 0.25 * w_peak);
}

/// "The peak QE of the W channel is 18% at 600 nm." W is the unfiltered silicon + microlens
/// response: broad, and falling towards silicon's absorption edge near 1100 nm.
#[test]
fn w_peaks_at_18_percent_at_600_nm() {
    let q = sdavis();
    let (nm, v) = main_peak(&q, Channel::W);
    assert!((590.0..=610.0).contains(&nm), "W peaks at {nm} nm, paper: 600 nm");
    assert!((v - 0.18).abs() <= 0.002, "W peak QE {v}, paper: 18 %");
    // Broad: above half its peak over the whole visible range and well into the NIR.
    for (nm, w) in scan(&q, Channel::W, 400, 850) {
        assert!(
            w >= 0.5 * v,
            "W at {nm} nm is {w}, below half its peak: not a broad response"
        );
    }
    // Falling from the peak towards 1100 nm, where silicon stops absorbing.
    let tail = scan(&q, Channel::W, 600, 1100);
    for p in tail.windows(2) {
        assert!(p[1].1 <= p[0].1 + 1e-12, "W rises again at {} nm", p[1].0);
    }
    assert!(q.value(Channel::W, 1100.0) <= 0.01, "W should be ~0 at 1100 nm");
}

/// "R almost exactly follows the white response from 600 nm to longer wavelengths." Being a red
/// filter, R passes little blue and green light.
#[test]
fn r_follows_w_from_600_nm() {
    let q = sdavis();
    let (_, w_peak) = main_peak(&q, Channel::W);
    for (nm, r) in scan(&q, Channel::R, 600, 1100) {
        let w = q.value(Channel::W, nm);
        assert!(
            (r - w).abs() <= 0.05 * w_peak,
            "at {nm} nm R = {r} but W = {w}: R does not follow W"
        );
    }
    let (_, r_peak) = main_peak(&q, Channel::R);
    let (nm, blue_green) = peak(&q, Channel::R, 470, 540);
    assert!(
        blue_green < 0.15 * r_peak,
        "R is {blue_green} at {nm} nm, too high in the blue/green for a red filter"
    );
}

/// "B and G are attenuated by 30% compared with R."
#[test]
fn b_and_g_are_30_percent_below_r() {
    let q = sdavis();
    let (_, r_peak) = main_peak(&q, Channel::R);
    for ch in [Channel::B, Channel::G] {
        let (nm, v) = main_peak(&q, ch);
        let ratio = v / r_peak;
        assert!(
            (0.65..=0.75).contains(&ratio),
            "{ch} main peak {v} at {nm} nm is {ratio:.3} of R's peak, paper: 30 % lower"
        );
    }
}

/// "... they have sharp selectivity": B and G each pass a narrow band (blue near 470 nm, green
/// near 510 nm, the default primaries) and little of the visible light beyond it.
#[test]
fn b_and_g_have_sharp_selectivity() {
    let q = sdavis();
    for (ch, centre, dark_from) in [(Channel::B, 470.0, 600), (Channel::G, 510.0, 620)] {
        let (nm, v) = main_peak(&q, ch);
        assert!(
            (nm - centre).abs() <= 5.0,
            "{ch} main peak at {nm} nm, expected near {centre} nm"
        );
        let width = fwhm(&q, ch, nm);
        assert!(
            width <= 80.0,
            "{ch} main lobe is {width} nm wide at half maximum: not sharp"
        );
        let (leak_nm, leak) = peak(&q, ch, dark_from, 700);
        assert!(
            leak < 0.15 * v,
            "{ch} passes {leak} at {leak_nm} nm, {:.0} % of its peak",
            100.0 * leak / v
        );
    }
}

/// "All channels respond to NIR light at 850 nm, where B and G display a secondary peak of about
/// 70% of the main peak's height."
#[test]
fn nir_response_at_850_nm() {
    let q = sdavis();
    for ch in Channel::ALL {
        let (_, main) = main_peak(&q, ch);
        let nir = q.value(ch, 850.0);
        assert!(nir > 0.1 * main, "{ch} barely responds at 850 nm: {nir}");
    }
    for ch in [Channel::B, Channel::G] {
        let (main_nm, main) = main_peak(&q, ch);
        let maxima = local_maxima(&q, ch, 830, 870);
        assert!(!maxima.is_empty(), "{ch} has no secondary peak near 850 nm");
        let (nm, v) = maxima
            .iter()
            .copied()
            .fold((0.0, 0.0), |b, p| if p.1 > b.1 { p } else { b });
        assert!((nm - main_nm).abs() > 200.0, "{ch}: the NIR peak must be secondary");
        let ratio = v / main;
        assert!(
            (0.65..=0.75).contains(&ratio),
            "{ch} secondary peak at {nm} nm is {ratio:.3} of its main peak, paper: about 70 %"
        );
    }
}

/// "R only has a secondary 20% peak at 350 nm, in the UV region."
#[test]
fn r_secondary_peak_at_350_nm() {
    let q = sdavis();
    let (main_nm, main) = main_peak(&q, Channel::R);
    let uv = local_maxima(&q, Channel::R, 340, 360);
    assert_eq!(
        uv.len(),
        1,
        "R should have one secondary peak near 350 nm, found {uv:?}"
    );
    let (nm, v) = uv[0];
    let ratio = v / main;
    assert!(
        (0.15..=0.25).contains(&ratio),
        "R's UV peak at {nm} nm is {ratio:.3} of its main peak, paper: 20 %"
    );
    // A distinct peak: R dips well below it before the main red lobe.
    let (_, dip) = scan(&q, Channel::R, nm as u32, main_nm as u32)
        .into_iter()
        .fold((0.0, f64::INFINITY), |b, p| if p.1 < b.1 { p } else { b });
    assert!(dip < 0.5 * v, "R does not dip between its UV peak and its main lobe");
    // "only": unlike B and G, R has no other secondary peak (none in the NIR).
    for (at, h) in local_maxima(&q, Channel::R, 300, 1100) {
        assert!(
            at == main_nm || (340.0..=360.0).contains(&at),
            "R has an extra peak {h} at {at} nm"
        );
    }
}

/// The colour filters can only remove light, so no colour channel exceeds the unfiltered W pixel.
#[test]
fn w_bounds_every_colour_channel() {
    let q = sdavis();
    for ch in COLOURS {
        for (nm, v) in scan(&q, ch, 300, 1100) {
            let w = q.value(Channel::W, nm);
            assert!(v <= w + 1e-5, "{ch} = {v} exceeds W = {w} at {nm} nm");
        }
    }
}

/// The `mono` preset's curve weights the default primaries (R 650 nm, G 510 nm, B 470 nm) as
/// ITU-R BT.601 luma, 0.299 : 0.587 : 0.114, the gray conversion of cv2, v2e and ESIM.
#[test]
fn mono_curve_weights_primaries_as_bt601_luma() {
    let q = QeCurves::mono_luma();
    assert!(q.has(Channel::W));
    for ch in COLOURS {
        assert!(!q.has(ch), "mono table should hold only W, has {ch}");
    }
    let (r, g, b) = (
        q.value(Channel::W, 650.0),
        q.value(Channel::W, 510.0),
        q.value(Channel::W, 470.0),
    );
    assert!(g > 0.0);
    assert!((r / g - 0.299 / 0.587).abs() < 1e-9, "650/510 nm ratio {}", r / g);
    assert!((b / g - 0.114 / 0.587).abs() < 1e-9, "470/510 nm ratio {}", b / g);
    let (nm, v) = main_peak(&q, Channel::W);
    assert!(v <= 1.0, "QE above 1");
    assert!(
        (510.0..=600.0).contains(&nm),
        "mono peak at {nm} nm is not photopic-like"
    );
    assert_eq!(
        local_maxima(&q, Channel::W, 300, 1100).len(),
        1,
        "mono curve is not single-peaked"
    );
}
