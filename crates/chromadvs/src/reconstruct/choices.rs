//! The user's reconstruct choices as given (`None` = not given), turned into
//! [`ReconstructOptions`]: the defaults, the value checks, and the rule that a choice made for one
//! method is refused with another. The CLI and the Python package both fill a
//! [`ReconstructChoices`], so the two front ends accept and refuse the same things and only spell
//! the names differently ([`Spelling`]).

use super::complementary::{Anchor, DEFAULT_CUTOFF_HZ};
use super::pipeline::{FrameTimes, ReconstructOptions};
use super::{DemosaicMethod, InitSpec, Method, SensorFallback, WhiteBalance};
use crate::denoise::DenoiseOptions;
use crate::error::{Error, Result};
use crate::sensor::Sensor;

/// How a front end spells an option's name in its messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spelling {
    /// Command-line flags: `--support-ms`, `--method poisson`.
    Cli,
    /// Python keywords: `support_ms`, `method='poisson'`.
    Python,
}

impl Spelling {
    /// The name of the option whose keyword (Python spelling) is `key`.
    pub fn name(self, key: &str) -> String {
        match self {
            Spelling::Python => key.to_string(),
            Spelling::Cli => match key {
                "start_s" => "--start".to_string(),
                "end_s" => "--end".to_string(),
                "frame_times_s" => "--frame-times".to_string(),
                _ => format!("--{}", key.replace('_', "-")),
            },
        }
    }

    /// The choice of method `m`, as this front end writes it.
    fn method(self, m: &str) -> String {
        match self {
            Spelling::Cli => format!("--method {m}"),
            Spelling::Python => format!("method='{m}'"),
        }
    }
}

/// Every reconstruct choice a user can make by name; `None` (or `false`) = not given, so the
/// default applies. Units: ms for `bin_ms` and `support_ms`, s for `start_s` and `end_s`, Hz for
/// `cutoff_hz`, log units for the thresholds.
#[derive(Default)]
pub struct ReconstructChoices {
    /// `--method`: naive, poisson, complementary or learned (default: [`Method::blind_default`]).
    pub method: Option<String>,
    /// `--bin-ms`: bin length, ms, one output frame per bin.
    pub bin_ms: Option<f64>,
    /// `--frame-times`: one output frame at each of these times, s, instead of bins.
    pub frame_times: Option<FrameTimes>,
    /// `--start`: time of the initial frame, s.
    pub start_s: Option<f64>,
    /// `--end`: reconstruct up to this time, s.
    pub end_s: Option<f64>,
    /// `--init`: white, gray, aps or a file (a `.npy` log mosaic or an image) ([`InitSpec::parse`]).
    pub init: Option<String>,
    /// `--white-balance`: paper, grey-world or none ([`WhiteBalance::parse`]).
    pub white_balance: Option<String>,
    /// `--demosaic`: bilinear, malvar or rgbw ([`DemosaicMethod::parse`]).
    pub demosaic: Option<String>,
    /// `--crosstalk`: undo (default) or keep the sensor model's channel crosstalk.
    pub crosstalk: Option<String>,
    /// A colour-correction matrix was given (the front end reads it into
    /// [`ReconstructOptions::ccm`]).
    pub ccm_given: bool,
    /// `--cutoff-hz`: complementary filter cutoff frequency, Hz.
    pub cutoff_hz: Option<f64>,
    /// `--anchor`: what the complementary filter relaxes towards: median, init or frames.
    pub anchor: Option<String>,
    /// `--denoise` and its options: event denoising before reconstruction (default: no filter).
    pub denoise: Option<DenoiseOptions>,
    /// `--iterations`: Poisson solve / re-derive / blend rounds.
    pub iterations: Option<usize>,
    /// `--blend`: Poisson weight of the re-derived gradient against the noisy one, 0..1.
    pub blend: Option<f64>,
    /// `--screen`: screening weight λ of the screened Poisson equation.
    pub screen: Option<f64>,
    /// `--shrink`: Poisson soft threshold of the gradient cleaning, in thresholds.
    pub shrink: Option<f64>,
    /// `--support-ms`: Poisson support window of the time-surface noise test, ms (0 = off).
    pub support_ms: Option<f64>,
    /// `--auto-thresholds`: balance ON and OFF per pixel so its net change is zero.
    pub auto_thresholds: bool,
    /// `--balance`: manual correction factor on θ_OFF.
    pub balance: Option<f64>,
    /// `--sensor`: the sensor model for what the event file does not record.
    pub sensor: Option<Sensor>,
    /// `--theta-on`: ON threshold for files that do not record one, log units.
    pub theta_on: Option<f64>,
    /// `--theta-off`: OFF threshold for files that do not record one, log units.
    pub theta_off: Option<f64>,
}

