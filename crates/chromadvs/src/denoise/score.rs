//! A filter measured against truth: with the simulator's per-event labels
//! ([`crate::io::labels`]), the events of each class it kept and removed.

use crate::io::labels::EventLabel;

/// Events of one label class.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ClassScore {
    /// The class.
    pub label: &'static str,
    /// Events of the class in the input.
    pub events: u64,
    /// Of them, kept.
    pub kept: u64,
}

/// Kept and removed events per class.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LabelScore {
    /// Per class, in [`EventLabel`] order.
    pub classes: Vec<ClassScore>,
    /// Fraction of the signal events kept (None without signal events).
    pub signal_kept_fraction: Option<f64>,
    /// Fraction of the noise events (shot, leak, hot) removed (None without noise events).
    pub noise_removed_fraction: Option<f64>,
}

impl Default for LabelScore {
    fn default() -> Self {
        LabelScore {
            classes: EventLabel::ALL
                .iter()
                .map(|l| ClassScore {
                    label: l.name(),
                    ..Default::default()
                })
                .collect(),
            signal_kept_fraction: None,
            noise_removed_fraction: None,
        }
    }
}

impl LabelScore {
    /// Adds events with `labels` (valid [`EventLabel`] bytes) and their `keep` decisions.
    pub fn add(&mut self, labels: &[u8], keep: &[bool]) {
        let mut total = [0u64; 4];
        let mut kept = [0u64; 4];
        for (&l, &k) in labels.iter().zip(keep) {
            total[l as usize & 3] += 1;
            kept[l as usize & 3] += k as u64;
        }
        for (c, (t, k)) in self.classes.iter_mut().zip(total.iter().zip(&kept)) {
            c.events += t;
            c.kept += k;
        }
        let s = &self.classes[0];
        self.signal_kept_fraction = (s.events > 0).then(|| s.kept as f64 / s.events as f64);
        let (n, nk) = self.classes[1..]
            .iter()
            .fold((0, 0), |(a, b), c| (a + c.events, b + c.kept));
        self.noise_removed_fraction = (n > 0).then(|| 1.0 - nk as f64 / n as f64);
    }

    /// One line for the terminal.
    pub fn to_text(&self) -> String {
        let pct = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.2} %", 100.0 * v));
        let mut s = format!(
            "against the labels: signal kept {}, noise removed {}",
            pct(self.signal_kept_fraction),
            pct(self.noise_removed_fraction)
        );
        for c in &self.classes[1..] {
            if c.events > 0 {
                s.push_str(&format!("; {} {} of {} removed", c.label, c.events - c.kept, c.events));
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractions_per_class() {
        let mut s = LabelScore::default();
        s.add(
            &[0, 0, 0, 0, 1, 2, 3, 3],
            &[true, true, true, false, false, true, false, false],
        );
        assert_eq!(s.signal_kept_fraction, Some(0.75));
        assert_eq!(s.noise_removed_fraction, Some(0.75));
        assert_eq!(s.classes[3].events, 2);
        assert_eq!(s.classes[2].kept, 1);
        assert!(s.to_text().contains("hot pixel 2 of 2 removed"));
    }
}
