//! End-to-end tests of the reconstruction against simulated ground truth: the quantisation bound of
//! the naive method (paper Sec. IV.A), and the noisy-data comparison of the methods.

use super::pipeline::reconstruct_stream;
use super::*;
use crate::config::SimulateOptions;
use crate::event::EventBatch;
use crate::formats::{EventSource, StreamInfo};
use crate::io::npy::{read_npy_f32, write_npy_f32};
use crate::simulate::Simulator;
use std::path::Path;

/// A simulation held in memory: its events, the stream metadata and the true log frames.
pub(crate) struct Sim {
    pub info: StreamInfo,
    pub events: EventBatch,
    pub aps: Vec<crate::simulate::ApsFrame>,
    /// (time s, log mosaic L, sRGB input frame as 0..1 floats)
    pub truth: Vec<(f64, Vec<f32>, Vec<f32>)>,
    pub width: usize,
    pub height: usize,
    pub theta: (f64, f64),
}

pub(crate) fn simulate(stimulus: &str, sensor: &str, size: &str, duration: f64, realism: &str) -> Sim {
    simulate_with(stimulus, sensor, size, duration, realism, None)
}

pub(crate) fn simulate_with(
    stimulus: &str,
    sensor: &str,
    size: &str,
    duration: f64,
    realism: &str,
    aps_fps: Option<f64>,
) -> Sim {
    let opts = SimulateOptions {
        aps_fps,
        input: Some(format!("stimulus:{stimulus}")),
        output: Some("unused.txt".into()),
        sensor: Some(sensor.into()),
        size: Some(size.into()),
        duration: Some(duration),
        realism: Some(realism.into()),
        ..Default::default()
    };
    let mut p = opts.prepare().unwrap();
    let info = p.stream_info();
    let theta = (p.sensor.pixel.theta_on, p.sensor.pixel.theta_off);
    let (width, height) = (p.sensor.width, p.sensor.height);
    let mut sim = Simulator::new(p.sensor.clone(), p.config.clone()).unwrap();
    let mut events = EventBatch::default();
    let mut aps = Vec::new();
    let mut truth = Vec::new();
    while let Some(f) = p.source.next_frame().unwrap() {
        sim.process_frame(&f, &mut events, &mut aps).unwrap();
        let l = sim.true_brightness(&f);
        let rgb: Vec<f32> = (0..f.pixels.len()).map(|i| f.pixels.value(i)).collect();
        truth.push((f.t_s, l, rgb));
    }
    sim.finish(&mut events);
    Sim {
        info,
        events,
        aps,
        truth,
        width,
        height,
        theta,
    }
}

pub(crate) fn run(sim: &Sim, out: &Path, opts: &ReconstructOptions) -> ReconstructReport {
    let mut open = || -> crate::Result<Box<dyn EventSource>> {
        Ok(Box::new(MemorySource::new(
            sim.info.clone(),
            sim.events.clone(),
            sim.aps.clone(),
        )))
    };
    reconstruct_stream(&mut open, out, opts, &mut |_| {}).unwrap()
}

/// The reconstructed frames of a folder: (time, log mosaic, sRGB 0..1).
pub(crate) fn read_recon(dir: &Path) -> Vec<(f64, Vec<f32>, Vec<f32>)> {
    let times: Vec<f64> = std::fs::read_to_string(dir.join("timestamps.txt"))
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    times
        .iter()
        .enumerate()
        .map(|(k, &t)| {
            let (_, l) = read_npy_f32(&dir.join(format!("log/{k:06}.npy"))).unwrap();
            let img = image::open(dir.join(format!("frames/{k:06}.png"))).unwrap().to_rgb8();
            let rgb = img.as_raw().iter().map(|&v| v as f32 / 255.0).collect();
            (t, l, rgb)
        })
        .collect()
}

/// The truth frame at time `t` (within 1 µs), if any.
fn truth_at(sim: &Sim, t: f64) -> Option<&(f64, Vec<f32>, Vec<f32>)> {
    sim.truth.iter().find(|f| (f.0 - t).abs() < 1e-6)
}