impl ReconstructChoices {
    /// The options these choices give, or a parameter error naming the first choice that is out of
    /// range or does not apply to the chosen method (names spelled as `spelling` writes them).
    /// Source, output and CCM fields are left at their defaults for the front end to fill.
    pub fn options(self, spelling: Spelling) -> Result<ReconstructOptions> {
        let method = match &self.method {
            Some(m) => Method::parse(m)?,
            None => Method::blind_default(),
        };
        self.check_applies(method, spelling)?;
        let d = ReconstructOptions::default();
        let mut poisson = d.poisson.clone();
        poisson.iterations = self.iterations.unwrap_or(poisson.iterations);
        poisson.blend = self.blend.unwrap_or(poisson.blend);
        poisson.screen = self.screen.unwrap_or(poisson.screen);
        poisson.shrink = self.shrink.unwrap_or(poisson.shrink);
        if let Some(ms) = self.support_ms {
            if !(ms >= 0.0 && ms.is_finite()) {
                return Err(Error::param(
                    spelling.name("support_ms"),
                    format!("{ms} (must be >= 0)"),
                ));
            }
            poisson.support_us = Some((ms * 1000.0).round() as i64);
        }
        let undo_crosstalk = match self
            .crosstalk
            .as_deref()
            .map(|c| c.trim().to_ascii_lowercase())
            .as_deref()
        {
            None | Some("undo") => true,
            Some("keep") => false,
            Some(other) => {
                return Err(Error::param(
                    spelling.name("crosstalk"),
                    format!("'{other}' (use undo or keep)"),
                ))
            }
        };
        Ok(ReconstructOptions {
            method,
            bin_ms: self.bin_ms.unwrap_or(d.bin_ms),
            frame_times: self.frame_times,
            start_s: self.start_s,
            end_s: self.end_s,
            auto_thresholds: self.auto_thresholds,
            balance: self.balance.unwrap_or(d.balance),
            init_defaulted: self.init.is_none(),
            init: match &self.init {
                Some(i) => InitSpec::parse(i)?,
                None => InitSpec::blind_default(),
            },
            // Not given: no denoising (the denoiser's own default filters apply only when asked for).
            denoise: self.denoise.unwrap_or_else(|| DenoiseOptions {
                filters: Vec::new(),
                ..DenoiseOptions::default()
            }),
            demosaic: self.demosaic.as_deref().map(DemosaicMethod::parse).transpose()?,
            white_balance: WhiteBalance::parse(self.white_balance.as_deref().unwrap_or("paper"))?,
            undo_crosstalk,
            poisson,
            cutoff_hz: self.cutoff_hz.unwrap_or(DEFAULT_CUTOFF_HZ),
            anchor: self.anchor.as_deref().map(Anchor::parse).transpose()?,
            sensor: SensorFallback {
                sensor: self.sensor,
                theta_on: self.theta_on,
                theta_off: self.theta_off,
            },
            ..d
        })
    }

