//! One demo scene: simulate a built-in stimulus with ground truth, reconstruct it with each method and score
//! every reconstruction with `evaluate`, keeping all files so the report's numbers can be checked.

use crate::config::{SimulateOptions, SimulationReport};
use crate::error::Result;
use crate::evaluate::{evaluate, EvalOptions, EvalReport};
use crate::frames::stimulus::checker::Motion;
use crate::reconstruct::{reconstruct, InitSpec, Method, ReconstructOptions, ReconstructReport};
use std::path::{Path, PathBuf};

/// What a scene is.
#[derive(Clone, Debug)]
pub struct SceneSpec {
    /// Folder name under `data/` and label in the report.
    pub name: &'static str,
    /// Simulator input, e.g. `stimulus:rainbow`.
    pub input: &'static str,
    /// Stimulus size, `WxH`.
    pub size: &'static str,
    /// `ideal` or `typical`.
    pub realism: &'static str,
    /// Stimulus frame rate, frames/s (reconstruction bins match its frame period).
    pub fps: f64,
    /// Length, s.
    pub duration_s: f64,
    /// Start the naive method from full-scale white (Fig. 4, the paper's protocol) instead of the true
    /// first frame (Fig. 2).
    pub init_white: bool,
    /// Score the 24 ColorChecker patches.
    pub checker: bool,
}

/// One method's result on a scene.
#[derive(Clone, Debug)]
pub struct MethodResult {
    /// The method.
    pub method: Method,
    /// Its frame folder.
    pub dir: PathBuf,
    /// What the reconstruction did.
    pub reconstruction: ReconstructReport,
    /// Its scores against the truth.
    pub eval: EvalReport,
}

/// A finished scene.
#[derive(Clone, Debug)]
pub struct SceneResult {
    /// The spec.
    pub spec: SceneSpec,
    /// `DIR/data/NAME`.
    pub dir: PathBuf,
    /// The simulation's counts.
    pub simulation: SimulationReport,
    /// One per method.
    pub methods: Vec<MethodResult>,
}

/// The methods every scene is reconstructed with.
pub const METHODS: [Method; 3] = [Method::Naive, Method::Poisson, Method::Complementary];

/// Bin length matching the stimulus frame period, ms.
pub fn bin_ms(spec: &SceneSpec) -> f64 {
    1000.0 / spec.fps
}

/// Simulates the scene into `root/data/NAME` (events.txt and truth/).
pub fn simulate(spec: &SceneSpec, root: &Path) -> Result<(PathBuf, SimulationReport)> {
    let dir = root.join("data").join(spec.name);
    std::fs::create_dir_all(&dir).map_err(|e| crate::Error::io(&dir, e))?;
    let opts = SimulateOptions {
        input: Some(spec.input.into()),
        output: Some(dir.join("events.txt")),
        sensor: Some("sdavis192".into()),
        size: Some(spec.size.into()),
        realism: Some(spec.realism.into()),
        fps: Some(spec.fps),
        duration: Some(spec.duration_s),
        seed: Some(1),
        save_frames: Some(dir.join("truth")),
        quiet: Some(true),
        ..Default::default()
    };
    let report = opts.prepare()?.run(&mut |_| {})?;
    Ok((dir, report))
}

/// Reconstructs the scene with `method` into `DIR/METHOD/` and scores it.
pub fn reconstruct_and_score(spec: &SceneSpec, dir: &Path, method: Method) -> Result<MethodResult> {
    let out = dir.join(method.name());
    let init = if spec.init_white || method == Method::Complementary {
        InitSpec::White
    } else {
        InitSpec::File(dir.join("truth/log/000000.npy"))
    };
    let opts = ReconstructOptions {
        method,
        bin_ms: bin_ms(spec),
        start_s: Some(0.0),
        init,
        ..Default::default()
    };
    let reconstruction = reconstruct(&dir.join("events.txt"), &out, &opts, &mut |_| {})?;
    let mut eval_opts = EvalOptions::new(dir.join("truth"), &out);
    eval_opts.checker = if spec.checker {
        Some(Motion::from_stimulus(spec.input)?)
    } else {
        None
    };
    let eval = evaluate(&eval_opts, &|_, _| {})?;
    Ok(MethodResult {
        method,
        dir: out,
        reconstruction,
        eval,
    })
}
