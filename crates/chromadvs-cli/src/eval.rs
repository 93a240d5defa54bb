//! `chromadvs eval` (being written).

use crate::CliError;
use clap::Args;

/// Options of `chromadvs eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {}

pub fn run(_args: EvalArgs) -> Result<(), CliError> {
    Err(chromadvs::Error::External("eval: not implemented yet".into()).into())
}
