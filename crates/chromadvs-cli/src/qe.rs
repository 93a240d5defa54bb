//! `chromadvs qe SWEEP.csv -o qe.csv`: a monochromator sweep against a reference photodiode → the QE
//! table that `--qe` reads. Flags → [`SweepAreas`]; the library does the arithmetic and the checks.

use crate::{print_stderr, CliError};
use chromadvs::io::atomic::write_atomic;
use chromadvs::io::output::Outputs;
use chromadvs::sensor::qe_sweep::{load_sweep, SweepAreas};
use chromadvs::sensor::Channel;
use clap::Args;
use std::path::PathBuf;

const AFTER_HELP: &str = "\
SWEEP.csv has a header and one row per wavelength (increasing), columns by name in any order:
  wavelength_nm
  R, G, B and/or W           photocurrent of one pixel of that channel, A (dark current removed)
  ref_current_A              the reference photodiode's photocurrent, A
  ref_qe                     the reference diode's QE (fraction), or instead
  ref_responsivity_A_per_W   its responsivity, A/W (QE = R * 1239.84 / wavelength_nm)

The same irradiance reaches both detectors, so per wavelength
  QE = QE_ref * (I_pixel / I_ref) * A_ref / (A_pixel * fill factor)
(the paper's normalisation; give --fill-factor 1 and the measured area as --pixel-area-um2 if
you measured an optical area). The output must cover 300-1100 nm at most 10 nm apart, as every
--qe table must.

Examples:
  chromadvs qe sweep.csv --pixel-area-um2 342.25 --fill-factor 0.212 --ref-area-mm2 100 -o qe.csv
  target/release/chromadvs simulate stimulus:checker --sensor sdavis192 --qe qe.csv -o events.txt

An existing output is an error unless --overwrite is given.

Exit status: 0 success, 2 bad parameter, 1 input/output/format error.";

/// Options of `chromadvs qe`.
#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct QeArgs {
    /// The sweep, CSV (see below).
    sweep: PathBuf,
    /// Output QE table (CSV, as `--qe` reads).
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
    /// Pixel area, µm² (pitch², e.g. 342.25 for 18.5 µm pixels).
    #[arg(long, value_name = "UM2")]
    pixel_area_um2: f64,
    /// Photosensitive fraction of the pixel area (the paper's sensor: 0.212).
    #[arg(long, value_name = "F")]
    fill_factor: f64,
    /// Reference photodiode's active area, mm².
    #[arg(long, value_name = "MM2")]
    ref_area_mm2: f64,
    /// Replace the output file if it exists.
    #[arg(long)]
    overwrite: bool,
}

pub fn run(args: QeArgs) -> Result<(), CliError> {
    let areas = SweepAreas {
        pixel_um2: args.pixel_area_um2,
        fill_factor: args.fill_factor,
        reference_mm2: args.ref_area_mm2,
    };
    let outputs = Outputs::new(args.overwrite).protect(&args.sweep);
    outputs.check_file(&args.output)?;
    let qe = load_sweep(&args.sweep, &areas)?;
    write_atomic(&args.output, qe.to_csv().as_bytes(), &outputs)?;
    let wl = qe.wavelengths_nm();
    let peaks: Vec<String> = Channel::ALL
        .into_iter()
        .filter_map(|c| {
            let v = qe.samples(c)?;
            let (k, max) = v
                .iter()
                .enumerate()
                .fold((0, 0.0), |a, (k, &x)| if x > a.1 { (k, x) } else { a });
            Some(format!("{c} {:.1} % at {} nm", max * 100.0, wl[k]))
        })
        .collect();
    print_stderr(&format!(
        "wrote {}: {} wavelengths, {}–{} nm; peak QE {}\n",
        args.output.display(),
        wl.len(),
        wl[0],
        wl[wl.len() - 1],
        peaks.join(", ")
    ));
    Ok(())
}