/// Paper Sec. IV.A: with a known initial frame and the ideal model the naive reconstruction "is
/// limited only by the quantization from the threshold": the memorised brightness the events encode
/// stays within (−θ_OFF, θ_ON) of the true brightness, so every reconstructed mosaic pixel in every
/// frame is within one threshold of the truth.
#[test]
fn naive_from_the_true_initial_frame_is_within_one_threshold() {
    let dir = tempfile::tempdir().unwrap();
    for (stimulus, sensor) in [
        ("rainbow", "sdavis192"),
        ("blobs", "davis346-color"),
        ("checker", "sdavis192"),
        ("checker", "davis346-color"),
    ] {
        let sim = simulate(stimulus, sensor, "40x32", 0.4, "ideal");
        assert!(sim.events.len() > 1000, "{stimulus}: {} events", sim.events.len());
        let init = dir.path().join(format!("{stimulus}-{sensor}-init.npy"));
        write_npy_f32(&init, &[sim.height, sim.width], &sim.truth[0].1).unwrap();
        let out = dir.path().join(format!("{stimulus}-{sensor}"));
        let r = run(
            &sim,
            &out,
            &ReconstructOptions {
                init: InitSpec::File(init),
                ..Default::default()
            },
        );
        let frames = read_recon(&out);
        assert_eq!(frames.len() as u64, r.frames);
        assert!(frames.len() > 150, "{} frames", frames.len());
        let (on, off) = sim.theta;
        // Slack: float rounding of the sums and the µs rounding of event times.
        let tol = 1e-3;
        let mut compared = 0;
        let mut worst = 0.0f32;
        for (t, log, _) in &frames {
            let Some(truth) = truth_at(&sim, *t) else {
                // The last frame may lie past the last truth frame.
                assert!(*t > sim.truth.last().unwrap().0, "no truth frame at {t}");
                continue;
            };
            compared += 1;
            for (k, (&a, &b)) in log.iter().zip(&truth.1).enumerate() {
                let e = b - a; // truth − reconstruction
                worst = worst.max(e.abs());
                assert!(
                    e < on as f32 + tol && e > -(off as f32) - tol,
                    "{stimulus}/{sensor}: frame at {t} s, pixel ({}, {}): truth {b}, reconstruction {a}",
                    k % sim.width,
                    k / sim.width
                );
            }
        }
        assert!(
            compared + 1 >= frames.len(),
            "{compared} of {} frames matched a truth frame",
            frames.len()
        );
        // The bound is tight: quantisation really uses most of it.
        assert!(
            worst > 0.5 * on.min(off) as f32,
            "{stimulus}: worst error {worst} suspiciously small"
        );
    }
}

/// Peak signal-to-noise ratio of `a` against `b` for signals in 0..1, dB.
pub(crate) fn psnr(a: &[f32], b: &[f32]) -> f64 {
    let mse: f64 = a.iter().zip(b).map(|(x, y)| ((x - y) as f64).powi(2)).sum::<f64>() / a.len() as f64;
    10.0 * (1.0 / mse.max(1e-12)).log10()
}

/// Mean PSNR over the frames that have a truth frame: of the sRGB frames, and of the linear mosaic
/// (e^L − ε against the true e^L − ε, clipped to 0..1), so the reconstruction is judged both with and
/// without the colour stage.
pub(crate) fn scores(sim: &Sim, dir: &Path, eps: f32) -> (f64, f64) {
    let frames = read_recon(dir);
    let (mut s_rgb, mut s_lin, mut n) = (0.0, 0.0, 0);
    let lin = |l: &[f32]| -> Vec<f32> { l.iter().map(|v| (v.exp() - eps).clamp(0.0, 1.0)).collect() };
    for (t, log, rgb) in frames.iter().skip(1) {
        if let Some(truth) = truth_at(sim, *t) {
            s_rgb += psnr(rgb, &truth.2);
            s_lin += psnr(&lin(log), &lin(&truth.1));
            n += 1;
        }
    }
    (s_rgb / n as f64, s_lin / n as f64)
}

