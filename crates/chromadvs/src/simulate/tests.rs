//! Tests of the simulator derived from the pixel model (Eq. (1) of the paper), not from its output.

use super::*;
use crate::event::Event;
use crate::frames::Pixels;
use crate::sensor::presets::preset;

fn mono(w: usize, h: usize) -> Sensor {
    preset("mono").unwrap().with_size(w, h)
}

fn linear() -> SimulationConfig {
    SimulationConfig {
        input_gamma: InputGamma::Linear,
        ..SimulationConfig::default()
    }
}

/// A grey frame (R = G = B) from per-pixel values.
fn grey(t_s: f64, w: usize, h: usize, v: impl Fn(usize, usize) -> f32) -> Frame {
    let mut p = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let g = v(x, y);
            p.extend_from_slice(&[g, g, g]);
        }
    }
    Frame {
        t_s,
        width: w,
        height: h,
        pixels: Pixels::RgbF32(p),
    }
}

fn simulate(sim: &mut Simulator, frames: &[Frame]) -> Vec<Event> {
    let mut out = EventBatch::default();
    let mut aps = Vec::new();
    for f in frames {
        sim.process_frame(f, &mut out, &mut aps).unwrap();
    }
    sim.finish(&mut out);
    out.iter().collect()
}

const EPS: f64 = DEFAULT_LOG_EPS;

fn l(v: f64) -> f64 {
    (v + EPS).ln()
}

#[test]
fn constant_input_gives_no_events() {
    let mut sim = Simulator::new(mono(8, 6), linear()).unwrap();
    let frames: Vec<Frame> = (0..20)
        .map(|k| grey(k as f64 * 0.01, 8, 6, |x, y| 0.1 * (x + y) as f32 / 12.0))
        .collect();
    assert!(simulate(&mut sim, &frames).is_empty());
}

#[test]
fn a_step_of_c_gives_floor_c_over_theta_events_at_interpolated_times() {
    let theta = 0.2;
    for (v0, v1) in [(0.1f32, 0.55f32), (0.9, 0.05), (0.3, 0.31)] {
        let mut sim = Simulator::new(mono(1, 1), linear()).unwrap();
        let ev = simulate(&mut sim, &[grey(0.0, 1, 1, |_, _| v0), grey(0.01, 1, 1, |_, _| v1)]);
        let c = l(v1 as f64) - l(v0 as f64);
        let n = (c.abs() / theta).floor() as usize;
        assert_eq!(ev.len(), n, "{v0} -> {v1}");
        for (k, e) in ev.iter().enumerate() {
            assert_eq!(e.p.is_on(), c > 0.0);
            // The k-th crossing is at brightness L0 ± (k+1)θ; L is linear in time over the interval.
            let frac = (k + 1) as f64 * theta / c.abs();
            let t = (frac * 10_000.0).round() as i64;
            assert!((e.t - t).abs() <= 1, "event {k}: {} vs {t}", e.t);
        }
    }
}

#[test]
fn a_linear_ramp_in_brightness_gives_evenly_spaced_events() {
    // L(t) = L0 + a t with a = 20 /s, θ = 0.2: one event every 10 ms, whatever the frame rate.
    let a = 20.0;
    let fps = 37.0; // deliberately not a multiple of the event rate
    let frames: Vec<Frame> = (0..40)
        .map(|k| {
            let t = k as f64 / fps;
            grey(t, 1, 1, |_, _| ((l(0.001) + a * t).exp() - EPS) as f32)
        })
        .collect();
    let mut sim = Simulator::new(mono(1, 1), linear()).unwrap();
    let ev = simulate(&mut sim, &frames);
    let span = 39.0 / fps;
    assert_eq!(ev.len(), (a * span / 0.2).floor() as usize);
    for w in ev.windows(2) {
        let gap = w[1].t - w[0].t;
        assert!((gap - 10_000).abs() <= 2, "gap {gap} µs");
    }
}

