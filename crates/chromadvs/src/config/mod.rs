//! The options of a simulation run (`chromadvs simulate`), as one serde model that command-line flags
//! and `--config FILE.toml` both fill, and their resolution into a sensor, a simulation config, an
//! opened input and output settings.
//!
//! # Layering
//!
//! Options are [`SimulateOptions`]; a config file is read with [`SimulateOptions::load`], and flags
//! given on the command line win over file values ([`SimulateOptions::overlay`]). Resolution
//! ([`SimulateOptions::prepare`]) then builds the sensor in this order, each step overriding the
//! previous one:
//!
//! 1. the sensor: a preset name (`sdavis192` by default) or a sensor TOML file ([`load_sensor`]);
//! 2. `qe`: a QE CSV replacing the sensor's curves (the sensor's `qe_source` becomes the path);
//! 3. `realism`: `typical` switches every non-ideality on ([`PixelParams::with_typical_realism`]);
//! 4. individual pixel parameters (`theta_on`, `sigma_theta`, then `sigma_theta_on`/`_off`, ...), which
//!    set the sensor-wide `pixel` values. Per-channel overrides written in a sensor TOML
//!    (`[channel.R]` ...) still apply on top for their channel.
//!
//! # Sensor size
//!
//! * Stimuli are rendered at 32 × 32 ([`DEFAULT_STIMULUS_SIZE`], the paper's size) unless `size` or
//!   `resize` is given (`resize = "sensor"` renders them at the sensor's own size); the sensor takes
//!   the stimulus size ([`Sensor::with_size`]).
//! * Files (image folders, GIFs, videos) are never resampled unless `resize` is given: without it the
//!   sensor takes the input's size. `resize = "WxH"` resamples the input to W × H (and the sensor
//!   takes that size); `resize = "sensor"` resamples the input to the sensor's size.
//!
//! Every size change of the sensor is reported in [`PreparedSimulation::notes`].
//!
//! # Paths in config files
//!
//! Relative paths in a config file (input, output, sensor file, QE CSV, folders) are taken relative to
//! the config file's folder, so a config file and its data can move together.
//!
//! # Example
//!
//! ```
//! use chromadvs::config::SimulateOptions;
//! # let dir = tempfile::tempdir().unwrap();
//! let opts = SimulateOptions {
//!     input: Some("stimulus:blobs".into()),
//!     output: Some(dir.path().join("events.txt")),
//!     size: Some("32x32".into()),
//!     duration: Some(0.05),
//!     realism: Some("typical".into()),
//!     ..Default::default()
//! };
//! let report = opts.prepare()?.run(&mut |_progress| {})?;
//! assert!(report.events_total > 0);
//! assert_eq!(report.run.frames, 51);
//! # Ok::<(), chromadvs::Error>(())
//! ```

use crate::error::{Error, Result, ResultExt};
use crate::formats::{self, Compression, Format, SinkOptions, StreamInfo};
use crate::frames::open::{open_input, InputOptions, STIMULUS_PREFIX};
use crate::frames::resize::Fit;
use crate::frames::FrameSource;
use crate::io::labels::LabelWriter;
use crate::io::output::Outputs;
use crate::io::output_dir::{Layout, OutputDir};
use crate::limits::Limits;
use crate::sensor::{presets, Channel, InputGamma, PixelOverrides, PixelParams, QeCurves, Sensor};
use crate::simulate::run::{self, ApsDirSink, Progress, RunSummary, TruthWriter};
use crate::simulate::{ApsConfig, SimulationConfig, Simulator, DEFAULT_LOG_EPS};
use crate::spectral::Illuminant;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

mod report;
use crate::frames::limit::Limited;
pub use report::{ChannelCounts, SimulationReport};

/// The sensor used when none is named.
pub const DEFAULT_SENSOR: &str = "sdavis192";

/// `--realism`: which non-idealities are on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Realism {
    /// The paper's ideal model: the sensor's own parameters (every preset is ideal).
    #[default]
    Ideal,
    /// Every non-ideality on with the documented typical values.
    Typical,
}

impl Realism {
    /// Parses `ideal` or `typical`.
    pub fn parse(s: &str) -> Result<Realism> {
        match s.to_ascii_lowercase().as_str() {
            "ideal" => Ok(Realism::Ideal),
            "typical" => Ok(Realism::Typical),
            _ => Err(Error::param("--realism", format!("'{s}' (use ideal or typical)"))),
        }
    }

    /// The name as written on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Realism::Ideal => "ideal",
            Realism::Typical => "typical",
        }
    }
}

/// Wavelengths of the input primaries: `"650,510,470"` on the command line, or an array in TOML.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Primaries {
    /// `[650.0, 510.0, 470.0]`
    List([f64; 3]),
    /// `"650,510,470"`
    Text(String),
}

impl Primaries {
    /// The three wavelengths, nm.
    pub fn resolve(&self) -> Result<[f64; 3]> {
        match self {
            Primaries::List(v) => Ok(*v),
            Primaries::Text(s) => parse_primaries(s),
        }
    }
}

/// Parses `R,G,B` wavelengths in nm, e.g. `650,510,470`.
pub fn parse_primaries(s: &str) -> Result<[f64; 3]> {
    let bad = || {
        Error::param(
            "--primaries-nm",
            format!("'{s}' (give three wavelengths in nm: R,G,B, e.g. 650,510,470)"),
        )
    };
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(bad());
    }
    let mut v = [0.0; 3];
    for (slot, p) in v.iter_mut().zip(parts) {
        *slot = p.parse::<f64>().map_err(|_| bad())?;
        if !slot.is_finite() {
            return Err(bad());
        }
    }
    Ok(v)
}

