//! Fig. 3 of the paper: a sensor's external quantum efficiency per CFA channel against wavelength.

use super::plot::{LinePlot, Series, SeriesStyle};
use crate::sensor::{Channel, Sensor};

/// Display colour of a channel's curve (W is drawn dark grey).
pub fn channel_color(ch: Channel) -> (u8, u8, u8) {
    match ch {
        Channel::R => (220, 30, 30),
        Channel::G => (20, 160, 40),
        Channel::B => (30, 60, 220),
        Channel::W => (60, 60, 60),
    }
}

/// The QE curves of every channel of `sensor`'s CFA, in percent, over the tabulated wavelengths.
pub fn qe_plot(sensor: &Sensor) -> LinePlot {
    let mut p = LinePlot::new(
        &format!("{}: spectral quantum efficiency per channel", sensor.name),
        "wavelength (nm)",
        "external QE (%)",
    );
    let nm = sensor.qe.wavelengths_nm();
    for ch in sensor.cfa.channels() {
        if let Some(qe) = sensor.qe.samples(ch) {
            p.series.push(Series {
                name: format!("{}", ch.letter()),
                color: channel_color(ch),
                style: SeriesStyle::Line,
                points: nm.iter().zip(qe).map(|(&l, &q)| (l, 100.0 * q)).collect(),
            });
        }
    }
    p.x_range = Some((nm[0], nm[nm.len() - 1]));
    let top = p
        .series
        .iter()
        .flat_map(|s| s.points.iter().map(|q| q.1))
        .fold(0.0, f64::max);
    p.y_range = Some((0.0, (top * 1.1).max(1.0)));
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sensor::presets::preset;

    #[test]
    fn sdavis192_plot_has_four_channels_peaking_at_18_percent() {
        let p = qe_plot(&preset("sdavis192").unwrap());
        assert_eq!(p.series.len(), 4);
        let w = p.series.iter().find(|s| s.name == "W").unwrap();
        let (nm, peak) = w
            .points
            .iter()
            .cloned()
            .fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        assert!(
            (peak - 18.0).abs() < 1.0 && (550.0..=650.0).contains(&nm),
            "W peak {peak} % at {nm} nm"
        );
        assert!(p.to_svg().unwrap().contains("wavelength (nm)"));
    }
}
