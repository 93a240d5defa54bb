//! Tests of the exact threshold arithmetic, in both kernels: the events of every interval against
//! Eq. (1) evaluated in exact integer arithmetic on the simulator's own brightness values, round
//! trips that return to the start, and crossings that land exactly on a frame.

use super::*;
use crate::event::Event;
use crate::frames::Pixels;
use crate::sensor::presets::preset;

/// `x` as an exact integer multiple of 2⁻¹⁰⁰ (every f32 brightness and threshold here is one).
fn exact(x: f64) -> i128 {
    let y = x * 2f64.powi(100);
    assert!(
        y.fract() == 0.0 && y.abs() < 2f64.powi(120),
        "{x} is not a multiple of 2^-100"
    );
    y as i128
}

/// One interval of one pixel under Eq. (1) in exact arithmetic.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Crossings {
    n: u64,
    on: bool,
    /// The last crossing is exactly at the frame closing the interval (no remainder).
    at_frame: bool,
}

/// Eq. (1) in exact arithmetic for one pixel: from its brightness at every frame (`l[0]` sets the
/// reference) and its thresholds, the crossings of each interval, n = floor(|L − ref|/θ), the
/// reference moved by exactly n·θ.
fn exact_model(l: &[f32], theta_on: f32, theta_off: f32) -> Vec<Crossings> {
    let (ton, toff) = (exact(theta_on as f64), exact(theta_off as f64));
    let mut reference = exact(l[0] as f64);
    l[1..]
        .iter()
        .map(|&lk| {
            let d = exact(lk as f64) - reference;
            let (theta, on) = if d > 0 { (ton, true) } else { (toff, false) };
            let n = d.abs() / theta;
            reference += if on { n * ton } else { -n * toff };
            Crossings {
                n: n as u64,
                on,
                at_frame: n > 0 && d.abs() % theta == 0,
            }
        })
        .collect()
}

/// A frame from 8-bit grey values, one per pixel (R = G = B).
fn grey8(t_s: f64, values: &[u8]) -> Frame {
    Frame {
        t_s,
        width: values.len(),
        height: 1,
        pixels: Pixels::Rgb8(values.iter().flat_map(|&v| [v, v, v]).collect()),
    }
}

/// Runs `frames` through a simulator (the general kernel when `general`), and checks each pixel's
/// events against [`exact_model`] with its own thresholds: the same count and polarity in every
/// interval, each inside its interval, and a crossing that lands on a frame at that frame's time.
/// Returns the simulator and the events.
fn check_against_exact(
    sensor: &Sensor,
    cfg: &SimulationConfig,
    frames: &[Frame],
    general: bool,
) -> (Simulator, Vec<Event>) {
    let mut sim = Simulator::with_kernel(sensor.clone(), cfg.clone(), general).unwrap();
    assert_eq!(sim.is_general(), general);
    let brightness: Vec<Vec<f32>> = frames.iter().map(|f| sim.true_brightness(f)).collect();
    let mut out = EventBatch::default();
    let mut aps = Vec::new();
    for f in frames {
        sim.process_frame(f, &mut out, &mut aps).unwrap();
    }
    sim.finish(&mut out);
    let events: Vec<Event> = out.iter().collect();
    let w = sensor.width;
    let mut per_pixel = vec![Vec::new(); w * sensor.height];
    for e in &events {
        per_pixel[e.y as usize * w + e.x as usize].push(*e);
    }
    let frame_us: Vec<i64> = frames.iter().map(|f| (f.t_s * 1e6).round() as i64).collect();
    for (i, got) in per_pixel.iter().enumerate() {
        let (ton, toff) = if sim.theta_on.is_empty() {
            let ch = &sim.channels[sensor.channel_at(i % w, i / w).index()];
            (ch.theta_on, ch.theta_off)
        } else {
            (sim.theta_on[i], sim.theta_off[i])
        };
        let l: Vec<f32> = brightness.iter().map(|b| b[i]).collect();
        let want = exact_model(&l, ton, toff);
        let mut got = got.iter();
        for (k, c) in want.iter().enumerate() {
            let (t0, t1) = (frame_us[k], frame_us[k + 1]);
            let mut last = None;
            for j in 0..c.n {
                let e = got.next().unwrap_or_else(|| {
                    panic!("pixel {i}, interval {k}: {j} events, want {c:?} (θ {ton}/{toff}, L {l:?})")
                });
                assert_eq!(e.p.is_on(), c.on, "pixel {i}, interval {k}: {e:?}, want {c:?}");
                assert!(
                    (t0..=t1).contains(&e.t),
                    "pixel {i}, interval {k}: {e:?} outside [{t0}, {t1}]"
                );
                last = Some(e.t);
            }
            if c.at_frame {
                assert_eq!(
                    last,
                    Some(t1),
                    "pixel {i}, interval {k}: the last crossing lands on the frame"
                );
            }
        }
        assert_eq!(
            got.next(),
            None,
            "pixel {i}: more events than Eq. (1) gives (θ {ton}/{toff}, L {l:?})"
        );
    }
    (sim, events)
}