/// Parses a size `WxH` (e.g. `64x48`); `flag` names the option in errors.
pub fn parse_size(s: &str, flag: &str) -> Result<(usize, usize)> {
    let bad = || Error::param(flag, format!("'{s}' (write the size as WxH, e.g. 64x48)"));
    let t = s.trim().to_ascii_lowercase().replace('×', "x");
    let (w, h) = t.split_once('x').ok_or_else(bad)?;
    let w: usize = w.trim().parse().map_err(|_| bad())?;
    let h: usize = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
        return Err(Error::param(flag, format!("'{s}' has a zero side")));
    }
    if w > crate::sensor::MAX_SENSOR_SIDE || h > crate::sensor::MAX_SENSOR_SIDE {
        return Err(Error::param(
            flag,
            format!("'{s}': each side must be at most {}", crate::sensor::MAX_SENSOR_SIDE),
        ));
    }
    Ok((w, h))
}

/// A sensor by name or file: a preset name ([`presets::PRESET_NAMES`]) or the path of a sensor TOML
/// (as `chromadvs sensors show NAME` prints).
pub fn load_sensor(spec: &str) -> Result<Sensor> {
    if presets::PRESET_NAMES.contains(&spec) {
        return presets::preset(spec);
    }
    let p = Path::new(spec);
    let looks_like_file = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("toml"))
        || spec.contains('/')
        || spec.contains(std::path::MAIN_SEPARATOR)
        || p.exists();
    if looks_like_file {
        return Sensor::load(p);
    }
    Err(Error::param(
        "--sensor",
        format!(
            "unknown preset '{spec}' (presets: {}; or give a sensor .toml file)",
            presets::PRESET_NAMES.join(", ")
        ),
    ))
}

/// Size of a built-in stimulus when neither --size nor --resize is given (the paper's 32x32).
pub const DEFAULT_STIMULUS_SIZE: (usize, usize) = (32, 32);

/// Every option of `chromadvs simulate`. All fields are optional; unset fields take the defaults
/// documented on each. In a config file the keys are these field names (`theta_on = 0.3`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimulateOptions {
    /// INPUT: `stimulus:rainbow|blobs|checker`, an image folder, a `.gif` or a video file.
    pub input: Option<String>,
    /// `-o OUT`: the event file.
    pub output: Option<PathBuf>,
    /// `--format F`: output format, overriding the extension of `output`.
    pub format: Option<String>,
    /// `--compression C`: for AEDAT 4 (`lz4`, `zstd`, `none`) and HDF5 (`gzip`, `none`, `blosc-zstd`).
    pub compression: Option<String>,
    /// `--message-window W`: how ROS bag / MCAP outputs cut events into messages (`33ms`, `5000ev`,
    /// `10ms,5000ev`; default 1/30 s, as `rpg_dvs_ros`).
    pub message_window: Option<String>,
    /// `--sensor NAME|FILE.toml` (default [`DEFAULT_SENSOR`]).
    pub sensor: Option<String>,
    /// `--qe FILE`: QE curves CSV replacing the sensor's.
    pub qe: Option<PathBuf>,
    /// `--ir-cut NM`: an IR-cut (hot mirror) filter in front of the sensor, 50 % at NM nm
    /// ([`QeCurves::with_ir_cut`]). Also read under the flag's own name, `ir_cut` (the Python
    /// keyword is the flag's name).
    #[serde(alias = "ir_cut")]
    pub ir_cut_nm: Option<f64>,
    /// `--illuminant d65|a|led|e`: render a chart stimulus from reflectance spectra under this
    /// light, or light a cube folder's reflectances ([`crate::spectral`]).
    pub illuminant: Option<String>,
    /// `--realism ideal|typical` (default ideal).
    pub realism: Option<String>,
    /// `--theta-on`, log units.
    pub theta_on: Option<f64>,
    /// `--theta-off`, log units.
    pub theta_off: Option<f64>,
    /// `--sigma-theta`: sets both `sigma_theta_on` and `sigma_theta_off`.
    pub sigma_theta: Option<f64>,
    /// `--sigma-theta-on` (wins over `sigma_theta`).
    pub sigma_theta_on: Option<f64>,
    /// `--sigma-theta-off` (wins over `sigma_theta`).
    pub sigma_theta_off: Option<f64>,
    /// `--refractory-us`.
    pub refractory_us: Option<f64>,
    /// `--cutoff-hz`.
    pub cutoff_hz: Option<f64>,
    /// `--leak-hz`.
    pub leak_hz: Option<f64>,
    /// `--leak-spread-decades`.
    pub leak_spread_decades: Option<f64>,
    /// `--shot-hz`.
    pub shot_hz: Option<f64>,
    /// `--hot-pixel-fraction`.
    pub hot_pixel_fraction: Option<f64>,
    /// `--hot-pixel-hz`.
    pub hot_pixel_hz: Option<f64>,
    /// `--log-eps` (default 1e-3).
    pub log_eps: Option<f64>,
    /// `--input-gamma srgb|linear` (default srgb).
    pub input_gamma: Option<String>,
    /// `--seed` (default 0).
    pub seed: Option<u64>,
    /// `--primaries-nm R,G,B` (default: the sensor's, 650,510,470 for the presets).
    pub primaries_nm: Option<Primaries>,
    /// `--fps F`: frame rate of image folders (instead of `timestamps.txt`) and stimuli (default 1000).
    pub fps: Option<f64>,
    /// `--resize WxH|sensor`: resample the input.
    pub resize: Option<String>,
    /// `--resize-fit stretch|crop|pad`: how `--resize` treats another aspect ratio (default stretch).
    pub resize_fit: Option<String>,
    /// `--size WxH`: stimulus size (default: the sensor's size).
    pub size: Option<String>,
    /// `--duration S`: stimulus length (default 1 s); for files, stop after S seconds of input.
    pub duration: Option<f64>,
    /// `--threads N` (default: all cores).
    pub threads: Option<usize>,
    /// `--save-frames DIR`: write the ground truth the sensor saw.
    pub save_frames: Option<PathBuf>,
    /// `--noise-labels FILE.npy`: write what made each event ([`crate::io::labels`]).
    pub noise_labels: Option<PathBuf>,
    /// `--aps-fps F`: APS frame rate (default 25 when `aps_dir` is given).
    pub aps_fps: Option<f64>,
    /// `--aps-exposure-us` (default 10000).
    pub aps_exposure_us: Option<f64>,
    /// `--aps-read-noise`, digital numbers (default 2).
    pub aps_read_noise: Option<f64>,
    /// `--aps-dir DIR`: write APS frames as 16-bit PNG into DIR.
    pub aps_dir: Option<PathBuf>,
    /// `--quiet`: no progress bar and no summary.
    pub quiet: Option<bool>,
    /// `--summary-json FILE`: write the run summary as JSON.
    pub summary_json: Option<PathBuf>,
    /// `--overwrite`: replace existing outputs (default: refuse to).
    pub overwrite: Option<bool>,
}

