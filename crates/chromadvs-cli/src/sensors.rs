//! `chromadvs sensors`: list the presets, print one as TOML or its QE curves as CSV.

use crate::{print_stdout, CliError};
use chromadvs::config::load_sensor;
use chromadvs::sensor::presets::{preset, PRESET_NAMES};
use clap::{Args, Subcommand};

const AFTER_HELP: &str = "\
Examples:
  chromadvs sensors                                  list the presets
  chromadvs sensors show sdavis192 > my_sensor.toml  the preset as an editable TOML
  chromadvs simulate stimulus:checker --sensor my_sensor.toml -o events.txt
  chromadvs sensors show sdavis192 --qe-csv > qe.csv its QE curves (for --qe FILE)";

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
}

pub fn run(args: SensorsArgs) -> Result<(), CliError> {
    match args.action.unwrap_or(SensorsAction::List) {
        SensorsAction::List => {
            let mut rows = vec![["NAME".to_string(), "SIZE".into(), "CFA".into(), "DESCRIPTION".into()]];
            for name in PRESET_NAMES {
                let s = preset(name)?;
                rows.push([
                    s.name.clone(),
                    format!("{}x{}", s.width, s.height),
                    s.cfa.to_string(),
                    s.description.clone(),
                ]);
            }
            let w: Vec<usize> = (0..3)
                .map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0))
                .collect();
            let mut out = String::new();
            for r in &rows {
                out.push_str(&format!(
                    "{:<w0$}  {:<w1$}  {:<w2$}  {}\n",
                    r[0],
                    r[1],
                    r[2],
                    r[3],
                    w0 = w[0],
                    w1 = w[1],
                    w2 = w[2]
                ));
            }
            out.push_str("\n'chromadvs sensors show NAME' prints one as TOML for --sensor FILE.toml.\n");
            print_stdout(&out)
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
