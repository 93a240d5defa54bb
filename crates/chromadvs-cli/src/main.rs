//! `chromadvs`: the command-line front end of the chromadvs library. It parses arguments and calls
//! the library; every model, file format and check lives in the library.
//!
//! Errors are printed as one line `chromadvs: error: <message>` on stderr, control characters escaped.
//! Exit codes: 0 success, 2 usage or parameter error, 1 input, output or format error, 128 + N when
//! signal N (SIGINT 2, SIGTERM 15, SIGHUP 1) stopped the run.
//!
//! On SIGINT, SIGTERM or SIGHUP the run stops at its next frame or batch and removes its temporary
//! files; a run that does not get there within [`SIGNAL_GRACE`] (blocked on a pipe, say), or a second
//! signal, has its temporary files removed by the signal thread, which then exits.

mod batch;
mod convert;
mod demo;
mod eval;
mod filter;
mod info;
mod plot;
mod qe;
mod reconstruct;
mod render;
mod sensors;
mod simulate;

use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

/// How long a signalled run may take to stop by itself before the signal thread cleans up and exits.
pub const SIGNAL_GRACE: Duration = Duration::from_secs(2);

const AFTER_HELP: &str = "\
Examples:
  chromadvs demo                                   the HTML report: open chromadvs-demo/index.html
  chromadvs simulate stimulus:checker -o events.txt
  chromadvs simulate frames/ --fps 240 -o events.txt
  chromadvs simulate clip.mp4 --realism typical -o events.txt
  chromadvs convert recording.raw events.h5
  chromadvs filter events.aedat4 -o clean.aedat4
  chromadvs info recording.aedat4 --json
  chromadvs sensors
  chromadvs sensors show sdavis192 > my_sensor.toml

Run 'chromadvs <COMMAND> --help' for the options of a command.";

/// Colour event-camera (colour DVS) simulator.
#[derive(Parser, Debug)]
#[command(
    name = "chromadvs",
    version,
    about = "chromadvs: colour event-camera (colour DVS) simulator and event-file toolkit",
    after_help = AFTER_HELP
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Memory the run may use for buffers sized by its inputs (sensors, packets, chunks, tables), e.g.
    /// 8G, 1.5GiB, 500MB; default 3/4 of the memory this process can use. A file whose header claims
    /// more fails with an error naming the file and the size instead of exhausting memory.
    #[arg(long, global = true, value_name = "SIZE")]
    memory_limit: Option<String>,
}

/// The run's memory budget (`--memory-limit`), set once in `main` before the command runs.
static BUDGET: std::sync::OnceLock<chromadvs::limits::Limits> = std::sync::OnceLock::new();

/// A `--format` value as the library's [`chromadvs::formats::Format`], parsed once here at the edge;
/// an unknown name is a parameter error listing the formats.
pub fn parse_format(name: Option<&str>) -> Result<Option<chromadvs::formats::Format>, chromadvs::Error> {
    name.map(chromadvs::formats::Format::parse).transpose()
}

/// A `--compression` value as the library's [`chromadvs::formats::Compression`], parsed once here
/// against the format `output` is written in (`format`, else its extension); a value that format does
/// not take is a parameter error listing its choices.
pub fn parse_compression(
    text: Option<&str>,
    output: &std::path::Path,
    format: Option<chromadvs::formats::Format>,
) -> Result<Option<chromadvs::formats::Compression>, chromadvs::Error> {
    let Some(text) = text else {
        return Ok(None);
    };
    let format = chromadvs::formats::sink_format(output, format)?;
    chromadvs::formats::Compression::parse(text, format).map(Some)
}