macro_rules! overlay_fields {
    ($base:ident, $over:ident; $($f:ident),* $(,)?) => {
        SimulateOptions { $($f: $over.$f.or($base.$f)),* }
    };
}

impl SimulateOptions {
    /// Parses a config file's text; `origin` names the file in errors and anchors relative paths.
    pub fn from_toml(text: &str, origin: &Path) -> Result<SimulateOptions> {
        let mut o: SimulateOptions = toml::from_str(text).map_err(|e| {
            let place = e
                .span()
                .map(|s| format!("line {}", text[..s.start.min(text.len())].matches('\n').count() + 1))
                .unwrap_or_else(|| "toml".into());
            let mut msg = e.message().trim().replace('\n', " ");
            if msg.contains("unknown field") && msg.contains('-') {
                msg.push_str(" (config keys use underscores: theta_on, not theta-on)");
            }
            Error::format(origin, place, msg)
        })?;
        if let Some(dir) = origin.parent().filter(|d| !d.as_os_str().is_empty()) {
            let anchor = |p: &mut Option<PathBuf>| {
                if let Some(path) = p.as_mut() {
                    if path.is_relative() {
                        *path = dir.join(&*path);
                    }
                }
            };
            anchor(&mut o.output);
            anchor(&mut o.qe);
            anchor(&mut o.save_frames);
            anchor(&mut o.noise_labels);
            anchor(&mut o.aps_dir);
            anchor(&mut o.summary_json);
            let anchor_spec = |s: &mut Option<String>, keep: &dyn Fn(&str) -> bool| {
                if let Some(v) = s.as_mut() {
                    if !keep(v) && Path::new(v.as_str()).is_relative() {
                        *v = dir.join(v.as_str()).to_string_lossy().into_owned();
                    }
                }
            };
            anchor_spec(&mut o.input, &|v| v.starts_with(STIMULUS_PREFIX));
            anchor_spec(&mut o.sensor, &|v| presets::PRESET_NAMES.contains(&v));
        }
        Ok(o)
    }

    /// Loads a config file.
    pub fn load(path: &Path) -> Result<SimulateOptions> {
        let text = std::fs::read_to_string(path).at(path)?;
        SimulateOptions::from_toml(&text, path)
    }

    /// These options with every field set in `over` replaced by `over`'s value (flags over a file).
    pub fn overlay(self, over: SimulateOptions) -> SimulateOptions {
        let base = self;
        overlay_fields!(base, over;
            input, output, format, compression, message_window, sensor, qe, ir_cut_nm, illuminant, realism, theta_on, theta_off, sigma_theta, sigma_theta_on,
            sigma_theta_off, refractory_us, cutoff_hz, leak_hz, leak_spread_decades, shot_hz,
            hot_pixel_fraction, hot_pixel_hz, log_eps, input_gamma, seed, primaries_nm, fps, resize, resize_fit, size,
            duration, threads, save_frames, noise_labels, aps_fps, aps_exposure_us, aps_read_noise, aps_dir, quiet,
            summary_json, overwrite,
        )
    }

    /// The realism level.
    pub fn realism(&self) -> Result<Realism> {
        self.realism
            .as_deref()
            .map(Realism::parse)
            .transpose()
            .map(Option::unwrap_or_default)
    }

    /// The pixel-parameter flags as overrides of the sensor-wide values (`sigma_theta` sets both
    /// mismatch values; `sigma_theta_on`/`_off` win over it).
    pub fn pixel_overrides(&self) -> PixelOverrides {
        PixelOverrides {
            theta_on: self.theta_on,
            theta_off: self.theta_off,
            sigma_theta_on: self.sigma_theta_on.or(self.sigma_theta),
            sigma_theta_off: self.sigma_theta_off.or(self.sigma_theta),
            refractory_us: self.refractory_us,
            cutoff_hz: self.cutoff_hz,
            leak_hz: self.leak_hz,
            leak_spread_decades: self.leak_spread_decades,
            shot_hz: self.shot_hz,
            hot_pixel_fraction: self.hot_pixel_fraction,
            hot_pixel_hz: self.hot_pixel_hz,
        }
    }

