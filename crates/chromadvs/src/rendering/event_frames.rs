//! Event frames: events accumulated over a window of time or a number of events, drawn as the paper's DVS 2D
//! histogram (ON white, OFF black, no event grey), as colour events (an ON event in its CFA channel's colour,
//! every OFF event black), or as a time surface (exponential decay since each pixel's last event).

use crate::error::{Error, Result};
use crate::sensor::{Cfa, Channel};

/// How events become a picture.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RenderMode {
    /// Net polarity per pixel over the window: more ON than OFF white, more OFF black, else grey.
    Histogram,
    /// Like the histogram, but a net-ON pixel takes its CFA channel's colour (W white).
    Color,
    /// exp(−Δt/τ) since the pixel's last event, brighter for ON and darker for OFF, on grey.
    TimeSurface,
}

impl RenderMode {
    /// Parses `histogram`, `color` (or `colour`) and `time-surface`.
    pub fn parse(s: &str) -> Result<RenderMode> {
        match s.to_ascii_lowercase().as_str() {
            "histogram" => Ok(RenderMode::Histogram),
            "color" | "colour" => Ok(RenderMode::Color),
            "time-surface" | "timesurface" => Ok(RenderMode::TimeSurface),
            _ => Err(Error::param(
                "--mode",
                format!("'{s}' (use histogram, color or time-surface)"),
            )),
        }
    }
}

/// Display colour of an ON event of each channel.
pub fn on_color(ch: Channel) -> [u8; 3] {
    match ch {
        Channel::R => [255, 40, 40],
        Channel::G => [40, 220, 40],
        Channel::B => [60, 90, 255],
        Channel::W => [255, 255, 255],
    }
}

/// The background of every mode: mid grey, "no event".
pub const GREY: u8 = 128;

/// Per-pixel state of one window (counts) and of the whole stream (last event time and polarity).
#[derive(Clone, Debug)]
pub struct EventFrame {
    width: usize,
    height: usize,
    cfa: Cfa,
    /// ON events per pixel in the current window.
    pub on: Vec<u32>,
    /// OFF events per pixel in the current window.
    pub off: Vec<u32>,
    last_t: Vec<i64>,
    last_on: Vec<bool>,
}

impl EventFrame {
    /// An empty frame for a sensor.
    pub fn new(width: usize, height: usize, cfa: Cfa) -> EventFrame {
        let n = width * height;
        EventFrame {
            width,
            height,
            cfa,
            on: vec![0; n],
            off: vec![0; n],
            last_t: vec![i64::MIN; n],
            last_on: vec![false; n],
        }
    }

    /// Adds one event (on the sensor; callers' sources guarantee it).
    #[inline]
    pub fn add(&mut self, t: i64, x: u16, y: u16, on: bool) {
        let i = y as usize * self.width + x as usize;
        if on {
            self.on[i] += 1;
        } else {
            self.off[i] += 1;
        }
        self.last_t[i] = t;
        self.last_on[i] = on;
    }

    /// Starts a new window: counts back to zero (the time surface keeps its memory).
    pub fn clear_counts(&mut self) {
        self.on.iter_mut().for_each(|c| *c = 0);
        self.off.iter_mut().for_each(|c| *c = 0);
    }

    /// Draws the frame as interleaved 8-bit RGB. `t_us` is the end of the window and `tau_us` the
    /// time-surface decay constant, µs.
    pub fn rgb(&self, mode: RenderMode, t_us: i64, tau_us: f64) -> Vec<u8> {
        let mut out = vec![GREY; self.width * self.height * 3];
        for y in 0..self.height {
            for x in 0..self.width {
                let i = y * self.width + x;
                let px = &mut out[i * 3..i * 3 + 3];
                match mode {
                    RenderMode::Histogram | RenderMode::Color => {
                        let (on, off) = (self.on[i], self.off[i]);
                        if on > off {
                            px.copy_from_slice(&match mode {
                                RenderMode::Color => on_color(self.cfa.channel_at(x, y)),
                                _ => [255, 255, 255],
                            });
                        } else if off > on {
                            px.copy_from_slice(&[0, 0, 0]);
                        }
                    }
                    RenderMode::TimeSurface => {
                        if self.last_t[i] != i64::MIN {
                            let age = (t_us - self.last_t[i]).max(0) as f64;
                            let a = (-age / tau_us).exp();
                            let v = if self.last_on[i] {
                                128.0 + 127.0 * a
                            } else {
                                128.0 - 128.0 * a
                            };
                            px.fill(v.round().clamp(0.0, 255.0) as u8);
                        }
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_and_colour_follow_the_paper() {
        let cfa = Cfa::parse("RG/BW").unwrap();
        let mut f = EventFrame::new(2, 2, cfa);
        f.add(10, 0, 0, true); // R pixel, ON
        f.add(11, 1, 0, false); // G pixel, OFF
        f.add(12, 1, 1, true); // W pixel, ON then OFF: net zero
        f.add(13, 1, 1, false);
        let h = f.rgb(RenderMode::Histogram, 20, 1.0);
        assert_eq!(&h[0..3], &[255, 255, 255]);
        assert_eq!(&h[3..6], &[0, 0, 0]);
        assert_eq!(&h[6..9], &[GREY; 3], "no event is grey");
        assert_eq!(&h[9..12], &[GREY; 3], "balanced ON and OFF is grey");
        let c = f.rgb(RenderMode::Color, 20, 1.0);
        assert_eq!(&c[0..3], &on_color(Channel::R));
        assert_eq!(&c[3..6], &[0, 0, 0], "every OFF event is black");
        f.clear_counts();
        assert!(f.on.iter().chain(f.off.iter()).all(|&c| c == 0));
    }

    #[test]
    fn time_surface_decays_exponentially() {
        let mut f = EventFrame::new(2, 1, Cfa::mono());
        f.add(0, 0, 0, true);
        f.add(0, 1, 0, false);
        let tau = 1000.0;
        let now = f.rgb(RenderMode::TimeSurface, 0, tau);
        assert_eq!((now[0], now[3]), (255, 0));
        let later = f.rgb(RenderMode::TimeSurface, 1000, tau);
        let expect_on = (128.0 + 127.0 * (-1.0f64).exp()).round() as u8;
        let expect_off = (128.0 - 128.0 * (-1.0f64).exp()).round() as u8;
        assert_eq!((later[0], later[3]), (expect_on, expect_off));
    }
}
