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
    /// The start the figures show: white for Fig. 4 (the paper's protocol), the true first frame for Fig. 2.
    pub init_white: bool,
    /// Score the 24 ColorChecker patches.
    pub checker: bool,
}

/// How a reconstruction starts: one protocol per table of the report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Start {
    /// From the true first frame (`--init truth/log/000000.npy`).
    Known,
    /// From full-scale white (`--init white`), the paper's protocol for Fig. 4.
    White,
    /// From mid-grey (`--init gray`): nothing known about the scene.
    Blind,
}

impl Start {
    /// Every protocol, in the report's order.
    pub const ALL: [Start; 3] = [Start::Known, Start::White, Start::Blind];

    /// Short name, used in folder names (`naive_white`).
    pub fn name(self) -> &'static str {
        match self {
            Start::Known => "known",
            Start::White => "white",
            Start::Blind => "blind",
        }
    }

    /// The `--init` it stands for, in words.
    pub fn describe(self) -> &'static str {
        match self {
            Start::Known => "from the true first frame (--init truth/log/000000.npy)",
            Start::White => "from full-scale white (--init white)",
            Start::Blind => "from mid-grey, knowing nothing of the scene (--init gray)",
        }
    }
}

/// One method's result on a scene.
#[derive(Clone, Debug)]
pub struct MethodResult {
    /// The method.
    pub method: Method,
    /// How it started.
    pub start: Start,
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

/// The methods every scene is reconstructed with, from every start.
pub const METHODS: [Method; 3] = [Method::Naive, Method::Poisson, Method::Complementary];

/// The methods reconstructed from `start`: [`METHODS`], and from the blind start also the learned
/// network, which starts from events alone whatever `--init` says.
pub fn methods_for(start: Start) -> Vec<Method> {
    let mut methods = METHODS.to_vec();
    if start == Start::Blind {
        methods.push(Method::Learned);
    }
    methods
}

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

/// The start a scene's figures show.
pub fn figure_start(spec: &SceneSpec) -> Start {
    if spec.init_white {
        Start::White
    } else {
        Start::Known
    }
}

/// Folder of one reconstruction, `DIR/METHOD_START`.
pub fn recon_dir(dir: &Path, method: Method, start: Start) -> PathBuf {
    dir.join(format!("{}_{}", method.name(), start.name()))
}

/// Reconstructs the scene with `method` from `start` into `DIR/METHOD_START/` and scores it.
pub fn reconstruct_and_score(spec: &SceneSpec, dir: &Path, method: Method, start: Start) -> Result<MethodResult> {
    let out = recon_dir(dir, method, start);
    let init = match start {
        Start::Known => InitSpec::File(dir.join("truth/log/000000.npy")),
        Start::White => InitSpec::White,
        Start::Blind => InitSpec::Gray,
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
        start,
        dir: out,
        reconstruction,
        eval,
    })
}
