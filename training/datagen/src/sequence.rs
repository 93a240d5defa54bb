//! One training sequence: a random moving scene, a random sensor (RGGB or RGBW, thresholds and
//! non-idealities drawn per sequence), simulated by chromadvs, then cut into the network's voxel
//! grids at the output frame times by the same binning and voxel code the reconstruction uses.

use crate::rng::Rng;
use crate::scene::{from_image, procedural, Layer, Motion, Scene, Shape, Texture};
use chromadvs::event::EventBatch;
use chromadvs::frames::{Frame, Pixels};
use chromadvs::reconstruct::binning::{Binner, EventConsumer, TimeGrid};
use chromadvs::reconstruct::learned::voxel::{VoxelGrid, INPUT_CHANNELS};
use chromadvs::reconstruct::ReconSensor;
use chromadvs::sensor::presets::preset;
use chromadvs::sensor::PixelParams;
use chromadvs::simulate::{SimulationConfig, Simulator, DEFAULT_LOG_EPS};
use std::ops::Range;

/// Source images: (texture, grey).
pub type Pool = Vec<(Texture, bool)>;

/// What a sequence is made of, recorded beside it.
#[derive(Debug, serde::Serialize)]
pub struct Meta {
    pub sensor: String,
    pub realism: String,
    pub theta_on: f64,
    pub theta_off: f64,
    pub pixel: String,
    pub frame_us: i64,
    pub substeps: usize,
    pub speed_px_per_frame: f64,
    pub layers: usize,
    pub events: usize,
}

/// A finished sequence: voxels (T, C, rows, cols) as f32, frames (T, H, W, 3) as sRGB bytes.
pub struct Sequence {
    pub voxels: Vec<f32>,
    pub voxel_shape: [usize; 4],
    pub frames: Vec<u8>,
    pub meta: Meta,
}

fn texture(rng: &mut Rng, pool: &Pool, w: usize, h: usize, natural: f64) -> Texture {
    if !pool.is_empty() && rng.chance(natural) {
        let (src, grey) = &pool[rng.below(pool.len())];
        from_image(rng, src, *grey, w, h)
    } else {
        procedural(rng, w, h)
    }
}

fn scene(rng: &mut Rng, pool: &Pool, w: usize, h: usize, speed: f64) -> Scene {
    // The background is larger than the view so that motion keeps it mostly in view.
    let (bw, bh) = (w * 2, h * 2);
    let still_camera = rng.chance(0.25);
    let mut layers = vec![Layer {
        texture: texture(rng, pool, bw, bh, 0.7),
        shape: Shape::Full,
        motion: if still_camera {
            Motion::still()
        } else {
            Motion::random(rng, speed)
        },
        offset: [0.0, 0.0],
    }];
    let objects = rng.pick(&[1.0, 2.0, 1.5, 1.0]);
    for _ in 0..objects {
        let size = rng.range(0.2, 0.8) * w.min(h) as f64;
        let side = (size * 1.3) as usize + 4;
        let own_speed = speed * rng.range(0.5, 1.5);
        layers.push(Layer {
            texture: texture(rng, pool, side, side, 0.6),
            shape: Shape::random(rng, size),
            motion: Motion::random(rng, own_speed),
            offset: [rng.range(-0.4, 0.4) * w as f64, rng.range(-0.4, 0.4) * h as f64],
        });
    }
    let flicker = rng.chance(0.2);
    Scene {
        layers,
        light: [
            rng.log_range(0.35, 1.3),
            if flicker { rng.range(0.0, 0.15) } else { 0.0 },
            rng.range(0.05, 0.5),
            rng.range(0.0, 6.3),
            if rng.chance(0.2) { rng.normal() * 0.01 } else { 0.0 },
        ],
    }
}

/// Pixel parameters: the ideal model, `--realism typical`, or every non-ideality drawn at random.
fn pixels(rng: &mut Rng, base: &PixelParams) -> (PixelParams, &'static str) {
    let mut p = base.clone();
    if rng.chance(0.55) {
        p.theta_on = rng.range(0.12, 0.4);
        p.theta_off = (p.theta_on * rng.log_range(0.75, 1.33)).clamp(0.1, 0.5);
    }
    match rng.pick(&[0.3, 0.35, 0.35]) {
        0 => (p, "ideal"),
        1 => (p.with_typical_realism(), "typical"),
        _ => {
            let s = rng.range(0.0, 0.07);
            p.sigma_theta_on = s;
            p.sigma_theta_off = s * rng.range(0.7, 1.3);
            p.refractory_us = if rng.chance(0.8) { rng.range(0.0, 500.0) } else { 0.0 };
            p.cutoff_hz = if rng.chance(0.7) {
                rng.log_range(30.0, 1500.0)
            } else {
                0.0
            };
            p.leak_hz = rng.range(0.0, 0.5);
            p.leak_spread_decades = rng.range(0.0, 0.3);
            p.shot_hz = if rng.chance(0.8) { rng.log_range(0.05, 6.0) } else { 0.0 };
            p.hot_pixel_fraction = rng.range(0.0, 6e-4);
            p.hot_pixel_hz = rng.log_range(10.0, 300.0);
            (p, "random")
        }
    }
}