    /// The sensor after the preset/file, QE, realism and pixel-parameter layers, before any size
    /// change for the input.
    pub fn resolve_sensor(&self) -> Result<Sensor> {
        let mut sensor = load_sensor(self.sensor.as_deref().unwrap_or(DEFAULT_SENSOR))?;
        if let Some(qe) = &self.qe {
            sensor.qe = QeCurves::load(qe)?;
            sensor.qe_source = qe.to_string_lossy().into_owned();
        }
        if let Some(nm) = self.ir_cut_nm {
            sensor.qe = sensor.qe.with_ir_cut(nm)?;
            sensor.qe_source = format!("{} through an IR cut at {nm} nm", sensor.qe_source);
        }
        if let Some(p) = &self.primaries_nm {
            sensor.primaries_nm = p.resolve()?;
        }
        if self.realism()? == Realism::Typical {
            sensor.pixel = sensor.pixel.with_typical_realism();
        }
        sensor.pixel = self.pixel_overrides().apply(&sensor.pixel);
        // Name the flag in the message when a flag set the bad value.
        sensor.pixel.validate("pixel").map_err(|e| match e {
            Error::Parameter { name, problem } => {
                let field = name.strip_prefix("pixel ").unwrap_or(&name).to_string();
                Error::Parameter {
                    name: format!("--{} (sensor {} pixel.{field})", field.replace('_', "-"), sensor.name),
                    problem,
                }
            }
            other => other,
        })?;
        sensor.validate()?;
        Ok(sensor)
    }

    /// The simulation settings (ε, gamma, seed, APS).
    pub fn resolve_config(&self) -> Result<SimulationConfig> {
        let log_eps = self.log_eps.unwrap_or(DEFAULT_LOG_EPS);
        crate::simulate::check_log_eps(log_eps)?;
        let input_gamma = match &self.input_gamma {
            Some(s) => InputGamma::parse(s)?,
            None => InputGamma::Srgb,
        };
        let want_aps = self.aps_fps.is_some() || self.aps_dir.is_some();
        let aps = if want_aps {
            let d = ApsConfig::default();
            let a = ApsConfig {
                fps: self.aps_fps.unwrap_or(d.fps),
                exposure_us: self.aps_exposure_us.unwrap_or(d.exposure_us),
                read_noise_dn: self.aps_read_noise.unwrap_or(d.read_noise_dn),
                bits: d.bits,
            };
            a.validate()?;
            Some(a)
        } else {
            for (v, flag) in [
                (self.aps_exposure_us, "--aps-exposure-us"),
                (self.aps_read_noise, "--aps-read-noise"),
            ] {
                if v.is_some() {
                    return Err(Error::param(flag, "has no effect without --aps-fps or --aps-dir"));
                }
            }
            None
        };
        Ok(SimulationConfig {
            log_eps,
            input_gamma,
            seed: self.seed.unwrap_or(0),
            aps,
        })
    }

    /// Checks every option, builds the sensor and config, opens the input and sizes the sensor to it
    /// (see the module docs). Nothing is written. The simulation's memory is checked against the
    /// machine's budget ([`Limits::default`]); [`SimulateOptions::prepare_with`] takes the run's.
    pub fn prepare(&self) -> Result<PreparedSimulation> {
        self.prepare_with(&Limits::default())
    }

