//! The embedded network against PyTorch, and the learned method on simulated scenes.

use super::net::{Network, MODEL_ONNX};
use super::voxel::INPUT_CHANNELS;
use crate::formats::EventSource;
use crate::io::npy::read_npy_f32;
use crate::reconstruct::pipeline::reconstruct_stream;
use crate::reconstruct::tests::{read_recon, run, simulate};
use crate::reconstruct::{DemosaicMethod, InitSpec, MemorySource, Method, ReconstructOptions};
use std::path::PathBuf;

fn fixture(name: &str) -> (Vec<usize>, Vec<f32>) {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("src/reconstruct/learned/testdata")
        .join(name);
    read_npy_f32(&p).unwrap()
}

/// training/train.py export ran the exported weights in PyTorch on three frames of fixed random
/// voxels from a zero state; tract must give the same tiles, frame by frame (so the export, the
/// graph and the carried state agree), on one thread and on two.
#[test]
fn network_matches_pytorch_on_the_fixture() {
    let (vshape, voxels) = fixture("fixture_voxels.npy");
    let (tshape, tiles) = fixture("fixture_tiles.npy");
    assert_eq!(vshape[2], INPUT_CHANNELS);
    let (frames, rows, cols) = (vshape[0], vshape[3], vshape[4]);
    assert_eq!(tshape, vec![frames, 1, 12, rows, cols]);
    let per_in = INPUT_CHANNELS * rows * cols;
    let per_out = 12 * rows * cols;
    let mut outs = Vec::new();
    for threads in [1, 2] {
        let mut net = Network::from_onnx(MODEL_ONNX, cols, rows, threads).unwrap();
        let mut all = Vec::new();
        for k in 0..frames {
            let got = net.step(&voxels[k * per_in..(k + 1) * per_in]).unwrap().to_vec();
            let want = &tiles[k * per_out..(k + 1) * per_out];
            let worst = got.iter().zip(want).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(
                worst < 2e-5,
                "frame {k}, {threads} threads: max |tract - pytorch| = {worst}"
            );
            all.extend(got);
        }
        outs.push(all);
    }
    assert_eq!(outs[0], outs[1], "one and two threads differ");
}

#[test]
fn sizes_must_be_multiples_of_four() {
    assert!(Network::from_onnx(MODEL_ONNX, 6, 8, 1).is_err());
    assert!(Network::from_onnx(MODEL_ONNX, 0, 8, 1).is_err());
}

fn learned_opts() -> ReconstructOptions {
    ReconstructOptions {
        method: Method::Learned,
        bin_ms: 10.0,
        ..Default::default()
    }
}

/// Through the whole pipeline, on RGGB and RGBW: one frame per bin from the grid's origin to the
/// last event (the grid's own count, not the method's), every event read is used (no stage drops
/// any: the window holds them all), frames are the sensor's size, and two runs give the same bytes.
#[test]
fn streams_one_frame_per_bin_on_both_mosaics_and_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    for sensor in ["davis346-color", "sdavis192"] {
        let sim = simulate("checker", sensor, "40x28", 0.25, "ideal");
        let mut outs = Vec::new();
        for run_k in 0..2 {
            let out = dir.path().join(format!("{sensor}-{run_k}"));
            let r = run(&sim, &out, &learned_opts());
            assert_eq!(r.method, "learned");
            assert_eq!(r.init, "none (blind)");
            assert!(r.init_is_guess);
            let first = *sim.events.t.first().unwrap();
            let last = *sim.events.t.last().unwrap();
            // Frame 0 at the last multiple of 10 ms before the first event, then every 10 ms up to
            // the first frame time at or after the last event.
            let origin = (first - 1).div_euclid(10_000) * 10_000;
            let want = 1 + (last - origin + 9_999) / 10_000;
            assert_eq!(r.frames as i64, want, "{sensor}");
            assert_eq!(r.events_used, r.events_read, "{sensor}: {:?}", r.dropped);
            let frames = read_recon(&out);
            assert_eq!(frames.len() as u64, r.frames);
            for (_, log, rgb) in &frames {
                assert_eq!(log.len(), 40 * 28);
                assert_eq!(rgb.len(), 40 * 28 * 3);
                assert!(log.iter().all(|v| v.is_finite()));
            }
            outs.push(frames);
        }
        assert_eq!(outs[0], outs[1], "{sensor}: two runs differ");
    }
}