    /// Refuses a choice given for a method other than `method`: a Poisson or complementary
    /// parameter with another method, or a start frame, white balance, demosaicing or CCM with the
    /// learned method (which starts blind and outputs sRGB).
    fn check_applies(&self, method: Method, spelling: Spelling) -> Result<()> {
        let given = |pairs: &[(&'static str, bool)]| -> Vec<&'static str> {
            pairs.iter().filter(|(_, set)| *set).map(|(k, _)| *k).collect()
        };
        let only_for = [
            (
                Method::Poisson,
                given(&[
                    ("iterations", self.iterations.is_some()),
                    ("blend", self.blend.is_some()),
                    ("screen", self.screen.is_some()),
                    ("shrink", self.shrink.is_some()),
                    ("support_ms", self.support_ms.is_some()),
                ]),
            ),
            (
                Method::Complementary,
                given(&[
                    ("cutoff_hz", self.cutoff_hz.is_some()),
                    ("anchor", self.anchor.is_some()),
                ]),
            ),
        ];
        for (m, keys) in only_for {
            if let (Some(key), true) = (keys.first(), method != m) {
                return Err(Error::param(
                    spelling.name(key),
                    format!("applies to {} only", spelling.method(m.name())),
                ));
            }
        }
        if method == Method::Learned {
            let blind = given(&[
                ("init", self.init.is_some()),
                ("white_balance", self.white_balance.is_some()),
                ("demosaic", self.demosaic.is_some()),
                ("ccm", self.ccm_given),
            ]);
            if let Some(key) = blind.first() {
                return Err(Error::param(
                    spelling.name(key),
                    "applies to the naive, poisson and complementary methods (learned starts blind and outputs sRGB)",
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(c: ReconstructChoices, spelling: Spelling) -> String {
        match c.options(spelling) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("accepted"),
        }
    }

    #[test]
    fn a_choice_for_another_method_is_refused_by_its_own_name() {
        let c = || ReconstructChoices {
            method: Some("naive".into()),
            support_ms: Some(0.0),
            ..Default::default()
        };
        let e = refused(c(), Spelling::Cli);
        assert!(e.contains("--support-ms") && e.contains("--method poisson only"), "{e}");
        let e = refused(c(), Spelling::Python);
        assert!(e.contains("support_ms") && e.contains("method='poisson' only"), "{e}");
        // Given its default value, a choice is still a choice: the default method is not complementary's.
        let e = refused(
            ReconstructChoices {
                method: Some("poisson".into()),
                cutoff_hz: Some(DEFAULT_CUTOFF_HZ),
                ..Default::default()
            },
            Spelling::Python,
        );
        assert!(
            e.contains("cutoff_hz") && e.contains("method='complementary' only"),
            "{e}"
        );
        for (c, key) in [
            (
                ReconstructChoices {
                    init: Some("gray".into()),
                    ..Default::default()
                },
                "--init",
            ),
            (
                ReconstructChoices {
                    ccm_given: true,
                    ..Default::default()
                },
                "--ccm",
            ),
        ] {
            let e = refused(
                ReconstructChoices {
                    method: Some("learned".into()),
                    ..c
                },
                Spelling::Cli,
            );
            assert!(e.contains(key) && e.contains("learned starts blind"), "{e}");
        }
    }

    #[test]
    fn choices_for_the_chosen_method_and_the_defaults_are_taken() {
        let o = ReconstructChoices {
            method: Some("poisson".into()),
            support_ms: Some(2.5),
            iterations: Some(7),
            ..Default::default()
        }
        .options(Spelling::Cli)
        .unwrap();
        assert_eq!(
            (o.method, o.poisson.support_us, o.poisson.iterations),
            (Method::Poisson, Some(2500), 7)
        );
        let d = ReconstructOptions::default();
        let o = ReconstructChoices::default().options(Spelling::Python).unwrap();
        assert_eq!(
            (o.method, o.bin_ms, o.cutoff_hz),
            (Method::blind_default(), d.bin_ms, DEFAULT_CUTOFF_HZ)
        );
        assert!(o.init_defaulted && o.undo_crosstalk && o.denoise.filters.is_empty());
        let e = refused(
            ReconstructChoices {
                crosstalk: Some("maybe".into()),
                ..Default::default()
            },
            Spelling::Python,
        );
        assert!(e.contains("crosstalk") && e.contains("use undo or keep"), "{e}");
    }
}