/// Issue 4: the computational and complementary methods must beat naive on noisy (`--realism
/// typical`) data. Measured on the moving ColorChecker and the blobs, from the true initial frame,
/// every method with the same balanced thresholds, and with the model-exact colour inversion so the
/// PSNR of the sRGB frames measures the reconstruction, not the white balance.
#[test]
fn poisson_and_complementary_beat_naive_on_noisy_data() {
    let dir = tempfile::tempdir().unwrap();
    for (stimulus, sensor) in [("checker", "davis346-color"), ("blobs", "sdavis192")] {
        let sim = simulate(stimulus, sensor, "128x96", 1.0, "typical");
        let init = dir.path().join(format!("{stimulus}-init.npy"));
        write_npy_f32(&init, &[sim.height, sim.width], &sim.truth[0].1).unwrap();
        let model = ReconSensor::resolve(&sim.info, &SensorFallback::default()).unwrap();
        let base = ReconstructOptions {
            init: InitSpec::File(init),
            bin_ms: 10.0,
            auto_thresholds: true,
            white_balance: WhiteBalance::None,
            ccm: None,
            ..Default::default()
        };
        let mut results = Vec::new();
        for method in [Method::Naive, Method::Poisson, Method::Complementary] {
            let out = dir.path().join(format!("{stimulus}-{}", method.name()));
            run(&sim, &out, &ReconstructOptions { method, ..base.clone() });
            let (rgb, lin) = scores(&sim, &out, model.log_eps as f32);
            eprintln!(
                "{stimulus}/{sensor} {}: PSNR sRGB {rgb:.2} dB, linear mosaic {lin:.2} dB",
                method.name()
            );
            results.push((method, rgb, lin));
        }
        let naive = results[0];
        for r in &results[1..] {
            assert!(
                r.1 > naive.1 && r.2 > naive.2,
                "{stimulus}: {} ({:.2} / {:.2} dB) does not beat naive ({:.2} / {:.2} dB)",
                r.0.name(),
                r.1,
                r.2,
                naive.1,
                naive.2
            );
        }
    }
}

/// `--init aps`: the first APS frame starts the reconstruction at the middle of its exposure, and
/// the complementary filter anchored to every APS frame (Scheerlinck's filter proper) beats naive
/// integration from the same first frame on noisy data.
#[test]
fn aps_frames_start_and_anchor_the_reconstruction() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate_with("checker", "davis346-color", "64x48", 1.0, "typical", Some(25.0));
    assert!(sim.aps.len() >= 20, "{} APS frames", sim.aps.len());
    let model = ReconSensor::resolve(&sim.info, &SensorFallback::default()).unwrap();
    let mut psnrs = Vec::new();
    for method in [Method::Naive, Method::Complementary] {
        let out = dir.path().join(method.name());
        let r = run(
            &sim,
            &out,
            &ReconstructOptions {
                method,
                init: InitSpec::Aps,
                bin_ms: 10.0,
                white_balance: WhiteBalance::None,
                ccm: None,
                ..Default::default()
            },
        );
        let f0 = &sim.aps[0];
        assert_eq!(r.t_first_s, ((f0.t_start_us + f0.t_end_us) / 2) as f64 * 1e-6);
        let frames = read_recon(&out);
        // Frame 0 is the APS frame itself: L = ln(DN / full scale + ε).
        let full = ((1u32 << f0.bits) - 1) as f32;
        for (a, &dn) in frames[0].1.iter().zip(&f0.values) {
            assert!((a - (dn as f32 / full + 1e-3).ln()).abs() < 1e-5);
        }
        psnrs.push(scores(&sim, &out, model.log_eps as f32));
    }
    eprintln!(
        "APS start: naive {:?}, complementary with APS anchors {:?}",
        psnrs[0], psnrs[1]
    );
    assert!(
        psnrs[1].0 > psnrs[0].0 + 1.0 && psnrs[1].1 > psnrs[0].1 + 1.0,
        "{psnrs:?}"
    );
}

/// Every file a reconstruction wrote, by relative path, with its bytes.
fn folder_bytes(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = Vec::new();
    for sub in ["frames", "log"] {
        let mut names: Vec<_> = std::fs::read_dir(dir.join(sub))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        for n in names {
            let rel = format!("{sub}/{n}");
            files.push((rel.clone(), std::fs::read(dir.join(&rel)).unwrap()));
        }
    }
    files.push((
        "timestamps.txt".into(),
        std::fs::read(dir.join("timestamps.txt")).unwrap(),
    ));
    files
}

#[test]
fn output_is_identical_on_one_and_two_threads() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate("checker", "davis346-color", "64x48", 0.1, "typical");
    for method in [Method::Naive, Method::Poisson, Method::Complementary] {
        let mut outputs = Vec::new();
        for threads in [1, 2] {
            let out = dir.path().join(format!("{method:?}-{threads}"));
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                run(
                    &sim,
                    &out,
                    &ReconstructOptions {
                        method,
                        ..Default::default()
                    },
                )
            });
            outputs.push(folder_bytes(&out));
        }
        assert!(outputs[0].len() > 40, "{method:?}: {} files", outputs[0].len());
        for (a, b) in outputs[0].iter().zip(&outputs[1]) {
            assert!(a == b, "{method:?}: {} differs between 1 and 2 threads", a.0);
        }
        assert_eq!(outputs[0].len(), outputs[1].len());
    }
}