/// The learned method starts blind and renders its own colour: a known start or a colour matrix is
/// refused with the flag named, before anything is read.
#[test]
fn refuses_what_it_cannot_use() {
    let dir = tempfile::tempdir().unwrap();
    let sim = simulate("checker", "davis346-color", "16x16", 0.05, "ideal");
    let mut open = || -> crate::Result<Box<dyn EventSource>> {
        Ok(Box::new(MemorySource::new(
            sim.info.clone(),
            sim.events.clone(),
            Vec::new(),
        )))
    };
    for (opts, flag) in [
        (
            ReconstructOptions {
                init: InitSpec::Aps,
                ..learned_opts()
            },
            "--init",
        ),
        (
            ReconstructOptions {
                demosaic: Some(DemosaicMethod::Bilinear),
                ..learned_opts()
            },
            "--ccm/--demosaic",
        ),
    ] {
        let e = reconstruct_stream(&mut open, &dir.path().join("out"), &opts, &mut |_| {})
            .err()
            .unwrap()
            .to_string();
        assert!(e.contains(flag), "{e}");
    }
}

/// A mosaic without R, G, B and a second G or W in a 2 × 2 tile is refused by name.
#[test]
fn refuses_other_mosaics() {
    let mut s = crate::sensor::presets::preset("davis346-color")
        .unwrap()
        .with_size(8, 8);
    s.cfa = crate::sensor::Cfa::parse("W").unwrap();
    let model = crate::reconstruct::ReconSensor::from_sensor(&s, 1e-3);
    let e = super::LearnedState::new(&model, 1).err().unwrap().to_string();
    assert!(e.contains("--method learned") && e.contains("CFA"), "{e}");
}

/// A textured scene seen through the simulator: it pans for 12 frames at 30 frames/s (so the
/// network sees it), stops, and at frame 16 the light on it changes by `gain` per primary (linear
/// RGB), then it stays still. Returns the mean linear R, G, B of the learned method's output over
/// frames 13..=15 (still, before) and 19..=21 (still, after), for `sensor`.
fn light_step(sensor: &str, gain: [f32; 3]) -> ([f64; 3], [f64; 3]) {
    use crate::frames::{Frame, Pixels};
    use crate::reconstruct::binning::{Binner, EventConsumer, TimeGrid};
    use crate::sensor::{linear_to_srgb, srgb_to_linear};
    use crate::simulate::{SimulationConfig, Simulator};
    let (w, h, frame_us) = (64usize, 48usize, 33_333i64);
    let s = crate::sensor::presets::preset(sensor).unwrap().with_size(w, h);
    let model = crate::reconstruct::ReconSensor::from_sensor(&s, crate::simulate::DEFAULT_LOG_EPS);
    let mut sim = Simulator::new(s, SimulationConfig::default()).unwrap();
    let (mut events, mut aps) = (crate::event::EventBatch::default(), Vec::new());
    for k in 0..26 {
        let shift = k.min(12) as f64 * 2.0;
        let light = if k >= 16 { gain } else { [1.0; 3] };
        let mut rgb = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            for x in 0..w {
                // Soft colour bars and blobs, mid-tones (so a brighter light does not saturate).
                let u = (x as f64 + shift) * 0.21;
                let v = y as f64 * 0.17;
                let base = [
                    0.35 + 0.15 * (u.sin() * v.cos()),
                    0.30 + 0.12 * (0.7 * u + 1.3).cos(),
                    0.28 + 0.12 * (u * 0.5 + v).sin(),
                ];
                for c in 0..3 {
                    let lin = srgb_to_linear(base[c] as f32) * light[c];
                    rgb.push((linear_to_srgb(lin).clamp(0.0, 1.0) * 255.0).round() as u8);
                }
            }
        }
        let f = Frame {
            t_s: k as f64 * frame_us as f64 * 1e-6,
            width: w,
            height: h,
            pixels: Pixels::Rgb8(rgb),
        };
        sim.process_frame(&f, &mut events, &mut aps).unwrap();
    }
    sim.finish(&mut events);

    struct Means {
        state: super::LearnedState,
        means: Vec<[f64; 3]>,
        to_linear: [f32; 256],
    }
    impl EventConsumer for Means {
        fn events(&mut self, b: &crate::event::EventBatch, r: std::ops::Range<usize>) -> crate::Result<()> {
            self.state.events(b, r);
            Ok(())
        }
        fn frame(&mut self, _index: u64, t_us: i64) -> crate::Result<()> {
            self.state.frame(t_us)?;
            let rgb = self.state.rgb();
            let n = (rgb.len() / 3) as f64;
            let mut m = [0.0f64; 3];
            for px in rgb.chunks_exact(3) {
                for c in 0..3 {
                    m[c] += self.to_linear[px[c] as usize] as f64 / n;
                }
            }
            self.means.push(m);
            Ok(())
        }
    }
    let mut c = Means {
        state: super::LearnedState::new(&model, 1).unwrap(),
        means: Vec::new(),
        to_linear: std::array::from_fn(|i| srgb_to_linear(i as f32 / 255.0)),
    };
    let mut binner = Binner::new(TimeGrid::new(0, frame_us as f64).unwrap(), i64::MAX);
    binner.push(&events, &mut c).unwrap();
    binner.finish(Some(25 * frame_us), &mut c).unwrap();
    assert_eq!(c.means.len(), 26);
    let avg = |r: std::ops::RangeInclusive<usize>| {
        let n = r.clone().count() as f64;
        let mut m = [0.0; 3];
        for k in r {
            for (acc, v) in m.iter_mut().zip(c.means[k]) {
                *acc += v / n;
            }
        }
        m
    };
    (avg(13..=15), avg(19..=21))
}

