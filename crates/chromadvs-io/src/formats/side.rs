//! What an event file holds beside DVS events and frames: IMU samples and triggers (external signal
//! edges, timestamp resets). Readers that decode them hand them out through
//! [`super::EventSource::take_imu`] and [`super::EventSource::take_triggers`] when
//! [`super::SourceOptions::side_streams`] asks for them (otherwise they are only counted, so memory stays
//! bounded); writers whose format has room accept them ([`super::EventSink::write_imu`],
//! [`super::EventSink::write_triggers`]). `convert` carries them where the output has room and reports
//! what it dropped.
//!
//! Units and codes are those of DV's AEDAT 4 types (`IMU`, `Trigger`), the richest of the formats.

/// One IMU sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    /// Time, µs.
    pub t_us: i64,
    /// Temperature, °C.
    pub temperature_c: f32,
    /// Acceleration along x, y, z, g.
    pub accel_g: [f32; 3],
    /// Angular velocity about x, y, z, degrees per second.
    pub gyro_dps: [f32; 3],
    /// Magnetic field along x, y, z, µT (0 where the sensor has no magnetometer).
    pub mag_ut: [f32; 3],
}

/// One trigger.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Trigger {
    /// Time, µs.
    pub t_us: i64,
    /// DV's `TriggerType`: 0 timestamp reset, 1 / 2 external signal rising / falling edge, 3 external
    /// pulse, 4 / 5 external generator rising / falling edge, 6 / 7 APS frame start / end, 8 / 9 APS
    /// exposure start / end.
    pub kind: i8,
}