    /// [`SimulateOptions::prepare`] with the run's memory budget `limits` (`--memory-limit`).
    pub fn prepare_with(&self, limits: &Limits) -> Result<PreparedSimulation> {
        let input = self.input.clone().ok_or_else(|| {
            Error::param(
                "INPUT",
                "missing (give stimulus:NAME, an image folder, a .gif or a video)",
            )
        })?;
        let output = self
            .output
            .clone()
            .ok_or_else(|| Error::param("-o/--output", "missing (the event file to write, e.g. -o events.txt)"))?;
        // The config file's format name is parsed here, once; SinkOptions carries the Format.
        let format = formats::sink_format(&output, self.format.as_deref().map(Format::parse).transpose()?)?;
        // And the compression, against that format.
        let compression = self
            .compression
            .as_deref()
            .map(|c| Compression::parse(c, format))
            .transpose()?;
        let message_split = self
            .message_window
            .as_deref()
            .map(formats::ros::sink::MessageSplit::parse)
            .transpose()?;
        if self.threads == Some(0) {
            return Err(Error::param("--threads", "0 (must be at least 1)"));
        }
        let mut notes = Vec::new();
        let threads = self.threads.map(|n| {
            let cap = max_threads();
            if n > cap {
                notes.push(format!(
                    "--threads {n} capped at {cap} ({THREADS_PER_CORE} per core of the {} this machine has): more \
                     threads than that only add overhead",
                    cap / THREADS_PER_CORE
                ));
            }
            n.min(cap)
        });
        if let Some(fps) = self.fps {
            if !(fps > 0.0 && fps.is_finite()) {
                return Err(Error::param("--fps", format!("{fps} (must be > 0)")));
            }
            if fps > MAX_FPS {
                return Err(Error::param(
                    "--fps",
                    format!("{fps}: frames closer than 1 µs, the time resolution of events (at most {MAX_FPS:e})"),
                ));
            }
        }
        if let Some(d) = self.duration {
            if !(d > 0.0 && d.is_finite()) {
                return Err(Error::param("--duration", format!("{d} (must be > 0)")));
            }
        }
        let realism = self.realism()?;
        let mut sensor = self.resolve_sensor()?;
        let config = self.resolve_config()?;
        let size = self.size.as_deref().map(|s| parse_size(s, "--size")).transpose()?;
        let sensor_size = (sensor.width, sensor.height);
        let resize = match self.resize.as_deref() {
            None => None,
            Some(s) if s.trim().eq_ignore_ascii_case("sensor") => Some(sensor_size),
            Some(s) => Some(parse_size(s, "--resize")?),
        };
        let stimulus = input.starts_with(STIMULUS_PREFIX);
        let mut opts = InputOptions {
            fps: self.fps,
            illuminant: self.illuminant.as_deref().map(Illuminant::parse).transpose()?,
            ..InputOptions::default()
        };
        if let Some(d) = self.duration {
            opts.duration_s = d;
        }
        if stimulus {
            let fps = self.fps.unwrap_or(opts.stimulus_fps);
            let d = opts.duration_s;
            // Frames at k / fps for k up to duration · fps (the stimulus tolerates the same rounding).
            if d * fps * (1.0 + 1e-12) + 1e-9 < 1.0 {
                let flag = if self.duration.is_some() { "--duration" } else { "--fps" };
                return Err(Error::param(
                    flag,
                    format!(
                        "{d} s at {fps} fps gives a single frame, and events need at least two: make --duration at \
                         least one frame period ({:e} s) or --fps at least 1 / duration ({:e})",
                        1.0 / fps,
                        1.0 / d
                    ),
                ));
            }
        }
        let source: Box<dyn FrameSource> = if stimulus {
            // The paper's stimuli are 32x32; --size (or --resize) picks another size.
            let target = resize.or(size).unwrap_or(DEFAULT_STIMULUS_SIZE);
            opts.size = target;
            open_input(&input, &opts)?
        } else {
            if size.is_some() {
                return Err(Error::param(
                    "--size",
                    "sets the size of a stimulus; to resample a file input use --resize WxH (or --resize sensor)",
                ));
            }
            opts.resize = resize;
            opts.fit = self
                .resize_fit
                .as_deref()
                .map(Fit::parse)
                .transpose()?
                .unwrap_or_default();
            let src = open_input(&input, &opts)?;
            if let Some(note) = stretch_note(src.source_size(), src.size(), opts.fit) {
                notes.push(note);
            }
            match self.duration {
                Some(d) => Box::new(Limited::new(src, d)),
                None => src,
            }
        };
        let (w, h) = source.size();
        if (w, h) != sensor_size {
            let why = if stimulus {
                "the stimulus size"
            } else if resize.is_some() {
                "the --resize size"
            } else {
                "the input's size (pass --resize sensor to resample the input to the sensor instead)"
            };
            notes.push(format!(
                "sensor {} is {}x{}; simulating it at {w}x{h}, {why}",
                sensor.name, sensor_size.0, sensor_size.1
            ));
            sensor = sensor.with_size(w, h);
            sensor.validate()?;
        }
        let size_flag = if stimulus {
            if resize.is_some() {
                "--resize"
            } else {
                "--size"
            }
        } else if resize.is_some() {
            "--resize"
        } else {
            "input"
        };
        limits
            .reserve(
                (w * h) as u64 * SIMULATION_BYTES_PER_PIXEL,
                format!("a {w}x{h} simulation"),
            )
            .map_err(|e| Error::param(size_flag, format!("{e}; simulate a smaller size")))?;
        let outputs = self.outputs_for(&input)?;
        if format != Format::Null {
            outputs.check_file(&output)?;
        }
        if let Some(d) = &self.save_frames {
            OutputDir::check(d, &outputs, &Layout::TRUTH)?;
        }
        if let Some(d) = &self.aps_dir {
            OutputDir::check(d, &outputs, &Layout::APS)?;
        }
        if let Some(f) = &self.summary_json {
            outputs.check_file(f)?;
        }
        let warnings: Vec<String> = formats::unrecorded(format, &stream_info_of(&sensor))
            .into_iter()
            .map(|w| format!("{}: {w}", output.display()))
            .collect();
        Ok(PreparedSimulation {
            input_description: source.describe(),
            source,
            sensor,
            config,
            realism,
            input,
            output,
            format,
            compression,
            message_split,
            save_frames: self.save_frames.clone(),
            noise_labels: self.noise_labels.clone(),
            aps_dir: self.aps_dir.clone(),
            summary_json: self.summary_json.clone(),
            threads,
            outputs,
            notes,
            warnings,
        })
    }

    /// The outputs of the run: `--overwrite`, with the input protected (a file or folder input is never
    /// written over).
    fn outputs_for(&self, input: &str) -> Result<Outputs> {
        let mut outputs = Outputs::new(self.overwrite.unwrap_or(false));
        if !input.starts_with(STIMULUS_PREFIX) {
            outputs = outputs.protect(Path::new(input));
        }
        if let Some(s) = self.sensor.as_deref().filter(|s| !presets::PRESET_NAMES.contains(s)) {
            outputs = outputs.protect(Path::new(s));
        }
        if let Some(q) = &self.qe {
            outputs = outputs.protect(q);
        }
        Ok(outputs)
    }
}

