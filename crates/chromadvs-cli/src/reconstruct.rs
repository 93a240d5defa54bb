//! `chromadvs reconstruct` and `chromadvs calibrate-color` (being written).

use crate::CliError;
use clap::Args;

/// Options of `chromadvs reconstruct`.
#[derive(Args, Debug)]
pub struct ReconstructArgs {}

/// Options of `chromadvs calibrate-color`.
#[derive(Args, Debug)]
pub struct CalibrateArgs {}

pub fn run_reconstruct(_args: ReconstructArgs) -> Result<(), CliError> {
    Err(chromadvs::Error::External("reconstruct: not implemented yet".into()).into())
}

pub fn run_calibrate(_args: CalibrateArgs) -> Result<(), CliError> {
    Err(chromadvs::Error::External("calibrate-color: not implemented yet".into()).into())
}