/// The run's memory budget: every source and sensor-sized buffer of the command reserves from it, so
/// their reservations add up.
pub fn budget() -> chromadvs::limits::Limits {
    BUDGET.get().cloned().unwrap_or_default()
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Simulate a colour event camera watching INPUT; write its events to OUT.
    Simulate(Box<simulate::SimulateArgs>),
    /// Write the offline HTML report reproducing the paper's figures (default folder chromadvs-demo/).
    Demo(demo::DemoArgs),
    /// Reconstruct colour video from colour events (naive, poisson or complementary).
    Reconstruct(Box<reconstruct::ReconstructArgs>),
    /// Fit a 3x3 colour-correction matrix from a reconstruction of a ColorChecker.
    CalibrateColor(reconstruct::CalibrateArgs),
    /// Compare reconstructed frames with ground truth: MSE, PSNR, SSIM, CIEDE2000.
    Eval(eval::EvalArgs),
    /// Remove noise events (background activity, refractory, hot pixels), any format to any format.
    Filter(Box<filter::FilterArgs>),
    /// Convert an event file to another format (AEDAT 2/3.1/4, EVT 2/3, DAT, HDF5, NumPy, text).
    Convert(convert::ConvertArgs),
    /// Convert a whole dataset of clips (a manifest), sharded over machines or cluster array jobs.
    Batch(Box<batch::BatchArgs>),
    /// Show what an event file holds: format, sensor, CFA, counts per channel, times, rates.
    Info(info::InfoArgs),
    /// Render events as frames: DVS histogram, colour events or time surface (PNG folder, GIF, mp4).
    Render(render::RenderArgs),
    /// Plot a sensor's QE curves or one pixel's events and brightness (SVG or PNG).
    Plot(plot::PlotArgs),
    /// List the built-in sensor presets, or print one as TOML or its QE curves as CSV.
    Sensors(sensors::SensorsArgs),
    /// Turn a monochromator sweep (pixel and reference-diode photocurrents) into a QE table for --qe.
    Qe(qe::QeArgs),
}

/// A failure of the command, with its exit code.
#[derive(Debug)]
pub enum CliError {
    /// From the library.
    Lib(chromadvs::Error),
    /// Writing to stdout failed (other than a closed pipe).
    Stdout(std::io::Error),
}

impl From<chromadvs::Error> for CliError {
    fn from(e: chromadvs::Error) -> Self {
        CliError::Lib(e)
    }
}

impl CliError {
    fn exit_code(&self) -> u8 {
        match self {
            CliError::Lib(chromadvs::Error::Parameter { .. }) => 2,
            CliError::Lib(chromadvs::Error::Interrupted { signal }) => 128u8.saturating_add(*signal as u8),
            CliError::Lib(_) | CliError::Stdout(_) => 1,
        }
    }

    fn message(&self) -> String {
        match self {
            CliError::Lib(e) => e.to_string(),
            CliError::Stdout(e) => format!("stdout: {e}"),
        }
    }
}

/// Writes `text` to stdout; a closed pipe (`chromadvs sensors | head`) is not an error.
pub fn print_stdout(text: &str) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(CliError::Stdout(e)),
    }
}

/// Writes `text` to stderr, ignoring failures (there is nowhere left to report them).
pub fn print_stderr(text: &str) {
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
}

/// Prints the one-line error message (control characters escaped, whatever produced it).
fn report_error(message: &str) {
    let one_line = message.split_whitespace().collect::<Vec<_>>().join(" ");
    print_stderr(&format!(
        "chromadvs: error: {}\n",
        chromadvs::error::escape_controls(&one_line)
    ));
}

/// Prints a one-line warning (something the run could not keep), also with `--quiet`.
pub fn report_warning(message: &str) {
    print_stderr(&format!(
        "chromadvs: warning: {}\n",
        chromadvs::error::escape_controls(message)
    ));
}

/// Handles SIGINT, SIGTERM and SIGHUP on a thread of their own: the first asks the run to stop
/// ([`chromadvs::io::interrupt`]); if the process is still running after [`SIGNAL_GRACE`], or on a second
/// signal, the temporary files are removed here and the process exits with 128 + the signal.
#[cfg(unix)]
fn handle_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        return;
    };
    let _ = std::thread::Builder::new()
        .name("chromadvs-signals".into())
        .spawn(move || {
            let Some(signal) = signals.wait().next() else {
                return;
            };
            chromadvs::io::interrupt::request(signal);
            let step = Duration::from_millis(20);
            let mut waited = Duration::ZERO;
            while waited < SIGNAL_GRACE && signals.pending().next().is_none() {
                std::thread::sleep(step);
                waited += step;
            }
            chromadvs::io::output::remove_all_staged();
            report_error(&chromadvs::Error::Interrupted { signal }.to_string());
            std::process::exit(128 + signal);
        });
}

