//! QE from a monochromator sweep, as the paper measured it (Sec. II): at each wavelength the same
//! monochromatic irradiance E falls on the sensor and on a calibrated reference photodiode; the
//! pixels' photocurrent is compared with the diode's.
//!
//! With q the electron charge, h Planck's constant and c the speed of light, a detector of quantum
//! efficiency η and light-collecting area A under irradiance E at wavelength λ gives the
//! photocurrent I = η · (q λ / h c) · E · A. For a pixel, A = pixel area × fill factor (the paper's
//! normalisation; any measured optical area may be given instead). The same E reaches both, so
//!
//! η_pixel(λ) = η_ref(λ) · (I_pixel / I_ref) · A_ref / (A_pixel · fill factor),
//!
//! and a reference given by its responsivity R (A/W) has η_ref = R · h c / (q λ) =
//! R · 1239.841984 / λ[nm].
//!
//! The sweep is a CSV file: a header, then one row per wavelength (increasing; `#` lines and blank
//! lines skipped). Columns, by name in any order:
//! - `wavelength_nm`;
//! - one or more of `R`, `G`, `B`, `W`: the photocurrent of one pixel of that channel, A (e.g.
//!   the mean over the channel's pixels, dark current subtracted);
//! - `ref_current_A`: the reference diode's photocurrent, A;
//! - exactly one of `ref_qe` (fraction) or `ref_responsivity_A_per_W`.
//!
//! The result is the QE table that `--qe` reads (`QeCurves` CSV), so it must cover 300–1100 nm at
//! most 10 nm apart, as every QE table must.

use super::cfa::Channel;
use super::qe::QeCurves;
use crate::error::{Error, Result, ResultExt};
use std::path::Path;

/// h·c/q in nm·A/W: a responsivity R (A/W) at λ (nm) is the quantum efficiency R · HC_OVER_Q / λ.
pub const HC_OVER_Q_NM: f64 = 1_239.841_984;

/// The light-collecting areas of the two detectors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepAreas {
    /// Pixel area, µm² (the pitch squared for square pixels).
    pub pixel_um2: f64,
    /// Fraction of the pixel area that is photosensitive, 0 < f ≤ 1.
    pub fill_factor: f64,
    /// Reference photodiode's active area, mm².
    pub reference_mm2: f64,
}

impl SweepAreas {
    /// A_ref / (A_pixel · fill factor), dimensionless; an error names the bad value.
    fn ratio(&self) -> Result<f64> {
        let check = |flag: &str, v: f64, max: f64| {
            if v.is_finite() && v > 0.0 && v <= max {
                Ok(v)
            } else {
                Err(Error::param(flag, format!("{v}: must be a number > 0 and ≤ {max}")))
            }
        };
        let pixel = check("--pixel-area-um2", self.pixel_um2, 1e8)?;
        let ff = check("--fill-factor", self.fill_factor, 1.0)?;
        let reference = check("--ref-area-mm2", self.reference_mm2, 1e6)?;
        Ok(reference * 1e6 / (pixel * ff))
    }
}

/// How the reference diode is calibrated.
enum Reference {
    Qe(usize),
    Responsivity(usize),
}

/// The columns of a sweep file.
struct Columns {
    wavelength: usize,
    channels: Vec<(Channel, usize)>,
    current: usize,
    reference: Reference,
}

/// Turns the sweep CSV `text` (named `origin` in errors) into QE curves.
pub fn qe_from_sweep(text: &str, origin: &Path, areas: &SweepAreas) -> Result<QeCurves> {
    let ratio = areas.ratio()?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let (h, header) = lines
        .next()
        .ok_or_else(|| Error::format(origin, "line 1", "empty sweep: no header"))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let cols = columns(&names, origin, h + 1)?;
    let mut out = String::from("wavelength_nm");
    for (c, _) in &cols.channels {
        out.push(',');
        out.push(c.letter());
    }
    out.push('\n');
    let mut rows = 0;
    for (i, line) in lines {
        let place = format!("line {}", i + 1);
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        if cells.len() != names.len() {
            return Err(Error::format(
                origin,
                place,
                format!("{} fields, the header has {}", cells.len(), names.len()),
            ));
        }
        let num =
            |k: usize| -> Result<f64> {
                cells[k].parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                    Error::format(origin, &place, format!("{} '{}' is not a number", names[k], cells[k]))
                })
            };
        let nm = num(cols.wavelength)?;
        let i_ref = num(cols.current)?;
        if nm <= 0.0 || i_ref <= 0.0 {
            return Err(Error::format(
                origin,
                &place,
                "wavelength and ref_current_A must be > 0 (no light on the reference diode?)",
            ));
        }
        let eta_ref = match cols.reference {
            Reference::Qe(k) => num(k)?,
            Reference::Responsivity(k) => num(k)? * HC_OVER_Q_NM / nm,
        };
        if !(eta_ref > 0.0 && eta_ref <= 1.0) {
            return Err(Error::format(
                origin,
                &place,
                format!("reference QE {eta_ref} at {nm} nm is outside (0, 1]"),
            ));
        }
        out.push_str(&format!("{nm}"));
        for &(c, k) in &cols.channels {
            let i_pix = num(k)?;
            if i_pix < 0.0 {
                return Err(Error::format(
                    origin,
                    &place,
                    format!("{c} photocurrent {i_pix} A is negative"),
                ));
            }
            out.push_str(&format!(",{}", eta_ref * i_pix / i_ref * ratio));
        }
        out.push('\n');
        rows += 1;
    }
    if rows == 0 {
        return Err(Error::format(origin, "table", "no data rows after the header"));
    }
    QeCurves::from_csv(&out, origin).map_err(|e| match e {
        Error::Format { place, problem, .. } => Error::format(
            origin,
            place,
            format!("{problem} (in the QE computed from this sweep: check the currents and the areas)"),
        ),
        other => other,
    })
}

