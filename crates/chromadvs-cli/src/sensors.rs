//! `chromadvs sensors`: list the presets, print one as TOML or its QE curves as CSV.

use crate::{print_stdout, CliError};
use chromadvs::config::load_sensor;
use chromadvs::sensor::presets::{preset, PRESET_NAMES};
use chromadvs::spectral::selectivity::selectivity;
use chromadvs::spectral::Illuminant;
use clap::{Args, Subcommand};

const AFTER_HELP: &str = "\
Examples:
  chromadvs sensors                                  list the presets
  chromadvs sensors show sdavis192 > my_sensor.toml  the preset as an editable TOML
  chromadvs simulate stimulus:checker --sensor my_sensor.toml -o events.txt
  chromadvs sensors show sdavis192 --qe-csv > qe.csv its QE curves (for --qe FILE)
  chromadvs sensors selectivity sdavis192 --illuminant a --ir-cut 700";

#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct SensorsArgs {
    #[command(subcommand)]
    action: Option<SensorsAction>,
}

#[derive(Subcommand, Debug)]
enum SensorsAction {
    /// List the presets (the default).
    List,
    /// Print a sensor as TOML (read back by --sensor FILE.toml), or its QE curves as CSV.
    #[command(after_help = AFTER_HELP)]
    Show {
        /// Preset name (or a sensor .toml file).
        name: String,
        /// Print the QE curves as CSV (columns wavelength_nm, then one per channel) instead.
        #[arg(long)]
        qe_csv: bool,
    },
    /// How well the sensor's channels separate the 24 ColorChecker colours under a light:
    /// the condition number of the 24 x 3 (R, G, B) response matrix and the chromaticity spread.
    Selectivity {
        /// Preset name (or a sensor .toml file).
        name: String,
        /// d65, a, led or e.
        #[arg(long, default_value = "d65")]
        illuminant: String,
        /// IR-cut (hot mirror) filter, 50 % at NM nm.
        #[arg(long, value_name = "NM")]
        ir_cut: Option<f64>,
    },
}

pub fn run(args: SensorsArgs) -> Result<(), CliError> {
    match args.action.unwrap_or(SensorsAction::List) {
        SensorsAction::List => {
            let mut rows = vec![[
                "NAME".to_string(),
                "SIZE".into(),
                "CFA".into(),
                "QE".into(),
                "DESCRIPTION".into(),
            ]];
            for name in PRESET_NAMES {
                let s = preset(name)?;
                rows.push([
                    s.name.clone(),
                    format!("{}x{}", s.width, s.height),
                    s.cfa.to_string(),
                    s.qe_source.clone(),
                    s.description.clone(),
                ]);
            }
            let w: Vec<usize> = (0..4)
                .map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0))
                .collect();
            let mut out = String::new();
            for r in &rows {
                out.push_str(&format!(
                    "{:<w0$}  {:<w1$}  {:<w2$}  {:<w3$}  {}\n",
                    r[0],
                    r[1],
                    r[2],
                    r[3],
                    r[4],
                    w0 = w[0],
                    w1 = w[1],
                    w2 = w[2],
                    w3 = w[3]
                ));
            }
            out.push_str("\n'chromadvs sensors show NAME' prints one as TOML for --sensor FILE.toml.\n");
            print_stdout(&out)
        }
        SensorsAction::Selectivity {
            name,
            illuminant,
            ir_cut,
        } => {
            let mut s = load_sensor(&name)?;
            if let Some(nm) = ir_cut {
                s.qe = s.qe.with_ir_cut(nm)?;
            }
            let light = Illuminant::parse(&illuminant)?;
            let sel = selectivity(&s, light);
            let na = "n/a (no R, G and B channels)";
            let spread = sel.chromaticity_spread.map_or(na.to_string(), |v| format!("{v:.4}"));
            let kappa = sel.condition_number.map_or(na.to_string(), |v| format!("{v:.2}"));
            let cut = ir_cut.map_or("no IR cut".to_string(), |nm| format!("IR cut at {nm} nm"));
            print_stdout(&format!(
                "{} under {}, {cut}, 24 ColorChecker patches, channels {}:\n\
                 condition number (R, G, B) {kappa}\nchromaticity spread {spread}\n\
                 condition number (all channels) {:.2}\n",
                s.name,
                light.name(),
                sel.channels
                    .iter()
                    .map(|c| c.letter().to_string())
                    .collect::<Vec<_>>()
                    .join(" "),
                sel.condition_number_all
            ))
        }
        SensorsAction::Show { name, qe_csv } => {
            let s = load_sensor(&name)?;
            if qe_csv {
                print_stdout(&s.qe.to_csv())
            } else {
                let head = format!(
                    "# chromadvs sensor '{}'. Edit and pass back with: chromadvs simulate ... --sensor FILE.toml\n\
                     # cfa: tile row by row ('/' between rows), letters R G B W; qe: builtin:NAME or a CSV path\n\
                     # (relative to this file). Per-channel overrides: add [channel.R] with any pixel key.\n",
                    s.name
                );
                print_stdout(&format!("{head}{}", s.to_toml()))
            }
        }
    }
}