/// Physics, not the code's own output: when the light on a still scene doubles, every pixel of
/// every channel steps up by ln 2 (ON events only), so the output must get brighter in R, G and B;
/// when it halves, darker in all three. On RGGB and on RGBW. (A red-only step, where only R pixels
/// fire, is not checked: the committed weights leave the frame's colour almost unchanged by it, R,
/// G and B all +0.3 %, a known shortfall in the model card.) The network outputs relative intensity and
/// how much of the step it keeps is learned, so only the direction is required (a 3 % margin, well
/// above the 8-bit rounding of a frame mean).
#[test]
fn a_brighter_light_gives_a_brighter_frame_and_a_dimmer_one_a_darker_frame() {
    for sensor in ["davis346-color", "sdavis192"] {
        let (before, after) = light_step(sensor, [2.0; 3]);
        for c in 0..3 {
            assert!(
                after[c] > before[c] * 1.03,
                "{sensor}, doubled light, channel {c}: {before:?} -> {after:?}"
            );
        }
        let (before, after) = light_step(sensor, [0.5; 3]);
        for c in 0..3 {
            assert!(
                after[c] < before[c] / 1.03,
                "{sensor}, halved light, channel {c}: {before:?} -> {after:?}"
            );
        }
    }
}

/// Each output pixel is its tile plane's value (channel 3 · p + c, p = x % 2 + 2 · (y % 2), at tile
/// (x / 2, y / 2)) as an 8-bit code, and its log brightness ln(Σ_k w_ck v_k + ε) of the codes' linear
/// values, on every row (the rows are cropped in parallel): checked against the network run alone.
#[test]
fn frames_are_the_tile_planes_cropped_to_the_sensor() {
    use super::voxel::VoxelGrid;
    use crate::sensor::srgb_to_linear;
    let (w, h) = (38usize, 22usize); // odd tiles per row and column, padding on both sides
    let s = crate::sensor::presets::preset("davis346-color")
        .unwrap()
        .with_size(w, h);
    let model = crate::reconstruct::ReconSensor::from_sensor(&s, crate::simulate::DEFAULT_LOG_EPS);
    let mut ev = crate::event::EventBatch::default();
    for i in 0..4000u32 {
        ev.t.push(i as i64 * 7);
        ev.x.push(((i * 37) % w as u32) as u16);
        ev.y.push(((i * 11 + i / 5) % h as u32) as u16);
        ev.p.push(i % 3 != 0);
    }
    let t1 = 4000 * 7;
    let mut state = super::LearnedState::new(&model, 2).unwrap();
    state.events(&ev, 0..ev.len());
    state.frame(t1).unwrap();
    let mut grid = VoxelGrid::new(&model).unwrap();
    grid.push(&ev, 0..ev.len());
    let (cols, rows) = grid.size();
    let mut net = Network::new(cols, rows, 1).unwrap();
    let tiles = net.step(grid.build(t1, t1)).unwrap().to_vec();
    let plane = cols * rows;
    for y in 0..h {
        for x in 0..w {
            let p = x % 2 + 2 * (y % 2);
            let ch = model.cfa.channel_at(x % 2, y % 2).index();
            let mut current = 0.0f64;
            for c in 0..3 {
                let v = tiles[(3 * p + c) * plane + (y / 2) * cols + x / 2];
                let code = (v.clamp(0.0, 1.0) as f64 * 255.0 + 0.5).floor() as u8;
                assert_eq!(state.rgb()[3 * (y * w + x) + c], code, "({x}, {y}) colour {c}");
                current += model.weights[ch][c] * srgb_to_linear(code as f32 / 255.0) as f64;
            }
            let want = (current + model.log_eps).ln();
            let got = state.log()[y * w + x] as f64;
            assert!((got - want).abs() < 1e-5, "({x}, {y}): {got} against {want}");
        }
    }
}