#[cfg(not(unix))]
fn handle_signals() {}

/// A clap error as one line: its first line plus its tip, if any.
fn clap_one_line(e: &clap::Error) -> String {
    let text = e.render().to_string();
    let mut lines = text.lines().map(str::trim).filter(|l| !l.is_empty());
    let first = lines.next().unwrap_or("invalid arguments");
    let first = first.strip_prefix("error:").unwrap_or(first).trim();
    let tip = lines.find(|l| l.starts_with("tip:"));
    let mut msg = first.to_string();
    if let Some(t) = tip {
        msg.push_str(&format!(" ({t})"));
    }
    msg.push_str("; see --help");
    msg
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            return match e.kind() {
                ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
                    let _ = e.print();
                    ExitCode::SUCCESS
                }
                ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
                    let _ = e.print();
                    ExitCode::from(2)
                }
                _ => {
                    report_error(&clap_one_line(&e));
                    ExitCode::from(2)
                }
            };
        }
    };
    handle_signals();
    if let Some(text) = &cli.memory_limit {
        match chromadvs::limits::Limits::parse(text, "--memory-limit") {
            Ok(l) => {
                let _ = BUDGET.set(l);
            }
            Err(e) => {
                report_error(&e.to_string());
                return ExitCode::from(2);
            }
        }
    } else {
        let _ = BUDGET.set(chromadvs::limits::Limits::default());
    }
    let result = match cli.command {
        Command::Simulate(args) => simulate::run(*args),
        Command::Demo(args) => demo::run(args),
        Command::Reconstruct(args) => reconstruct::run_reconstruct(*args),
        Command::CalibrateColor(args) => reconstruct::run_calibrate(args),
        Command::Eval(args) => eval::run(args),
        Command::Filter(args) => filter::run(*args),
        Command::Convert(args) => convert::run(args),
        Command::Info(args) => info::run(args),
        Command::Batch(args) => batch::run(*args),
        Command::Render(args) => render::run(args),
        Command::Plot(args) => plot::run(args),
        Command::Sensors(args) => sensors::run(args),
        Command::Qe(args) => qe::run(args),
    };
    let interrupted = chromadvs::io::interrupt::requested();
    match (result, interrupted) {
        (Ok(()), None) => ExitCode::SUCCESS,
        (Ok(()), Some(signal)) => {
            report_error(&format!(
                "interrupted by {} after the run had finished; its outputs are complete",
                chromadvs::error::signal_name(signal)
            ));
            ExitCode::from(128u8.saturating_add(signal as u8))
        }
        // Whatever failed after a signal (a child killed by the same Ctrl-C, say) failed because of it.
        (Err(_), Some(signal)) => {
            report_error(&chromadvs::Error::Interrupted { signal }.to_string());
            ExitCode::from(128u8.saturating_add(signal as u8))
        }
        (Err(e), None) => {
            report_error(&e.message());
            ExitCode::from(e.exit_code())
        }
    }
}

#[cfg(test)]
mod help_tests {
    use super::Cli;
    use clap::CommandFactory;

    /// Help is wrapped at 100 columns when the terminal width is unknown; a longer line of a
    /// command's hand-formatted notes would be re-wrapped mid-sentence, so none may be longer.
    #[test]
    fn after_help_lines_fit_100_columns() {
        let cli = Cli::command();
        let mut cmds: Vec<&clap::Command> = vec![&cli];
        let mut i = 0;
        while i < cmds.len() {
            cmds.extend(cmds[i].get_subcommands());
            i += 1;
        }
        let mut long = Vec::new();
        for c in cmds {
            if let Some(text) = c.get_after_help() {
                for line in text.to_string().lines().filter(|l| l.chars().count() > 100) {
                    long.push(format!("{}: {} columns: {line}", c.get_name(), line.chars().count()));
                }
            }
        }
        assert!(
            long.is_empty(),
            "after-help lines over 100 columns:\n{}",
            long.join("\n")
        );
    }
}