/// Memory a simulation needs per sensor pixel, bytes, for the estimate made before a run starts. Measured
/// peak resident memory at 2000 × 2000 (`/usr/bin/time -f %M chromadvs simulate stimulus:checker --size
/// 2000x2000 --duration 0.004 --format null`): 47 B per pixel ideal, 62 with `--realism typical`, 64 with
/// `--save-frames`; 100 leaves room for the events of busy frames.
pub const SIMULATION_BYTES_PER_PIXEL: u64 = 100;

/// Highest `--fps`: frames must be at least 1 µs apart, the time resolution of events.
pub const MAX_FPS: f64 = 1e6;

/// Worker threads allowed per core: `--threads` above this many times the cores is capped (1000 threads
/// on 2 cores took 35.6 s for what 2 do in 0.2 s).
pub const THREADS_PER_CORE: usize = 4;

/// The most worker threads a run starts: [`THREADS_PER_CORE`] per core.
pub fn max_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get()) * THREADS_PER_CORE
}

/// The stream description of `sensor` alone (size, CFA, thresholds), for the warnings about what an output
/// format cannot record.
fn stream_info_of(sensor: &Sensor) -> StreamInfo {
    let mut info = StreamInfo::new(sensor.width, sensor.height, sensor.cfa.clone());
    info.sensor_name = sensor.name.clone();
    info.theta_on = sensor.pixel.theta_on;
    info.theta_off = sensor.pixel.theta_off;
    info
}

/// The note for a `--resize` that changes the aspect ratio by more than 1 % (stretch), None
/// otherwise.
pub fn stretch_note(from: (usize, usize), to: (usize, usize), fit: Fit) -> Option<String> {
    let aspect = |(w, h): (usize, usize)| w as f64 / h as f64;
    let (a, b) = (aspect(from), aspect(to));
    (fit == Fit::Stretch && (a / b - 1.0).abs() > 0.01).then(|| {
        format!(
            "--resize stretches the input from {}x{} (aspect {a:.3}) to {}x{} (aspect {b:.3}); \
             --resize-fit crop or pad keeps its aspect ratio",
            from.0, from.1, to.0, to.1
        )
    })
}

/// A checked, ready-to-run simulation: the opened input, the final sensor and every setting.
pub struct PreparedSimulation {
    /// The opened input.
    pub source: Box<dyn FrameSource>,
    /// The sensor, sized to the input.
    pub sensor: Sensor,
    /// Simulation settings.
    pub config: SimulationConfig,
    /// Realism level asked for.
    pub realism: Realism,
    /// The input spec as given.
    pub input: String,
    /// The source's description.
    pub input_description: String,
    /// The event file.
    pub output: PathBuf,
    /// The output format.
    pub format: formats::Format,
    /// Output compression, where the format has a choice (parsed against `format`).
    pub compression: Option<Compression>,
    /// How a ROS output cuts events into messages (`--message-window`).
    pub message_split: Option<formats::ros::sink::MessageSplit>,
    /// `--save-frames` folder.
    pub save_frames: Option<PathBuf>,
    /// `--noise-labels` file.
    pub noise_labels: Option<PathBuf>,
    /// `--aps-dir` folder.
    pub aps_dir: Option<PathBuf>,
    /// `--summary-json` file, written with the other outputs.
    pub summary_json: Option<PathBuf>,
    /// Worker threads (`None`: all cores), at most [`max_threads`].
    pub threads: Option<usize>,
    /// How outputs are written (`--overwrite`, the protected inputs); [`PreparedSimulation::run`] commits
    /// them together.
    pub outputs: Outputs,
    /// Remarks for the summary (e.g. the sensor was resized to the input).
    pub notes: Vec<String>,
    /// What the output format cannot record (printed even with `--quiet`).
    pub warnings: Vec<String>,
}

/// `v` as text: the shortest form that reads back as the same f64.
fn num(v: f64) -> String {
    format!("{v}")
}

/// The pixel parameters as (name, value) pairs, in the order of [`PixelParams`].
pub fn pixel_param_list(p: &PixelParams) -> Vec<(&'static str, f64)> {
    vec![
        ("theta_on", p.theta_on),
        ("theta_off", p.theta_off),
        ("sigma_theta_on", p.sigma_theta_on),
        ("sigma_theta_off", p.sigma_theta_off),
        ("refractory_us", p.refractory_us),
        ("cutoff_hz", p.cutoff_hz),
        ("leak_hz", p.leak_hz),
        ("leak_spread_decades", p.leak_spread_decades),
        ("shot_hz", p.shot_hz),
        ("hot_pixel_fraction", p.hot_pixel_fraction),
        ("hot_pixel_hz", p.hot_pixel_hz),
    ]
}

/// The overridden fields of `o` as (name, value) pairs.
pub fn override_list(o: &PixelOverrides) -> Vec<(&'static str, f64)> {
    [
        ("theta_on", o.theta_on),
        ("theta_off", o.theta_off),
        ("sigma_theta_on", o.sigma_theta_on),
        ("sigma_theta_off", o.sigma_theta_off),
        ("refractory_us", o.refractory_us),
        ("cutoff_hz", o.cutoff_hz),
        ("leak_hz", o.leak_hz),
        ("leak_spread_decades", o.leak_spread_decades),
        ("shot_hz", o.shot_hz),
        ("hot_pixel_fraction", o.hot_pixel_fraction),
        ("hot_pixel_hz", o.hot_pixel_hz),
    ]
    .into_iter()
    .filter_map(|(k, v)| v.map(|v| (k, v)))
    .collect()
}