/// Thresholds to try: the issue's, a sweep with f32-awkward values, small and large.
fn thetas() -> Vec<f32> {
    // 0.013: near the 0.01 floor (THETA_FLOOR), which its OFF threshold at 0.8 × ON (0.0104) still passes.
    let mut t = vec![0.1, 0.2, 0.25, 0.3, 0.15, 0.35, 0.45, 0.013, 0.7, 1.0];
    t.extend((0..24).map(|k| 0.05 + 0.0173 * k as f32));
    t
}

/// Frame times a third of a microsecond off the µs grid, so rounding has something to round.
fn frame_time(k: usize) -> f64 {
    k as f64 * 0.004 + 0.000_000_3
}

#[test]
fn the_issues_step_50_150_50_gives_back_every_event() {
    // Linear input, mono, ε = 10⁻³: 50 → 150 → 50 DN gave 5 ON and 4 OFF at θ = 0.2 and 10 ON and
    // 9 OFF at θ = 0.1 (the last OFF crossing lands exactly on the frame and was lost to rounding).
    for (theta, n) in [(0.2, 5), (0.1, 10), (0.25, 4), (0.3, 3)] {
        for general in [false, true] {
            let mut sensor = preset("mono").unwrap().with_size(1, 1);
            sensor.pixel.theta_on = theta;
            sensor.pixel.theta_off = theta;
            let cfg = SimulationConfig {
                input_gamma: InputGamma::Linear,
                ..SimulationConfig::default()
            };
            let frames: Vec<Frame> = [50, 150, 50]
                .iter()
                .enumerate()
                .map(|(k, &v)| grey8(frame_time(k), &[v]))
                .collect();
            let (sim, ev) = check_against_exact(&sensor, &cfg, &frames, general);
            let on = ev.iter().filter(|e| e.p.is_on()).count();
            assert_eq!((on, ev.len() - on), (n, n), "θ {theta}, general {general}");
            // The last OFF event is at the last frame's time, and the reference is back at the start.
            assert_eq!(ev.last().unwrap().t, (frame_time(2) * 1e6).round() as i64);
            let mut start = Simulator::new(sensor.clone(), cfg.clone()).unwrap();
            assert_eq!(sim.reference()[0], start.true_brightness(&frames[0])[0] as f64);
        }
    }
}

#[test]
fn round_trips_give_back_every_event_in_both_kernels() {
    // Every pair of these 8-bit levels as a step out and back (a → b, held, → a, held), one pixel
    // per pair, over many thresholds (equal, and OFF at 0.8 of ON as on sdavis192), four ε and
    // both kernels.
    let levels = [0u8, 1, 2, 7, 20, 50, 64, 100, 127, 128, 150, 200, 254, 255];
    let pairs: Vec<(u8, u8)> = levels
        .iter()
        .flat_map(|&a| levels.iter().filter(move |&&b| b != a).map(move |&b| (a, b)))
        .collect();
    let path = |k: usize| -> Vec<u8> { pairs.iter().map(|&(a, b)| [a, b, b, a, a][k]).collect() };
    let frames: Vec<Frame> = (0..5).map(|k| grey8(frame_time(k), &path(k))).collect();
    let mut checked = 0;
    for eps in [1e-3, 1e-5, 1e-2, 0.1] {
        let cfg = SimulationConfig {
            log_eps: eps,
            input_gamma: InputGamma::Linear,
            ..SimulationConfig::default()
        };
        for theta in thetas() {
            for off_ratio in [1.0f32, 0.8] {
                let mut sensor = preset("mono").unwrap().with_size(pairs.len(), 1);
                sensor.pixel.theta_on = theta as f64;
                sensor.pixel.theta_off = (theta * off_ratio) as f64;
                for general in [false, true] {
                    let (sim, ev) = check_against_exact(&sensor, &cfg, &frames, general);
                    if off_ratio == 1.0 {
                        // Back where it started: as many OFF as ON events, the reference exactly
                        // at the start.
                        let mut start = Simulator::new(sensor.clone(), cfg.clone()).unwrap();
                        let l0 = start.true_brightness(&frames[0]);
                        for (i, &l) in l0.iter().enumerate() {
                            let on = ev.iter().filter(|e| e.x as usize == i && e.p.is_on()).count();
                            let off = ev.iter().filter(|e| e.x as usize == i && !e.p.is_on()).count();
                            assert_eq!(on, off, "pair {:?}, θ {theta}, ε {eps}, general {general}", pairs[i]);
                            assert_eq!(sim.reference()[i], l as f64, "pair {:?}, θ {theta}", pairs[i]);
                        }
                    }
                    checked += ev.len();
                }
            }
        }
    }
    assert!(checked > 1_000_000, "{checked} events checked");
}

