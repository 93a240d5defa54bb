//! `chromadvs demo`: the offline HTML report that reproduces the paper's figures.

use crate::{print_stderr, CliError};
use chromadvs::demo::{run_demo, DemoOptions};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

const AFTER_HELP: &str = "\
Simulates the built-in stimuli on the SDAVIS192 model, reconstructs them with every method from a
known, a white and a grey start, scores the reconstructions and writes DIR/index.html (open it in a
browser; it needs no network) with the paper's Fig. 2, 3 and 4, single-pixel traces, the colour
selectivity with and without an IR cut and tables of the measured numbers. DIR/data holds the
events, ground truth and reconstructions; DIR/results.json the numbers. Prints each scene's events
per channel and Mpixel/s.

Examples:
  chromadvs demo
  chromadvs demo -o /tmp/report && xdg-open /tmp/report/index.html
  chromadvs demo --overwrite                       replace the report of an earlier run

The folder is built under a temporary name and renamed into place when the report is complete; an
existing report is replaced only with --overwrite.";

#[derive(Args, Debug)]
#[command(after_help = AFTER_HELP)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(short = 'o', long = "output", value_name = "DIR", default_value = "chromadvs-demo")]
    output: PathBuf,
    /// No progress bar.
    #[arg(short, long)]
    quiet: bool,
    /// Replace an existing report folder (only one that holds nothing but a report).
    #[arg(long)]
    overwrite: bool,
}

pub fn run(args: DemoArgs) -> Result<(), CliError> {
    let pb = if args.quiet || !std::io::stderr().is_terminal() {
        ProgressBar::hidden()
    } else {
        let pb = ProgressBar::with_draw_target(Some(1), ProgressDrawTarget::stderr());
        if let Ok(style) = ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} {msg}") {
            pb.set_style(style);
        }
        pb
    };
    let bar = pb.clone();
    let result = run_demo(
        &DemoOptions {
            out: args.output.clone(),
            overwrite: args.overwrite,
        },
        &mut |done, total, what| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(what.to_string());
        },
    );
    pb.finish_and_clear();
    let report = result?;
    let index = std::fs::canonicalize(&report.index).unwrap_or(report.index.clone());
    let mut text = String::new();
    for s in &report.scenes {
        let sim = &s.simulation;
        let counts: Vec<String> = sim
            .channels
            .iter()
            .map(|c| format!("{} {}/{}", c.channel, c.on, c.off))
            .collect();
        text.push_str(&format!(
            "{:<14} {:<7} {:<7}  events ON/OFF per channel: {}  {:.1} Mpixel/s\n",
            s.spec.name,
            format!("{}x{}", sim.width, sim.height),
            s.spec.realism,
            counts.join(", "),
            sim.mpixels_per_s
        ));
    }
    text.push_str(&format!(
        "demo written in {:.1} s: {} pictures, {} scenes\nopen {}\n",
        report.wall_s,
        report.pictures.len(),
        report.scenes.len(),
        index.display()
    ));
    print_stderr(&text);
    Ok(())
}
