//! Spectral external quantum efficiency (QE) curves per colour channel.
//!
//! A curve gives QE (a fraction: 0.18 means 18 % of incoming photons become collected electrons) as a
//! function of wavelength in nm, sampled on 300–1100 nm at most 10 nm apart and linearly interpolated.
//! Curves load from CSV: a header `wavelength_nm,<channel>,...` with channel letters R, G, B, W in any
//! order, then one row per wavelength.

use super::cfa::Channel;
use crate::error::{Error, Result, ResultExt};
use std::path::Path;

/// Shortest wavelength a QE table must cover, nm.
pub const QE_MIN_NM: f64 = 300.0;
/// Longest wavelength a QE table must cover, nm.
pub const QE_MAX_NM: f64 = 1100.0;
/// Largest spacing allowed between two table rows, nm.
pub const QE_MAX_STEP_NM: f64 = 10.0;

/// The SDAVIS192 curves shipped with chromadvs (see `data/sdavis192_qe.csv` for their provenance).
pub const SDAVIS192_QE_CSV: &str = include_str!("data/sdavis192_qe.csv");
/// The curve of the `mono` preset, shaped so the default primaries mix as BT.601 luma.
pub const MONO_QE_CSV: &str = include_str!("data/mono_luma_qe.csv");

/// Width parameter s of the IR-cut filter's edge, nm (see [`QeCurves::with_ir_cut`]).
pub const IR_CUT_EDGE_NM: f64 = 4.55;

/// Transmission of the IR-cut filter of [`QeCurves::with_ir_cut`] at `nm`.
pub fn ir_cut_transmission(nm: f64, cut_nm: f64) -> f64 {
    1.0 / (1.0 + ((nm - cut_nm) / IR_CUT_EDGE_NM).exp())
}

/// QE curves for some or all of the four channels on a shared wavelength grid.
#[derive(Clone, Debug, PartialEq)]
pub struct QeCurves {
    wavelengths_nm: Vec<f64>,
    curves: [Option<Vec<f64>>; 4],
}