#[test]
fn random_walks_back_to_the_start_balance_exactly_in_both_kernels() {
    // HDR float input from 10⁻⁵ to 50, random steps of up to ±2 log units, sometimes repeating a
    // frame, and the last frame equal to the first: every interval matches Eq. (1) exactly, and
    // with θ_ON = θ_OFF every pixel gives as many OFF as ON events (its remainder is below one
    // threshold after every interval, so back at the start it must be zero).
    let (w, h) = (61, 7);
    let mut k = 0u64;
    let mut rand = move || {
        k += 1;
        rng::unit(rng::draw(0xC0FFEE, k, 0))
    };
    let start: Vec<f32> = (0..w * h * 3).map(|_| 10f64.powf(-5.0 + 6.7 * rand()) as f32).collect();
    let mut v = start.clone();
    let mut frames = Vec::new();
    for k in 0..30 {
        if k == 29 {
            v = start.clone();
        } else if k > 0 && rand() > 0.15 {
            for x in v.iter_mut() {
                *x = (*x as f64 * (4.0 * (rand() - 0.5)).exp()).clamp(1e-5, 50.0) as f32;
            }
        }
        frames.push(Frame {
            t_s: frame_time(k),
            width: w,
            height: h,
            pixels: Pixels::RgbF32(v.clone()),
        });
    }
    for eps in [1e-7, 1e-3] {
        let cfg = SimulationConfig {
            log_eps: eps,
            input_gamma: InputGamma::Linear,
            ..SimulationConfig::default()
        };
        for (theta_on, theta_off) in [(0.2, 0.2), (0.13, 0.13), (0.25, 0.2), (0.5, 0.5)] {
            for name in ["sdavis192", "mono"] {
                let mut sensor = preset(name).unwrap().with_size(w, h);
                sensor.pixel.theta_on = theta_on;
                sensor.pixel.theta_off = theta_off;
                for general in [false, true] {
                    let (_, ev) = check_against_exact(&sensor, &cfg, &frames, general);
                    assert!(ev.len() > 10_000, "{} events", ev.len());
                    if theta_on == theta_off {
                        let mut net = vec![0i64; w * h];
                        for e in &ev {
                            net[e.y as usize * w + e.x as usize] += if e.p.is_on() { 1 } else { -1 };
                        }
                        assert!(
                            net.iter().all(|&n| n == 0),
                            "{name}, θ {theta_on}, ε {eps}, general {general}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn threshold_mismatch_keeps_each_pixels_arithmetic_exact() {
    // The general kernel with per-pixel thresholds (σ = 0.03) and no other non-ideality: every
    // pixel's events follow Eq. (1) exactly with its own θ_ON and θ_OFF.
    let levels = [3u8, 40, 90, 160, 250];
    let values = |k: usize| -> Vec<u8> { (0..40).map(|x| levels[(x * (k + 1) + k * k) % levels.len()]).collect() };
    let frames: Vec<Frame> = (0..12).map(|k| grey8(frame_time(k), &values(k % 6))).collect();
    let mut sensor = preset("sdavis192").unwrap().with_size(40, 1);
    sensor.pixel.sigma_theta_on = 0.03;
    sensor.pixel.sigma_theta_off = 0.03;
    let cfg = SimulationConfig {
        input_gamma: InputGamma::Linear,
        seed: 5,
        ..SimulationConfig::default()
    };
    let (sim, ev) = check_against_exact(&sensor, &cfg, &frames, true);
    assert!(!sim.theta_on.is_empty());
    assert!(ev.len() > 500, "{} events", ev.len());
}