/// What a sink records for a run of `sensor` with `config` on `input` (a description): sensor, CFA,
/// thresholds and every parameter. It holds no thread count, path of a sensor file or time of day, so
/// equal runs give equal headers. [`PreparedSimulation::stream_info`] and the Python bindings use it.
pub fn run_stream_info(s: &Sensor, config: &SimulationConfig, realism: Realism, input: &str) -> StreamInfo {
    let mut info = StreamInfo::new(s.width, s.height, s.cfa.clone());
    info.sensor_name = s.name.clone();
    info.theta_on = s.pixel.theta_on;
    info.theta_off = s.pixel.theta_off;
    let mut p: Vec<(String, String)> = vec![
        ("input".into(), input.to_string()),
        ("sensor_description".into(), s.description.clone()),
        ("fill_factor".into(), num(s.fill_factor)),
        ("qe_source".into(), s.qe_source.clone()),
        (
            "primaries_nm".into(),
            s.primaries_nm.iter().map(|v| num(*v)).collect::<Vec<_>>().join(","),
        ),
        (
            "input_gamma".into(),
            match config.input_gamma {
                InputGamma::Srgb => "srgb".into(),
                InputGamma::Linear => "linear".into(),
            },
        ),
        ("log_eps".into(), num(config.log_eps)),
        ("seed".into(), config.seed.to_string()),
        ("realism".into(), realism.name().into()),
    ];
    for (k, v) in pixel_param_list(&s.pixel) {
        if k != "theta_on" && k != "theta_off" {
            p.push((k.into(), num(v)));
        }
    }
    for ch in Channel::ALL {
        for (k, v) in override_list(s.channel.get(ch)) {
            p.push((format!("channel.{ch}.{k}"), num(v)));
        }
    }
    match &config.aps {
        Some(a) => {
            p.push(("aps_fps".into(), num(a.fps)));
            p.push(("aps_exposure_us".into(), num(a.exposure_us)));
            p.push(("aps_read_noise_dn".into(), num(a.read_noise_dn)));
            p.push(("aps_bits".into(), a.bits.to_string()));
        }
        None => p.push(("aps".into(), "off".into())),
    }
    p.push(("time_rounding".into(), "nearest microsecond".into()));
    info.params = p;
    info
}

impl PreparedSimulation {
    /// What the sink records: sensor, CFA, thresholds and every parameter of the run. It holds no
    /// thread count, path of a sensor file or time of day, so equal runs give equal headers.
    pub fn stream_info(&self) -> StreamInfo {
        run_stream_info(&self.sensor, &self.config, self.realism, &self.input_description)
    }

    /// Runs the simulation on `threads` worker threads (all cores when `None`), writing the event file,
    /// the ground truth, APS frames and the summary JSON if asked, all committed together at the end (a
    /// failed or interrupted run leaves none of them). `progress` is called after each frame.
    pub fn run(self, progress: &mut (dyn FnMut(Progress) + Send)) -> Result<SimulationReport> {
        let outputs = self.outputs.clone();
        outputs.commit_together(|outputs| self.run_staged(outputs, progress))
    }

    fn run_staged(
        mut self,
        outputs: &Outputs,
        progress: &mut (dyn FnMut(Progress) + Send),
    ) -> Result<SimulationReport> {
        let info = self.stream_info();
        let sim = Simulator::new(self.sensor.clone(), self.config.clone())?;
        let pool = match self.threads {
            Some(n) => Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build()
                    .map_err(|e| Error::External(format!("cannot start {n} threads: {e}")))?,
            ),
            None => None,
        };
        let source = &mut self.source;
        let sink_opts = SinkOptions {
            format: Some(self.format),
            compression: self.compression,
            outputs: outputs.clone(),
            message_split: self.message_split,
        };
        let (output, save_frames, aps_dir) = (&self.output, &self.save_frames, &self.aps_dir);
        let noise_labels = &self.noise_labels;
        let work = move || -> Result<RunSummary> {
            let mut sim = sim;
            let truth = save_frames
                .as_deref()
                .map(|d| TruthWriter::create(d, &sink_opts.outputs))
                .transpose()?;
            let mut sink = formats::create_sink(output, &sink_opts, &info)?;
            if let Some(dir) = aps_dir {
                sink = Box::new(ApsDirSink::new(sink, dir, &sink_opts.outputs)?);
            }
            let labels = noise_labels
                .as_deref()
                .map(|p| LabelWriter::create(p, &sink_opts.outputs))
                .transpose()?;
            run::run(source.as_mut(), &mut sim, sink, truth, labels, progress)
        };
        let summary = match &pool {
            Some(pool) => pool.install(work)?,
            None => work()?,
        };
        let report = SimulationReport::new(&self, summary);
        if let Some(path) = &self.summary_json {
            let json =
                serde_json::to_string_pretty(&report).map_err(|e| Error::External(format!("summary as JSON: {e}")))?;
            crate::io::atomic::write_atomic(path, format!("{json}\n").as_bytes(), outputs)?;
        }
        Ok(report)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts(input: &str, out: &Path) -> SimulateOptions {
        SimulateOptions {
            input: Some(input.into()),
            output: Some(out.to_path_buf()),
            ..Default::default()
        }
    }