/// Collects each frame window's voxels through the reconstruction's own binning.
struct Collector {
    voxel: VoxelGrid,
    out: Vec<f32>,
    prev_us: i64,
}

impl EventConsumer for Collector {
    fn events(&mut self, b: &EventBatch, r: Range<usize>) -> chromadvs::Result<()> {
        self.voxel.push(b, r);
        Ok(())
    }

    fn frame(&mut self, index: u64, t_us: i64) -> chromadvs::Result<()> {
        let t0 = if index == 0 { t_us } else { self.prev_us };
        self.out.extend_from_slice(self.voxel.build(t0, t_us));
        self.prev_us = t_us;
        Ok(())
    }
}

/// Makes sequence `index` of the run with `seed`: `frames` output frames of `w` × `h`.
pub fn make(seed: u64, index: u64, pool: &Pool, w: usize, h: usize, frames: usize) -> chromadvs::Result<Sequence> {
    let mut rng = Rng::new(seed, index);
    let rgbw = rng.chance(0.35);
    let mut sensor = preset(if rgbw { "sdavis192" } else { "davis346-color" })?.with_size(w, h);
    let (pixel, realism) = pixels(&mut rng, &sensor.pixel);
    sensor.pixel = pixel;
    // Output frame period: video rates mostly, some fast and slow bins; simulated frames per
    // output frame: 1 as for a video at its own rate, or finer.
    let frame_us = [33_333i64, 40_000, 20_000, 10_000, 50_000, 2_000][rng.pick(&[0.35, 0.25, 0.15, 0.1, 0.1, 0.05])];
    let substeps = [1usize, 2, 4][rng.pick(&[0.6, 0.2, 0.2])];
    let speed = if rng.chance(0.1) {
        rng.range(0.0, 0.3)
    } else {
        rng.log_range(0.3, 8.0)
    };
    let scene = scene(&mut rng, pool, w, h, speed);

    let config = SimulationConfig {
        log_eps: DEFAULT_LOG_EPS,
        seed: rng.bits(),
        ..SimulationConfig::default()
    };
    let model = ReconSensor::from_sensor(&sensor, config.log_eps);
    let meta_pixel = format!("{:?}", sensor.pixel);
    let (theta_on, theta_off) = (sensor.pixel.theta_on, sensor.pixel.theta_off);
    let mut sim = Simulator::new(sensor, config)?;
    let mut events = EventBatch::default();
    let mut aps = Vec::new();
    let mut truth = Vec::with_capacity(frames * w * h * 3);
    for k in 0..frames {
        let steps = if k == 0 { 1 } else { substeps };
        for s in (0..steps).rev() {
            let tau = k as f64 - s as f64 / substeps as f64;
            let rgb = scene.render(tau, w, h);
            if s == 0 {
                truth.extend_from_slice(&rgb);
            }
            let frame = Frame {
                t_s: (tau * frame_us as f64).round() * 1e-6,
                width: w,
                height: h,
                pixels: Pixels::Rgb8(rgb),
            };
            sim.process_frame(&frame, &mut events, &mut aps)?;
        }
    }
    sim.finish(&mut events);

    let mut collector = Collector {
        voxel: VoxelGrid::new(&model)?,
        out: Vec::new(),
        prev_us: 0,
    };
    let (cols, rows) = collector.voxel.size();
    let grid = TimeGrid::new(0, frame_us as f64)?;
    let last_us = (frames as i64 - 1) * frame_us;
    let mut binner = Binner::new(grid, last_us + 1);
    binner.push(&events, &mut collector)?;
    binner.finish(Some(last_us), &mut collector)?;
    // Whatever the binning does with an event exactly at the last frame time, the first `frames`
    // windows are the ones wanted.
    let per = INPUT_CHANNELS * cols * rows;
    let made = collector.out.len() / per;
    collector.out.truncate(frames * per);
    if made < frames {
        return Err(chromadvs::Error::param(
            "datagen",
            format!("sequence {index}: {made} voxel frames for {frames} output frames"),
        ));
    }
    Ok(Sequence {
        voxels: collector.out,
        voxel_shape: [frames, INPUT_CHANNELS, rows, cols],
        frames: truth,
        meta: Meta {
            sensor: if rgbw { "sdavis192" } else { "davis346-color" }.into(),
            realism: realism.into(),
            theta_on,
            theta_off,
            pixel: meta_pixel,
            frame_us,
            substeps,
            speed_px_per_frame: speed,
            layers: scene.layers.len(),
            events: events.len(),
        },
    })
}