#[test]
fn a_sinusoid_gives_balanced_on_and_off_events() {
    let frames: Vec<Frame> = (0..=400)
        .map(|k| {
            let t = k as f64 / 400.0;
            grey(t, 4, 4, |x, _| {
                (0.3 + 0.25 * (std::f64::consts::TAU * 4.0 * t + x as f64).sin()) as f32
            })
        })
        .collect();
    let mut sim = Simulator::new(mono(4, 4), linear()).unwrap();
    let ev = simulate(&mut sim, &frames);
    let on = ev.iter().filter(|e| e.p.is_on()).count() as i64;
    let off = ev.len() as i64 - on;
    assert!(on > 100);
    // Each pixel's net count is bounded by the change of L over the run divided by θ (≤ 1 here per
    // pixel plus rounding), so ON and OFF balance to within one event per pixel.
    assert!((on - off).abs() <= 16, "on {on} off {off}");
}

#[test]
fn events_are_time_ordered_with_deterministic_ties() {
    let frames: Vec<Frame> = (0..10)
        .map(|k| {
            grey(
                k as f64 * 0.001,
                16,
                16,
                |x, y| if (x + y + k) % 3 == 0 { 0.8 } else { 0.05 },
            )
        })
        .collect();
    let mut sim = Simulator::new(mono(16, 16), linear()).unwrap();
    let ev = simulate(&mut sim, &frames);
    assert!(!ev.is_empty());
    for w in ev.windows(2) {
        assert!(
            (w[0].t, w[0].y, w[0].x, w[0].p) <= (w[1].t, w[1].y, w[1].x, w[1].p),
            "{:?}",
            w
        );
    }
}

#[test]
fn pure_red_excites_r_pixels_by_the_qe_ratios() {
    let s = preset("sdavis192").unwrap().with_size(4, 4);
    let qe = s.qe.clone();
    let mut sim = Simulator::new(s.clone(), linear()).unwrap();
    let red = Frame {
        t_s: 0.0,
        width: 4,
        height: 4,
        pixels: Pixels::RgbF32([1.0f32, 0.0, 0.0].repeat(16)),
    };
    let i = sim.photocurrent(&red);
    let at = |ch: Channel| {
        let (x, y) = (0..4)
            .flat_map(|y| (0..4).map(move |x| (x, y)))
            .find(|&(x, y)| s.channel_at(x, y) == ch)
            .unwrap();
        i[y * 4 + x] as f64
    };
    for ch in [Channel::G, Channel::B, Channel::W] {
        let want = qe.value(ch, 650.0) / qe.value(Channel::R, 650.0);
        assert!((at(ch) / at(Channel::R) - want).abs() < 1e-6, "{ch}");
    }
    assert!(at(Channel::R) > 3.0 * at(Channel::G) && at(Channel::R) > 3.0 * at(Channel::B));
    // A red flash from black: more events on R pixels than on G and B (larger log contrast over ε).
    let black = Frame {
        t_s: 0.0,
        pixels: Pixels::RgbF32(vec![0.0; 48]),
        ..red.clone()
    };
    let ev = simulate(&mut sim, &[black, Frame { t_s: 0.01, ..red }]);
    let count = |ch| {
        ev.iter()
            .filter(|e| s.channel_at(e.x as usize, e.y as usize) == ch)
            .count()
    };
    assert!(count(Channel::R) > count(Channel::G) && count(Channel::R) > count(Channel::B));
}