/// Reads a sweep file.
pub fn load_sweep(path: &Path, areas: &SweepAreas) -> Result<QeCurves> {
    let text = std::fs::read_to_string(path).at(path)?;
    qe_from_sweep(&text, path, areas)
}

/// Finds the columns by name.
fn columns(names: &[&str], origin: &Path, line: usize) -> Result<Columns> {
    let place = format!("line {line}");
    let err = |p: String| Error::format(origin, &place, p);
    let find = |n: &str| names.iter().position(|c| c.eq_ignore_ascii_case(n));
    let mut channels = Vec::new();
    for (k, n) in names.iter().enumerate() {
        let known = ["wavelength_nm", "ref_current_A", "ref_qe", "ref_responsivity_A_per_W"];
        if known.iter().any(|c| c.eq_ignore_ascii_case(n)) {
            continue;
        }
        let ch = match n.chars().collect::<Vec<_>>().as_slice() {
            [c] => Channel::from_letter(*c),
            _ => None,
        }
        .ok_or_else(|| {
            err(format!(
                "unknown column '{n}' (expected wavelength_nm, R, G, B, W, ref_current_A, ref_qe or \
                 ref_responsivity_A_per_W)"
            ))
        })?;
        if channels.iter().any(|&(c, _)| c == ch) {
            return Err(err(format!("channel {ch} appears twice")));
        }
        channels.push((ch, k));
    }
    let wavelength = find("wavelength_nm").ok_or_else(|| err("no wavelength_nm column".into()))?;
    let current = find("ref_current_A")
        .ok_or_else(|| err("no ref_current_A column (the reference diode's photocurrent)".into()))?;
    let reference = match (find("ref_qe"), find("ref_responsivity_A_per_W")) {
        (Some(k), None) => Reference::Qe(k),
        (None, Some(k)) => Reference::Responsivity(k),
        (None, None) => {
            return Err(err(
                "no ref_qe or ref_responsivity_A_per_W column (the reference diode's calibration)".into(),
            ))
        }
        (Some(_), Some(_)) => {
            return Err(err(
                "both ref_qe and ref_responsivity_A_per_W: give one calibration".into()
            ))
        }
    };
    if channels.is_empty() {
        return Err(err("no channel column (R, G, B or W: the pixel photocurrents)".into()));
    }
    Ok(Columns {
        wavelength,
        channels,
        current,
        reference,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Electron charge, C; Planck's constant, J·s; speed of light, m/s (SI 2019, exact).
    const Q: f64 = 1.602_176_634e-19;
    const H: f64 = 6.626_070_15e-34;
    const C: f64 = 299_792_458.0;

    const AREAS: SweepAreas = SweepAreas {
        pixel_um2: 18.5 * 18.5,
        fill_factor: 0.212,
        reference_mm2: 100.0,
    };

    /// Photocurrent of a detector of QE `eta` and area `a_m2` under `e_w_m2` at `nm`, from first
    /// principles: photons per second E·A·λ/(h c), each giving an electron with probability η.
    fn current(eta: f64, nm: f64, e_w_m2: f64, a_m2: f64) -> f64 {
        eta * e_w_m2 * a_m2 * (nm * 1e-9) / (H * C) * Q
    }

    /// A sweep of the built-in SDAVIS192 curves, measured against a reference whose QE rises
    /// linearly, under an irradiance that varies with wavelength like a lamp's; `responsivity`
    /// gives the reference as A/W.
    fn synthesise(responsivity: bool) -> (String, QeCurves) {
        let truth = QeCurves::sdavis192();
        let mut s = format!(
            "# synthetic sweep\nwavelength_nm,ref_current_A,{},R,G,B,W\n",
            if responsivity {
                "ref_responsivity_A_per_W"
            } else {
                "ref_qe"
            }
        );
        let a_pix = AREAS.pixel_um2 * 1e-12 * AREAS.fill_factor;
        let a_ref = AREAS.reference_mm2 * 1e-6;
        for k in 0..=160 {
            let nm = 300.0 + 5.0 * k as f64;
            let e = 1e-3 * (1.0 + 0.5 * ((nm - 300.0) / 800.0 * 3.0).sin()); // W/m²
            let eta_ref = 0.3 + 0.6 * (nm - 300.0) / 800.0;
            let cal = if responsivity {
                eta_ref * nm * 1e-9 * Q / (H * C)
            } else {
                eta_ref
            };
            s.push_str(&format!("{nm},{:e},{cal}", current(eta_ref, nm, e, a_ref)));
            for ch in [Channel::R, Channel::G, Channel::B, Channel::W] {
                s.push_str(&format!(",{:e}", current(truth.value(ch, nm), nm, e, a_pix)));
            }
            s.push('\n');
        }
        (s, truth)
    }

    #[test]
    fn recovers_the_qe_a_sweep_was_synthesised_from() {
        for responsivity in [false, true] {
            let (text, truth) = synthesise(responsivity);
            let got = qe_from_sweep(&text, Path::new("sweep.csv"), &AREAS).unwrap();
            for ch in [Channel::R, Channel::G, Channel::B, Channel::W] {
                for k in 0..=160 {
                    let nm = 300.0 + 5.0 * k as f64;
                    let (g, t) = (got.value(ch, nm), truth.value(ch, nm));
                    assert!((g - t).abs() <= 1e-9 * t.max(1e-6), "{ch} {nm} nm: {g} vs {t}");
                }
            }
            // The output is what --qe reads.
            let again = QeCurves::from_csv(&got.to_csv(), Path::new("qe.csv")).unwrap();
            assert_eq!(again, got);
        }
    }

    fn error(text: &str) -> String {
        qe_from_sweep(text, Path::new("sweep.csv"), &AREAS)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn missing_or_inconsistent_columns_are_named() {
        let e = error("wavelength_nm,R,ref_qe\n300,1e-12,0.5\n");
        assert!(e.contains("sweep.csv") && e.contains("ref_current_A"), "{e}");
        let e = error("wavelength_nm,R,ref_current_A\n300,1e-12,1e-6\n");
        assert!(e.contains("ref_qe or ref_responsivity_A_per_W"), "{e}");
        let e = error("wavelength_nm,R,ref_current_A,ref_qe,ref_responsivity_A_per_W\n300,1,1,0.5,0.1\n");
        assert!(e.contains("both"), "{e}");
        let e = error("wavelength_nm,ref_current_A,ref_qe\n300,1e-6,0.5\n");
        assert!(e.contains("no channel column"), "{e}");
        let e = error("wavelength_nm,R,X,ref_current_A,ref_qe\n");
        assert!(e.contains("unknown column 'X'"), "{e}");
        let e = error("wavelength_nm,R,R,ref_current_A,ref_qe\n");
        assert!(e.contains("appears twice"), "{e}");
        let e = error("wavelength_nm,R,ref_current_A,ref_qe\n300,1e-12,1e-6\n");
        assert!(e.contains("line 2") && e.contains("3 fields, the header has 4"), "{e}");
        let e = error("wavelength_nm,R,ref_current_A,ref_qe\n300,abc,1e-6,0.5\n");
        assert!(e.contains("line 2") && e.contains("R 'abc' is not a number"), "{e}");
        let e = error("wavelength_nm,R,ref_current_A,ref_qe\n300,1e-12,0,0.5\n");
        assert!(e.contains("ref_current_A must be > 0"), "{e}");
        let e = error("wavelength_nm,R,ref_current_A,ref_qe\n300,-1e-12,1e-6,0.5\n");
        assert!(e.contains("negative"), "{e}");
        let e = error("wavelength_nm,R,ref_current_A,ref_qe\n300,1e-12,1e-6,1.5\n");
        assert!(e.contains("outside (0, 1]"), "{e}");
        let e = error("wavelength_nm,R,ref_current_A,ref_qe\n");
        assert!(e.contains("no data rows"), "{e}");
        // A sweep that does not cover 300–1100 nm cannot become a --qe table.
        let e = error("wavelength_nm,R,ref_current_A,ref_qe\n400,1e-15,1e-6,0.5\n410,1e-15,1e-6,0.5\n");
        assert!(
            e.contains("must cover") && e.contains("computed from this sweep"),
            "{e}"
        );
        // A QE above 1 means the areas or currents are wrong.
        let (text, _) = synthesise(false);
        let small = SweepAreas {
            reference_mm2: 1e4,
            ..AREAS
        };
        let e = qe_from_sweep(&text, Path::new("sweep.csv"), &small)
            .unwrap_err()
            .to_string();
        assert!(e.contains("outside 0..1") && e.contains("areas"), "{e}");
        let bad = SweepAreas {
            fill_factor: 1.5,
            ..AREAS
        };
        let e = qe_from_sweep(&text, Path::new("s"), &bad).unwrap_err().to_string();
        assert!(e.contains("--fill-factor"), "{e}");
    }
}
