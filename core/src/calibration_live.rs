//! A calibration run recorded live: the bridge streams, the driver presses `marker` at
//! each pole.
//!
//! The run starts where the device was attached (pole 0, the start of the row); each
//! `marker` records the next pole with every sensor's raw distance since then. Like a
//! [`crate::job::Job`], a `LiveRun` is a pure function of the inputs fed to it, so the
//! server records only the log and computes the run from it.

use crate::calibration::{PoleReading, Run};
use crate::job::Input;
use crate::odometry::{Implement, Odometer};
use crate::units::Key;

/// A run being recorded.
#[derive(Debug, Clone)]
pub struct LiveRun {
    implement: Implement,
    odometer: Odometer,
    last_seq: Option<u64>,
    readings: Vec<PoleReading>,
}

impl LiveRun {
    /// A run of `implement`'s sensors, at pole 0.
    pub fn new(implement: Implement) -> LiveRun {
        LiveRun {
            implement,
            odometer: Odometer::new(),
            last_seq: None,
            readings: Vec::new(),
        }
    }

    /// Feeds one input; answers the pole a `marker` recorded.
    pub fn feed(&mut self, input: Input) -> Option<PoleReading> {
        let seq = match input {
            Input::Boot => {
                self.odometer.new_epoch();
                self.last_seq = Some(0);
                return None;
            }
            Input::Sample(s) => Some(s.seq),
            Input::Key(k) => k.seq,
        };
        if let Some(seq) = seq {
            if self.last_seq.is_some_and(|last| seq <= last) {
                return None;
            }
            self.last_seq = Some(seq);
        }
        match input {
            Input::Sample(s) => {
                self.odometer.read(&self.implement, &s.counts, s.t_ms);
                None
            }
            Input::Key(k) if k.key == Key::Marker => {
                let raw_m = self
                    .implement
                    .wheel_ids()
                    .map(|id| {
                        (
                            self.implement.sensor(id).name.clone(),
                            self.odometer.raw_m(&self.implement, id),
                        )
                    })
                    .collect();
                let reading = PoleReading {
                    pole: self.readings.len() as u32 + 1,
                    raw_m,
                };
                self.readings.push(reading.clone());
                Some(reading)
            }
            _ => None,
        }
    }

    /// The poles recorded so far.
    pub fn readings(&self) -> &[PoleReading] {
        &self.readings
    }

    /// The run so far.
    pub fn run(&self) -> Run {
        Run {
            readings: self.readings.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::{KeyPress, Sample};
    use crate::odometry::{ImplementSpec, SensorCounts};

    #[test]
    fn each_marker_records_the_next_pole_with_raw_distances_since_the_start() {
        let implement = Implement::new(&ImplementSpec::study()).expect("valid implement");
        let rev = std::f64::consts::PI * 0.62;
        let mut run = LiveRun::new(implement);
        let sample = |seq, t_ms, enc, prox| {
            Input::Sample(Sample {
                seq,
                t_ms,
                counts: SensorCounts::from_slice(&[enc, prox]),
            })
        };
        let marker = |seq| {
            Input::Key(KeyPress {
                seq: Some(seq),
                t_ms: 0,
                key: Key::Marker,
            })
        };
        assert_eq!(run.feed(sample(1, 0, 1000, 500)), None);
        run.feed(sample(2, 10_000, 1000 + 3600, 500 + 300));
        let pole = run.feed(marker(3)).expect("a pole");
        assert_eq!(pole.pole, 1);
        assert!((pole.raw_m["encoder"] - 10.0 * rev).abs() < 1e-9);
        assert!((pole.raw_m["proximity"] - 10.0 * rev).abs() < 1e-9);
        // A repeated marker (the same seq resent) is not a second pole.
        assert_eq!(run.feed(marker(3)), None);
        run.feed(sample(4, 20_000, 1000 + 7200, 500 + 600));
        assert_eq!(run.feed(marker(5)).map(|p| p.pole), Some(2));
        assert_eq!(run.run().readings.len(), 2);
    }
}