impl QeCurves {
    /// Parses CSV text; `origin` names the file in error messages.
    pub fn from_csv(text: &str, origin: &Path) -> Result<QeCurves> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let (hline, header) = lines
            .next()
            .ok_or_else(|| Error::format(origin, "line 1", "empty QE table"))?;
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        if cols.first().map(|c| c.to_ascii_lowercase()) != Some("wavelength_nm".into()) {
            return Err(Error::format(
                origin,
                format!("line {}", hline + 1),
                "first column must be 'wavelength_nm'",
            ));
        }
        let mut chans = Vec::new();
        for name in &cols[1..] {
            let ch = match name.chars().collect::<Vec<_>>().as_slice() {
                [c] => Channel::from_letter(*c),
                _ => None,
            }
            .ok_or_else(|| {
                Error::format(
                    origin,
                    format!("line {}", hline + 1),
                    format!("column '{name}' is not a channel (R, G, B or W)"),
                )
            })?;
            if chans.contains(&ch) {
                return Err(Error::format(
                    origin,
                    format!("line {}", hline + 1),
                    format!("channel {ch} appears twice"),
                ));
            }
            chans.push(ch);
        }
        if chans.is_empty() {
            return Err(Error::format(
                origin,
                format!("line {}", hline + 1),
                "no channel columns",
            ));
        }
        let mut wl = Vec::new();
        let mut vals: Vec<Vec<f64>> = vec![Vec::new(); chans.len()];
        for (i, line) in lines {
            let place = format!("line {}", i + 1);
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if fields.len() != cols.len() {
                return Err(Error::format(
                    origin,
                    place,
                    format!("{} fields, the header has {}", fields.len(), cols.len()),
                ));
            }
            let num = |s: &str| -> Result<f64> {
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| Error::format(origin, place.clone(), format!("'{s}' is not a number")))
            };
            let w = num(fields[0])?;
            if let Some(&last) = wl.last() {
                if w <= last {
                    return Err(Error::format(origin, place, "wavelengths must increase"));
                }
                if w - last > QE_MAX_STEP_NM + 1e-9 {
                    return Err(Error::format(
                        origin,
                        place,
                        format!(
                            "gap of {} nm after {last} nm; at most {QE_MAX_STEP_NM} nm allowed",
                            w - last
                        ),
                    ));
                }
            }
            wl.push(w);
            for (k, f) in fields[1..].iter().enumerate() {
                let v = num(f)?;
                if !(0.0..=1.0).contains(&v) {
                    return Err(Error::format(
                        origin,
                        place,
                        format!("QE {v} outside 0..1 (QE is a fraction, 0.18 = 18 %)"),
                    ));
                }
                vals[k].push(v);
            }
        }
        match (wl.first(), wl.last()) {
            (Some(&a), Some(&b)) if a <= QE_MIN_NM && b >= QE_MAX_NM => {}
            _ => {
                return Err(Error::format(
                    origin,
                    "table",
                    format!("must cover {QE_MIN_NM}–{QE_MAX_NM} nm"),
                ))
            }
        }
        let mut curves: [Option<Vec<f64>>; 4] = Default::default();
        for (ch, v) in chans.into_iter().zip(vals) {
            curves[ch.index()] = Some(v);
        }
        Ok(QeCurves {
            wavelengths_nm: wl,
            curves,
        })
    }

    /// Loads a CSV file.
    pub fn load(path: &Path) -> Result<QeCurves> {
        let text = std::fs::read_to_string(path).at(path)?;
        QeCurves::from_csv(&text, path)
    }

    /// The built-in SDAVIS192 curves.
    pub fn sdavis192() -> QeCurves {
        QeCurves::from_csv(SDAVIS192_QE_CSV, Path::new("builtin:sdavis192")).expect("built-in QE table is valid")
    }

    /// The built-in luma-matched curve of the `mono` preset (W only).
    pub fn mono_luma() -> QeCurves {
        QeCurves::from_csv(MONO_QE_CSV, Path::new("builtin:mono")).expect("built-in QE table is valid")
    }

    /// True when the table has a curve for `ch`.
    pub fn has(&self, ch: Channel) -> bool {
        self.curves[ch.index()].is_some()
    }

    /// The sampled wavelengths, nm.
    pub fn wavelengths_nm(&self) -> &[f64] {
        &self.wavelengths_nm
    }

    /// The sampled QE values of `ch`, if present.
    pub fn samples(&self, ch: Channel) -> Option<&[f64]> {
        self.curves[ch.index()].as_deref()
    }

    /// QE of `ch` at `nm`, linearly interpolated; 0 outside the table or for a missing channel.
    pub fn value(&self, ch: Channel, nm: f64) -> f64 {
        let Some(v) = &self.curves[ch.index()] else {
            return 0.0;
        };
        let w = &self.wavelengths_nm;
        if !(nm >= w[0] && nm <= w[w.len() - 1]) {
            return 0.0;
        }
        let i = w.partition_point(|&x| x <= nm).clamp(1, w.len() - 1);
        let (w0, w1) = (w[i - 1], w[i]);
        let f = (nm - w0) / (w1 - w0);
        v[i - 1] + f * (v[i] - v[i - 1])
    }

    /// The curves seen through an IR-cut (hot mirror) filter that passes light below `cut_nm`
    /// and blocks it above: transmission T(λ) = 1 / (1 + e^((λ − cut) / s)), s = [`IR_CUT_EDGE_NM`]
    /// (50 % at the cut, 10 % to 90 % over 4.4 s ≈ 20 nm, like a commercial hot mirror; no
    /// ripple, no absorption in the pass band). Resampled on a 1 nm grid so the edge is kept.
    pub fn with_ir_cut(&self, cut_nm: f64) -> Result<QeCurves> {
        if !(QE_MIN_NM..=QE_MAX_NM).contains(&cut_nm) {
            return Err(Error::param(
                "--ir-cut",
                format!("{cut_nm} nm: the cut-off must lie within {QE_MIN_NM}–{QE_MAX_NM} nm"),
            ));
        }
        let (lo, hi) = (
            self.wavelengths_nm[0],
            self.wavelengths_nm[self.wavelengths_nm.len() - 1],
        );
        let wl: Vec<f64> = (0..=((hi - lo).floor() as usize)).map(|i| lo + i as f64).collect();
        let curves = Channel::ALL.map(|c| {
            self.has(c).then(|| {
                wl.iter()
                    .map(|&nm| self.value(c, nm) * ir_cut_transmission(nm, cut_nm))
                    .collect()
            })
        });
        Ok(QeCurves {
            wavelengths_nm: wl,
            curves,
        })
    }

    /// Writes the table as CSV (the same layout [`QeCurves::from_csv`] reads).
    pub fn to_csv(&self) -> String {
        let chans: Vec<Channel> = Channel::ALL.into_iter().filter(|&c| self.has(c)).collect();
        let mut s = String::from("wavelength_nm");
        for c in &chans {
            s.push(',');
            s.push(c.letter());
        }
        s.push('\n');
        for (i, w) in self.wavelengths_nm.iter().enumerate() {
            s.push_str(&format!("{w}"));
            for c in &chans {
                s.push_str(&format!(",{}", self.curves[c.index()].as_ref().unwrap()[i]));
            }
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table(rows: &[(f64, f64)]) -> String {
        let mut s = "wavelength_nm,W\n".to_string();
        for (w, v) in rows {
            s.push_str(&format!("{w},{v}\n"));
        }
        s
    }

    fn full() -> Vec<(f64, f64)> {
        (0..=80).map(|i| (300.0 + 10.0 * i as f64, i as f64 / 100.0)).collect()
    }

    #[test]
    fn interpolates_linearly() {
        let q = QeCurves::from_csv(&table(&full()), Path::new("t.csv")).unwrap();
        assert!((q.value(Channel::W, 305.0) - 0.005).abs() < 1e-12);
        assert!((q.value(Channel::W, 1100.0) - 0.8).abs() < 1e-12);
        assert_eq!(q.value(Channel::W, 299.0), 0.0);
        assert_eq!(q.value(Channel::R, 500.0), 0.0);
    }

    #[test]
    fn rejects_malformed_tables() {
        let p = Path::new("bad.csv");
        let mut gap = full();
        gap.remove(10);
        assert!(QeCurves::from_csv(&table(&gap), p)
            .unwrap_err()
            .to_string()
            .contains("gap"));
        let mut short = full();
        short.pop();
        assert!(QeCurves::from_csv(&table(&short), p).is_err());
        let mut neg = full();
        neg[3].1 = -0.1;
        assert!(QeCurves::from_csv(&table(&neg), p).is_err());
        assert!(QeCurves::from_csv("nm,W\n300,0.1\n", p).is_err());
        assert!(QeCurves::from_csv("wavelength_nm,X\n300,0.1\n", p).is_err());
        let e = QeCurves::from_csv("wavelength_nm,W\n300,abc\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.csv") && e.contains("line 2"), "{e}");
    }

    #[test]
    fn ir_cut_passes_below_and_blocks_above() {
        let q = QeCurves::sdavis192();
        let cut = q.with_ir_cut(700.0).unwrap();
        for c in Channel::ALL {
            assert!((cut.value(c, 500.0) - q.value(c, 500.0)).abs() < 1e-6 * q.value(c, 500.0).max(1e-9));
            assert!((cut.value(c, 700.0) - 0.5 * q.value(c, 700.0)).abs() < 1e-12);
            assert!(cut.value(c, 800.0) < 1e-9);
        }
        // 10 % to 90 % across about 20 nm.
        let t = |nm| ir_cut_transmission(nm, 700.0);
        assert!((t(690.0) - 0.9).abs() < 0.01 && (t(710.0) - 0.1).abs() < 0.01);
        assert!(q.with_ir_cut(1200.0).unwrap_err().to_string().contains("--ir-cut"));
    }

    #[test]
    fn csv_round_trips() {
        let q = QeCurves::sdavis192();
        let back = QeCurves::from_csv(&q.to_csv(), Path::new("x")).unwrap();
        assert_eq!(q, back);
    }
}