/// An independent, literal implementation of the ESIM pixel model (rpg_esim's event simulator):
/// per pixel, while the brightness passed the next level, step the reference by C and time the
/// crossing by linear interpolation between the two frames.
fn esim_reference(frames: &[Vec<f64>], times: &[f64], c: f64) -> Vec<(i64, usize, bool)> {
    let mut reference = frames[0].clone();
    let mut out = Vec::new();
    for k in 1..frames.len() {
        let (t0, t1) = (times[k - 1], times[k]);
        for i in 0..frames[k].len() {
            let (l0, l1) = (frames[k - 1][i], frames[k][i]);
            if l1 == l0 {
                continue;
            }
            let pol = if l1 > l0 { 1.0 } else { -1.0 };
            loop {
                let next = reference[i] + pol * c;
                let passed = if pol > 0.0 { next <= l1 } else { next >= l1 };
                if !passed {
                    break;
                }
                reference[i] = next;
                let t = t0 + (next - l0) / (l1 - l0) * (t1 - t0);
                out.push(((t * 1e6).round() as i64, i, pol > 0.0));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn mono_linear_ideal_model_matches_esim() {
    let (w, h) = (24, 16);
    let mut frames = Vec::new();
    let mut logs = Vec::new();
    let mut times = Vec::new();
    for k in 0..60 {
        let t = k as f64 / 30.0 + 0.000_123 * (k % 7) as f64;
        let f = grey(t, w, h, |x, y| {
            let phase = (x as f64 * 0.37 + y as f64 * 0.61 + 3.0 * t).sin();
            (0.02 + 0.5 * (1.0 + phase) * (1.0 + 0.3 * (k as f64 * 0.2).cos())) as f32 * 0.6
        });
        let lg: Vec<f64> = (0..w * h).map(|i| l(f.rgb(i % w, i / w)[0] as f64)).collect();
        frames.push(f);
        logs.push(lg);
        times.push(t);
    }
    let want = esim_reference(&logs, &times, 0.2);
    let mut sim = Simulator::new(mono(w, h), linear()).unwrap();
    let got: Vec<(i64, usize, bool)> = simulate(&mut sim, &frames)
        .iter()
        .map(|e| (e.t, e.y as usize * w + e.x as usize, e.p.is_on()))
        .collect();
    assert!(want.len() > 500);
    // Same events pixel by pixel, in the same order, at the same time to within the 1 µs rounding
    // of a time computed from f32 brightness (as ESIM's own float images do).
    let per_pixel = |v: &[(i64, usize, bool)]| {
        let mut m = vec![Vec::new(); w * h];
        for &(t, i, p) in v {
            m[i].push((t, p));
        }
        m
    };
    // Where the brightness barely changes over an interval the f32 rounding of L moves the
    // crossing by more than 1 µs, so 99 % (not all) must be within 1 µs.
    let (a, b) = (per_pixel(&got), per_pixel(&want));
    let mut off_by_more = 0;
    for i in 0..w * h {
        assert_eq!(a[i].len(), b[i].len(), "pixel {i}");
        for (x, y) in a[i].iter().zip(&b[i]) {
            assert_eq!(x.1, y.1, "pixel {i}");
            off_by_more += ((x.0 - y.0).abs() > 1) as usize;
        }
    }
    assert!(off_by_more * 100 <= want.len(), "{off_by_more} of {}", want.len());
}

fn typical(s: &Sensor) -> Sensor {
    let mut s = s.clone();
    s.pixel = s.pixel.with_typical_realism();
    s
}

fn noisy_run(threads: usize) -> Vec<Event> {
    let s = typical(&preset("sdavis192").unwrap().with_size(40, 30));
    let frames: Vec<Frame> = (0..50)
        .map(|k| {
            grey(k as f64 * 0.004, 40, 30, |x, y| {
                (0.05 + 0.9 * ((x + k) % 10) as f32 / 10.0) * (1.0 + y as f32 / 30.0) / 2.0
            })
        })
        .collect();
    let cfg = SimulationConfig { seed: 42, ..linear() };
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
    pool.install(|| {
        let mut sim = Simulator::new(s, cfg).unwrap();
        assert!(sim.is_general());
        simulate(&mut sim, &frames)
    })
}

#[test]
fn output_is_identical_for_one_and_two_threads() {
    let a = noisy_run(1);
    let b = noisy_run(2);
    assert!(a.len() > 100);
    assert_eq!(a, b);
    // With every non-ideality on (hot pixels included) the stream is still in (t, y, x) order.
    for w in a.windows(2) {
        assert!((w[0].t, w[0].y, w[0].x) <= (w[1].t, w[1].y, w[1].x), "{w:?}");
    }
}

#[test]
fn different_seeds_give_different_noise() {
    let s = typical(&mono(20, 20));
    let frames: Vec<Frame> = (0..100).map(|k| grey(k as f64 * 0.01, 20, 20, |_, _| 0.0)).collect();
    let run = |seed| {
        let mut sim = Simulator::new(s.clone(), SimulationConfig { seed, ..linear() }).unwrap();
        simulate(&mut sim, &frames)
    };
    assert_ne!(run(1), run(2));
    assert_eq!(run(3), run(3));
}

fn static_rate(p: PixelParams, value: f32, seconds: f64) -> (f64, f64) {
    let (w, h) = (50, 40);
    let mut s = mono(w, h);
    s.pixel = p;
    let fps = 100.0;
    let frames: Vec<Frame> = (0..=(seconds * fps) as usize)
        .map(|k| grey(k as f64 / fps, w, h, |_, _| value))
        .collect();
    let mut sim = Simulator::new(s, linear()).unwrap();
    let ev = simulate(&mut sim, &frames);
    let on = ev.iter().filter(|e| e.p.is_on()).count() as f64;
    let per = (w * h) as f64 * seconds;
    (on / per, (ev.len() as f64 - on) / per)
}

#[test]
fn leak_rate_matches_the_parameter() {
    let p = PixelParams {
        leak_hz: 2.0,
        ..PixelParams::default()
    };
    let (on, off) = static_rate(p, 0.5, 5.0);
    // The reference drops θ·leak_hz per second: exactly leak_hz ON events per second per pixel,
    // minus at most one per pixel at the end of the run.
    assert!(on > 2.0 - 1.0 / 5.0 - 1e-9 && on <= 2.0 + 1e-9, "{on}");
    assert_eq!(off, 0.0);
}

#[test]
fn shot_noise_rate_matches_the_parameter_in_the_dark() {
    let p = PixelParams {
        shot_hz: 3.0,
        ..PixelParams::default()
    };
    let (on, off) = static_rate(p.clone(), 0.0, 4.0);
    // 2000 pixels × 4 s × 3 Hz = 24 000 expected; Poisson sd ≈ 155 (0.02 Hz here). Half each.
    assert!((on + off - 3.0).abs() < 0.1, "{}", on + off);
    assert!((on - off).abs() < 0.15, "{on} {off}");
    // At full scale the rate falls to a quarter.
    let (on, off) = static_rate(p, 1.0, 4.0);
    assert!((on + off - 0.75).abs() < 0.05, "{}", on + off);
}

#[test]
fn hot_pixels_have_the_asked_fraction_and_rate() {
    let (w, h) = (100, 100);
    let mut s = mono(w, h);
    s.pixel.hot_pixel_fraction = 0.01;
    s.pixel.hot_pixel_hz = 200.0;
    let mut sim = Simulator::new(s, linear()).unwrap();
    let n_hot = sim.hot_pixels().len();
    assert!((60..=140).contains(&n_hot), "{n_hot}");
    let frames: Vec<Frame> = (0..=100).map(|k| grey(k as f64 / 100.0, w, h, |_, _| 0.5)).collect();
    let ev = simulate(&mut sim, &frames);
    let rate = ev.len() as f64 / n_hot as f64;
    assert!((rate - 200.0).abs() < 200.0 * 0.05, "{rate}");
    let hot = sim.hot_pixels().to_vec();
    assert!(ev
        .iter()
        .all(|e| hot.binary_search(&((e.y as u32) * w as u32 + e.x as u32)).is_ok()));
}

#[test]
fn refractory_period_separates_events_of_a_pixel() {
    let mut s = mono(1, 1);
    s.pixel.refractory_us = 1000.0;
    let mut sim = Simulator::new(s, linear()).unwrap();
    // A fast ramp: one threshold every 250 µs without refractory, one per 1.25 ms with it.
    let frames: Vec<Frame> = (0..=20)
        .map(|k| {
            let t = k as f64 * 0.001;
            grey(t, 1, 1, |_, _| ((l(0.001) + 800.0 * t).exp() - EPS) as f32)
        })
        .collect();
    let ev = simulate(&mut sim, &frames);
    assert!((14..=17).contains(&ev.len()), "{}", ev.len());
    for w in ev.windows(2) {
        assert!(w[1].t - w[0].t >= 999, "{} {}", w[0].t, w[1].t);
    }
}

#[test]
fn threshold_mismatch_has_the_asked_spread() {
    let mut s = mono(200, 100);
    s.pixel.sigma_theta_on = 0.03;
    s.pixel.sigma_theta_off = 0.05;
    let sim = Simulator::new(s, linear()).unwrap();
    let stats = |v: &[f32]| {
        let m = v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        let sd = (v.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        (m, sd)
    };
    let (m, sd) = stats(&sim.theta_on);
    assert!((m - 0.2).abs() < 0.002 && (sd - 0.03).abs() < 0.002, "{m} {sd}");
    let (m, sd) = stats(&sim.theta_off);
    assert!((m - 0.2).abs() < 0.002 && (sd - 0.05).abs() < 0.002, "{m} {sd}");
}

#[test]
fn low_pass_delays_response_more_in_dim_light() {
    let first_event = |level: f32| {
        let mut s = mono(1, 1);
        s.pixel.cutoff_hz = 100.0;
        let mut sim = Simulator::new(s, linear()).unwrap();
        // A ×4 step at t = 0 (contrast ln 4 ≈ 1.39, 6 thresholds), then constant.
        let mut frames = vec![grey(0.0, 1, 1, |_, _| level)];
        frames.extend((1..=200).map(|k| grey(k as f64 * 1e-4, 1, 1, |_, _| level * 4.0)));
        let ev = simulate(&mut sim, &frames);
        assert!(!ev.is_empty());
        ev.last().unwrap().t
    };
    let bright = first_event(0.2);
    let dim = first_event(0.01);
    assert!(bright > 100, "a low-pass pixel needs time to settle: {bright}");
    assert!(dim > 2 * bright, "dim {dim} bright {bright}");
}

#[test]
fn bad_frames_are_rejected() {
    let mut sim = Simulator::new(mono(2, 2), linear()).unwrap();
    let mut out = EventBatch::default();
    let mut aps = Vec::new();
    sim.process_frame(&grey(0.0, 2, 2, |_, _| 0.5), &mut out, &mut aps)
        .unwrap();
    let e = sim
        .process_frame(&grey(0.0, 2, 2, |_, _| 0.5), &mut out, &mut aps)
        .unwrap_err();
    assert!(e.to_string().contains("does not come after"), "{e}");
    let e = sim
        .process_frame(&grey(1.0, 3, 2, |_, _| 0.5), &mut out, &mut aps)
        .unwrap_err();
    assert!(e.to_string().contains("3x2"), "{e}");
    let e = sim
        .process_frame(&grey(1.0, 2, 2, |_, _| f32::NAN), &mut out, &mut aps)
        .unwrap_err();
    assert!(e.to_string().contains("non-finite"), "{e}");
    let e = sim
        .process_frame(&grey(2e9, 2, 2, |_, _| 0.5), &mut out, &mut aps)
        .unwrap_err();
    assert!(e.to_string().contains("beyond"), "{e}");
    let mut s = mono(2, 2);
    s.pixel.theta_off = -0.2;
    assert!(Simulator::new(s, linear()).is_err());
    let cfg = SimulationConfig {
        log_eps: 0.0,
        ..linear()
    };
    assert!(Simulator::new(mono(2, 2), cfg).is_err());
}

#[test]
fn srgb_input_is_decoded_before_the_log() {
    // sRGB 0.5 is linear 0.214: a step from sRGB 0.5 to 1.0 has contrast ln((1+ε)/(0.214+ε)).
    let mut sim = Simulator::new(mono(1, 1), SimulationConfig::default()).unwrap();
    let ev = simulate(&mut sim, &[grey(0.0, 1, 1, |_, _| 0.5), grey(0.01, 1, 1, |_, _| 1.0)]);
    let c = l(1.0) - l(crate::sensor::srgb_to_linear(0.5) as f64);
    assert_eq!(ev.len(), (c / 0.2).floor() as usize);
}

#[test]
fn per_channel_overrides_change_only_their_channel() {
    // A bright flash over an RGBW sensor: the W channel with θ_ON doubled gives about half the ON
    // events of the same flash with the shared θ, while R, G and B are unchanged.
    let run = |w_theta: Option<f64>| {
        let mut s = preset("sdavis192").unwrap().with_size(8, 8);
        s.pixel.theta_on = 0.2;
        s.channel.w.theta_on = w_theta;
        let mut sim = Simulator::new(s.clone(), linear()).unwrap();
        let ev = simulate(&mut sim, &[grey(0.0, 8, 8, |_, _| 0.01), grey(0.01, 8, 8, |_, _| 0.9)]);
        let count = |ch| {
            ev.iter()
                .filter(|e| s.channel_at(e.x as usize, e.y as usize) == ch)
                .count()
        };
        (
            count(Channel::R),
            count(Channel::G),
            count(Channel::B),
            count(Channel::W),
        )
    };
    let base = run(None);
    let over = run(Some(0.4));
    assert_eq!((base.0, base.1, base.2), (over.0, over.1, over.2));
    // 16 W pixels, each floor(c/0.2) vs floor(c/0.4) events for the same contrast c.
    assert!(over.3 * 2 <= base.3 && over.3 * 2 + 16 >= base.3, "{base:?} {over:?}");
}

#[test]
fn crossings_are_not_on_a_shared_time_grid() {
    // One interval, a horizontal ramp of contrasts: every pixel's crossing falls at its own time
    // (v2e's sub-frame grid would put them on a few shared instants).
    let w = 64;
    let ev = {
        let mut sim = Simulator::new(mono(w, 1), linear()).unwrap();
        simulate(
            &mut sim,
            &[
                grey(0.0, w, 1, |_, _| 0.1),
                grey(0.01, w, 1, |x, _| (0.1 * (1.25 + x as f64 * 0.05).exp()) as f32),
            ],
        )
    };
    let first: Vec<i64> = (0..w as u16)
        .filter_map(|x| ev.iter().find(|e| e.x == x).map(|e| e.t))
        .collect();
    let mut distinct = first.clone();
    distinct.dedup();
    assert!(first.len() > 50 && distinct.len() * 10 >= first.len() * 9, "{first:?}");
}

#[test]
fn interval_span_covers_every_rounded_event_time() {
    // The latest event of an interval is at round(t0 + dt); the earliest at round(t0) >= floor(t0).
    for i in 0..10_000u64 {
        let t0 = (i as f64 * 0.37) % 977.0 + (i % 10) as f64 * 0.1;
        let dt = 999.0 + (i % 13) as f64 * 0.077;
        let span = super::interval_span(t0, dt) as i64;
        let base = t0.floor() as i64;
        for s in [0.0, 0.5, 1.0] {
            let rel = pixel::round_us(t0 + s * dt) - base;
            assert!(rel >= 0 && rel < span, "t0 {t0} dt {dt} s {s}: rel {rel} span {span}");
        }
    }
}

#[test]
fn every_instruction_set_gives_identical_events() {
    // The same run through the portable, AVX2 and AVX-512 kernels (those this CPU has), ideal and
    // with every non-ideality on. 150 columns: two whole 64-pixel words and a partial one.
    let (w, h) = (150, 17);
    let frames: Vec<Frame> = (0..30)
        .map(|k| {
            let mut p = Vec::with_capacity(w * h * 3);
            for y in 0..h {
                for x in 0..w {
                    let u = (x + k) as f32 * 0.3;
                    p.push((128.0 + 120.0 * u.sin()) as u8);
                    p.push((128.0 + 100.0 * (u + y as f32 * 0.2).cos()) as u8);
                    p.push((100.0 + 90.0 * (y as f32 * 0.4 + k as f32 * 0.1).sin()) as u8);
                }
            }
            Frame {
                t_s: k as f64 / 300.0,
                width: w,
                height: h,
                pixels: Pixels::Rgb8(p),
            }
        })
        .collect();
    for realistic in [false, true] {
        let mut s = preset("sdavis192").unwrap().with_size(w, h);
        if realistic {
            s.pixel = s.pixel.with_typical_realism();
            s.pixel.shot_hz = 50.0;
        }
        let runs: Vec<Vec<Event>> = kernel::Isa::supported()
            .into_iter()
            .map(|isa| {
                let mut sim = Simulator::new(
                    s.clone(),
                    SimulationConfig {
                        seed: 3,
                        ..Default::default()
                    },
                )
                .unwrap();
                sim.isa = isa;
                simulate(&mut sim, &frames)
            })
            .collect();
        assert!(runs[0].len() > 100);
        for r in &runs[1..] {
            assert_eq!(r, &runs[0], "realistic {realistic}");
        }
    }
}

#[test]
fn ideal_kernel_matches_the_general_kernel_with_every_non_ideality_off() {
    // The ideal kernel's linear-domain pre-test skips the log of most pixels; the general kernel
    // takes the log of every pixel and runs `pixel::step`. With every non-ideality off both are
    // Eq. (1) in the same exact threshold arithmetic and the same crossing-time formula: the same
    // events per pixel and polarity at the same microsecond. Random HDR frames from 10⁻⁶ to 300,
    // with a tiny and the default ε, test the pre-test's margin far from the usual range.
    let (w, h) = (67, 9);
    let mut k = 0u64;
    let mut rand = move || {
        k += 1;
        rng::unit(rng::draw(0x5EED, k, 0)) as f32
    };
    let mut base: Vec<f32> = (0..w * h * 3).map(|_| 10f32.powf(-6.0 + 8.5 * rand())).collect();
    let frames: Vec<Frame> = (0..40)
        .map(|k| {
            for v in base.iter_mut() {
                // Mostly small steps, sometimes a jump of several thresholds.
                let step = if rand() < 0.1 {
                    3.0 * (rand() - 0.5)
                } else {
                    0.3 * (rand() - 0.5)
                };
                *v = (*v * step.exp()).clamp(1e-6, 300.0);
            }
            Frame {
                t_s: k as f64 / 500.0,
                width: w,
                height: h,
                pixels: Pixels::RgbF32(base.clone()),
            }
        })
        .collect();
    for eps in [1e-7, DEFAULT_LOG_EPS] {
        let cfg = SimulationConfig {
            log_eps: eps,
            ..linear()
        };
        let sensor = preset("sdavis192").unwrap().with_size(w, h);
        let per_pixel = |general: bool| {
            let mut sim = Simulator::with_kernel(sensor.clone(), cfg.clone(), general).unwrap();
            assert_eq!(sim.is_general(), general);
            let mut events = simulate(&mut sim, &frames);
            events.sort_by_key(|e| (e.y, e.x, e.t));
            events
        };
        let (ideal, general) = (per_pixel(false), per_pixel(true));
        assert!(ideal.len() > 5_000, "{} events", ideal.len());
        assert_eq!(ideal.len(), general.len(), "ε {eps}");
        for (a, b) in ideal.iter().zip(&general) {
            assert_eq!((a.x, a.y, a.p), (b.x, b.y, b.p), "ε {eps}");
            assert_eq!(a.t, b.t, "ε {eps}: {a:?} vs {b:?}");
        }
    }
}

#[test]
fn ideal_output_is_identical_for_any_thread_count_with_many_events_per_interval() {
    // Enough events per interval (well over the 4096 below which one task orders them) that the
    // ordering is shared among tasks, in a different split for each thread count.
    let (w, h) = (160, 90);
    let frames: Vec<Frame> = (0..12)
        .map(|k| {
            grey(k as f64 * 0.002, w, h, |x, y| {
                let u = (x as f32 + 7.0 * k as f32) * 0.21 + (y as f32 * 0.13).sin() * 3.0;
                0.5 + 0.45 * u.sin()
            })
        })
        .collect();
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut sim = Simulator::new(mono(w, h), linear()).unwrap();
            assert!(!sim.is_general());
            simulate(&mut sim, &frames)
        })
    };
    let one = run(1);
    assert!(one.len() > 11 * 4096 * 2, "{} events", one.len());
    for w in one.windows(2) {
        assert!((w[0].t, w[0].y, w[0].x) <= (w[1].t, w[1].y, w[1].x), "{w:?}");
    }
    for threads in [2, 3, 5] {
        assert_eq!(run(threads), one, "{threads} threads");
    }
}

/// Events and their labels, recorded.
fn simulate_labelled(sim: &mut Simulator, frames: &[Frame]) -> (Vec<Event>, Vec<u8>) {
    sim.record_labels();
    let mut out = EventBatch::default();
    let (mut aps, mut labels) = (Vec::new(), Vec::new());
    for f in frames {
        sim.process_frame(f, &mut out, &mut aps).unwrap();
        sim.take_labels(&mut labels);
        assert_eq!(labels.len(), out.len());
    }
    sim.finish(&mut out);
    sim.take_labels(&mut labels);
    (out.iter().collect(), labels)
}

/// Each noise source alone on a static scene makes only events of its own label; with all of them
/// on a moving scene the events are the same as without labels, one label each, and the static
/// part of the scene has no signal events.
#[test]
fn labels_name_the_source_of_every_event() {
    use crate::io::labels::EventLabel;
    let (w, h) = (30, 20);
    let still: Vec<Frame> = (0..=100).map(|k| grey(k as f64 / 100.0, w, h, |_, _| 0.3)).collect();
    for (p, want) in [
        (
            PixelParams {
                shot_hz: 5.0,
                ..PixelParams::default()
            },
            EventLabel::Shot,
        ),
        (
            PixelParams {
                leak_hz: 3.0,
                ..PixelParams::default()
            },
            EventLabel::Leak,
        ),
        (
            PixelParams {
                hot_pixel_fraction: 0.02,
                hot_pixel_hz: 100.0,
                ..PixelParams::default()
            },
            EventLabel::Hot,
        ),
    ] {
        let mut s = mono(w, h);
        s.pixel = p;
        let mut sim = Simulator::new(s, linear()).unwrap();
        let (ev, labels) = simulate_labelled(&mut sim, &still);
        assert!(ev.len() > 100, "{want:?}: {}", ev.len());
        assert!(labels.iter().all(|&l| l == want as u8), "{want:?}");
    }
    // Moving bars on the left half, a still right half; every non-ideality on.
    let s = typical(&preset("davis346-color").unwrap().with_size(w, h));
    let frames: Vec<Frame> = (0..200)
        .map(|k| {
            grey(k as f64 * 0.005, w, h, |x, _| {
                if x < w / 2 {
                    0.1 + 0.8 * ((x + k / 2) % 6 < 3) as u8 as f32
                } else {
                    0.3
                }
            })
        })
        .collect();
    let cfg = SimulationConfig { seed: 5, ..linear() };
    let plain = simulate(&mut Simulator::new(s.clone(), cfg.clone()).unwrap(), &frames);
    let (ev, labels) = simulate_labelled(&mut Simulator::new(s, cfg).unwrap(), &frames);
    assert_eq!(ev, plain);
    assert_eq!(labels.len(), ev.len());
    let still_signal = ev
        .iter()
        .zip(&labels)
        .filter(|(e, &l)| e.x as usize >= w / 2 && l == EventLabel::Signal as u8)
        .count();
    assert_eq!(still_signal, 0);
    let moving_signal = ev
        .iter()
        .zip(&labels)
        .filter(|(e, &l)| (e.x as usize) < w / 2 && l == EventLabel::Signal as u8)
        .count();
    assert!(moving_signal > 1000, "{moving_signal}");
    for l in [EventLabel::Shot, EventLabel::Leak] {
        assert!(labels.contains(&(l as u8)), "{l:?}");
    }
}
