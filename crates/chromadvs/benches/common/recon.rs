//! The events the reconstruction benches run on: the moving ColorChecker simulated on
//! davis346-color at 346 × 260. Shared by `#[path]` include, so it has no crate of its own.

#![allow(dead_code)]

use chromadvs::frames::stimulus::StimulusSource;
use chromadvs::frames::FrameSource;
use chromadvs::reconstruct::ReconSensor;
use chromadvs::sensor::presets::preset;
use chromadvs::simulate::{SimulationConfig, Simulator};
use chromadvs::EventBatch;

/// Sensor width and height, pixels.
pub const W: usize = 346;
pub const H: usize = 260;

/// The reconstruction model and the events of `duration_s` seconds of `stimulus:checker` rendered at
/// `fps` frames per second.
pub fn checker_events(duration_s: f64, fps: f64) -> (ReconSensor, EventBatch) {
    let sensor = preset("davis346-color").unwrap();
    let model = ReconSensor::from_sensor(&sensor, 1e-3);
    let mut sim = Simulator::new(sensor, SimulationConfig::default()).unwrap();
    let mut src = StimulusSource::new("checker", W, H, duration_s, fps).unwrap();
    let mut out = EventBatch::default();
    let mut aps = Vec::new();
    while let Some(f) = src.next_frame().unwrap() {
        sim.process_frame(&f, &mut out, &mut aps).unwrap();
    }
    sim.finish(&mut out);
    (model, out)
}