    #[test]
    fn stretching_resizes_are_noted() {
        let n = stretch_note((176, 144), (188, 192), Fit::Stretch).unwrap();
        assert!(
            n.contains("176x144") && n.contains("188x192") && n.contains("--resize-fit"),
            "{n}"
        );
        assert!(stretch_note((176, 144), (188, 192), Fit::Crop).is_none());
        assert!(stretch_note((320, 240), (160, 120), Fit::Stretch).is_none());
    }

    #[test]
    fn sizes_and_primaries_parse() {
        assert_eq!(parse_size("64x48", "--size").unwrap(), (64, 48));
        assert_eq!(parse_size(" 3X2 ", "--size").unwrap(), (3, 2));
        assert!(parse_size("64", "--size").is_err());
        assert!(parse_size("0x5", "--size").is_err());
        assert_eq!(parse_primaries("650, 510,470").unwrap(), [650.0, 510.0, 470.0]);
        assert!(parse_primaries("650,510").is_err());
    }

    #[test]
    fn layers_apply_in_order() {
        let o = SimulateOptions {
            realism: Some("typical".into()),
            sigma_theta: Some(0.05),
            sigma_theta_off: Some(0.07),
            theta_on: Some(0.3),
            ..Default::default()
        };
        let s = o.resolve_sensor().unwrap();
        assert_eq!(s.name, "sdavis192");
        assert_eq!(s.pixel.theta_on, 0.3);
        assert_eq!(s.pixel.theta_off, 0.2, "preset value kept");
        assert_eq!((s.pixel.sigma_theta_on, s.pixel.sigma_theta_off), (0.05, 0.07));
        assert_eq!(s.pixel.refractory_us, 100.0, "typical realism");
    }

    #[test]
    fn negative_threshold_names_the_flag() {
        let o = SimulateOptions {
            theta_off: Some(-0.1),
            ..Default::default()
        };
        let e = o.resolve_sensor().unwrap_err();
        assert!(matches!(e, Error::Parameter { .. }));
        assert!(e.to_string().contains("--theta-off"), "{e}");
    }

    #[test]
    fn overlay_prefers_the_overlay() {
        let file = SimulateOptions {
            seed: Some(1),
            theta_on: Some(0.3),
            ..Default::default()
        };
        let flags = SimulateOptions {
            seed: Some(2),
            ..Default::default()
        };
        let m = file.overlay(flags);
        assert_eq!((m.seed, m.theta_on), (Some(2), Some(0.3)));
    }

    #[test]
    fn config_toml_anchors_paths_and_rejects_unknown_keys() {
        let o = SimulateOptions::from_toml(
            "input = \"frames\"\noutput = \"ev.txt\"\nsensor = \"mono\"\nprimaries_nm = [600, 500, 450]\n",
            Path::new("/data/run.toml"),
        )
        .unwrap();
        assert_eq!(o.input.as_deref(), Some("/data/frames"));
        assert_eq!(o.output.as_deref(), Some(Path::new("/data/ev.txt")));
        assert_eq!(o.sensor.as_deref(), Some("mono"));
        assert_eq!(o.primaries_nm.unwrap().resolve().unwrap(), [600.0, 500.0, 450.0]);
        let e = SimulateOptions::from_toml("seed = 1\ntheta-on = 0.3\n", Path::new("c.toml")).unwrap_err();
        let m = e.to_string();
        assert!(m.starts_with("c.toml: line 2") && m.contains("underscores"), "{m}");
    }

    #[test]
    fn stimulus_is_32x32_unless_sized() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("e.txt");
        let p = opts("stimulus:checker", &out).prepare().unwrap();
        assert_eq!((p.sensor.width, p.sensor.height), (32, 32));
        assert_eq!(p.notes.len(), 1);
        let mut o = opts("stimulus:checker", &out);
        o.resize = Some("sensor".into());
        let p = o.prepare().unwrap();
        assert_eq!((p.sensor.width, p.sensor.height), (188, 192));
        assert!(p.notes.is_empty());
        let mut o = opts("stimulus:checker", &out);
        o.size = Some("16x8".into());
        let p = o.prepare().unwrap();
        assert_eq!((p.sensor.width, p.sensor.height), (16, 8));
        assert_eq!(p.notes.len(), 1);
    }

    #[test]
    fn small_run_writes_header_with_every_parameter() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("e.txt");
        let mut o = opts("stimulus:blobs", &out);
        o.size = Some("8x8".into());
        o.duration = Some(0.02);
        o.threads = Some(1);
        let p = o.prepare().unwrap();
        let info = p.stream_info();
        for key in [
            "qe_source",
            "log_eps",
            "seed",
            "realism",
            "refractory_us",
            "hot_pixel_hz",
            "input",
        ] {
            assert!(info.params.iter().any(|(k, _)| k == key), "{key}");
        }
        let r = p.run(&mut |_| {}).unwrap();
        assert_eq!(r.channels.len(), 4);
        assert_eq!(r.run.frames, 21);
        let text = std::fs::read_to_string(&out).unwrap();
        assert!(text.contains("# cfa: RG/BW\n") && text.contains("# seed: 0\n"));
        assert!(r.to_text().contains("events W:"));
    }

    #[test]
    fn bad_format_fails_before_work() {
        let dir = tempfile::tempdir().unwrap();
        let e = opts("stimulus:checker", &dir.path().join("e.xyz"))
            .prepare()
            .err()
            .unwrap();
        assert!(matches!(e, Error::Parameter { .. }), "{e}");
    }
}
