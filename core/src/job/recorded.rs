//! A job's inputs as a job frame carries them to a bridge: each with what the controller
//! got, delta-coded against the one before, so ten hours of samples at 10 Hz fit a
//! frame of about a megabyte once compressed.
//!
//! The bridge feeds them to a new [`super::Job`] in order and then its own messages
//! after them, and so holds the very job the server holds: the same inputs in the same
//! order, the same controls, the same late keys placed back at the same moments.

use super::control::{Commanded, Control};
use super::{Input, KeyPress, Sample};
use crate::odometry::{MAX_SENSORS, SensorCounts};
use crate::units::{Key, PulseCount};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// One input as the job was fed it, and what the controller got as a result of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Recorded {
    /// The input.
    pub input: Input,
    /// What the controller got.
    pub control: Control,
}

/// One row of the compact form. A field left out is 0 or as in the row before.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// 1: a boot epoch began.
    #[serde(default, skip_serializing_if = "is_zero")]
    b: u8,
    /// The seq, less the last seq before it (a key pressed in the office has none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    s: Option<i64>,
    /// The bridge's clock, less the clock of the input before.
    #[serde(default, skip_serializing_if = "is_zero_i64")]
    t: i64,
    /// A sample's counts, each less the sensor's count before (`null`: not in it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    c: Option<Vec<Option<u32>>>,
    /// A key.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    k: Option<Key>,
    /// What the controller got, when it is not as for the row before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    x: Option<Ctl>,
}

fn is_zero(v: &u8) -> bool {
    *v == 0
}

fn is_zero_i64(v: &i64) -> bool {
    *v == 0
}

/// [`Control`] in a row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
enum Ctl {
    /// Followed.
    F,
    /// Held.
    H,
    /// Reported, and whether it is checked.
    R {
        /// The report.
        c: Commanded,
        /// Checked.
        k: bool,
    },
}

/// The running values rows are coded against.
#[derive(Debug, Default)]
struct Coder {
    seq: u64,
    t_ms: u64,
    counts: [u32; MAX_SENSORS],
    control: Control,
}

/// The rows of `inputs`, in order.
pub fn encode(inputs: &[Recorded]) -> Vec<Row> {
    let mut at = Coder::default();
    inputs
        .iter()
        .map(|r| {
            let mut row = Row::default();
            match r.input {
                Input::Boot => row.b = 1,
                Input::Sample(s) => {
                    row.s = Some(s.seq.wrapping_sub(at.seq) as i64);
                    at.seq = s.seq;
                    row.t = s.t_ms.wrapping_sub(at.t_ms) as i64;
                    at.t_ms = s.t_ms;
                    let mut counts: Vec<Option<u32>> = s
                        .counts
                        .0
                        .iter()
                        .zip(&mut at.counts)
                        .map(|(count, before)| {
                            count.map(|c| {
                                let delta = c.since(PulseCount(*before));
                                *before = c.0;
                                delta
                            })
                        })
                        .collect();
                    while counts.last() == Some(&None) {
                        counts.pop();
                    }
                    row.c = Some(counts);
                }
                Input::Key(k) => {
                    if let Some(seq) = k.seq {
                        row.s = Some(seq.wrapping_sub(at.seq) as i64);
                        at.seq = seq;
                    }
                    row.t = k.t_ms.wrapping_sub(at.t_ms) as i64;
                    at.t_ms = k.t_ms;
                    row.k = Some(k.key);
                }
            }
            if r.control != at.control {
                row.x = Some(match &r.control {
                    Control::Followed => Ctl::F,
                    Control::Held => Ctl::H,
                    Control::Reported { commanded, check } => Ctl::R {
                        c: (**commanded).clone(),
                        k: *check,
                    },
                });
                at.control = r.control.clone();
            }
            if matches!(r.input, Input::Boot) {
                at.seq = 0;
                at.t_ms = 0;
                at.counts = [0; MAX_SENSORS];
            }
            row
        })
        .collect()
}

/// The inputs `rows` code, or what is wrong with the first row that codes none.
pub fn decode(rows: &[Row]) -> Result<Vec<Recorded>, String> {
    let mut at = Coder::default();
    let mut out = Vec::with_capacity(rows.len());
    for (i, row) in rows.iter().enumerate() {
        if let Some(x) = &row.x {
            at.control = match x {
                Ctl::F => Control::Followed,
                Ctl::H => Control::Held,
                Ctl::R { c, k } => {
                    if !c.is_finite() {
                        return Err(format!("input {i}: a reported rate that is not finite"));
                    }
                    Control::Reported {
                        commanded: Arc::new(c.clone()),
                        check: *k,
                    }
                }
            };
        }
        let seq = |at: &mut Coder| {
            row.s.map(|d| {
                at.seq = at.seq.wrapping_add(d as u64);
                at.seq
            })
        };
        let input = if row.b == 1 {
            at.seq = 0;
            at.t_ms = 0;
            at.counts = [0; MAX_SENSORS];
            Input::Boot
        } else if let Some(counts) = &row.c {
            if counts.len() > MAX_SENSORS {
                return Err(format!("input {i}: more than {MAX_SENSORS} counts"));
            }
            let seq = seq(&mut at).ok_or_else(|| format!("input {i}: a sample without a seq"))?;
            at.t_ms = at.t_ms.wrapping_add(row.t as u64);
            let mut sensor_counts = SensorCounts::default();
            for ((slot, before), delta) in
                sensor_counts.0.iter_mut().zip(&mut at.counts).zip(counts)
            {
                if let Some(delta) = delta {
                    *before = before.wrapping_add(*delta);
                    *slot = Some(PulseCount(*before));
                }
            }
            Input::Sample(Sample {
                seq,
                t_ms: at.t_ms,
                counts: sensor_counts,
            })
        } else if let Some(key) = row.k {
            let seq = seq(&mut at);
            at.t_ms = at.t_ms.wrapping_add(row.t as u64);
            Input::Key(KeyPress {
                seq,
                t_ms: at.t_ms,
                key,
            })
        } else {
            return Err(format!("input {i}: neither a boot, a sample nor a key"));
        };
        out.push(Recorded {
            input,
            control: at.control.clone(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::SectionState;

    #[test]
    fn inputs_and_controls_come_back_as_they_went() {
        let reported = Arc::new(Commanded {
            applying: true,
            m: Some(3),
            n: Some(1),
            rate: 180.25,
            sections: vec![SectionState {
                m: Some(3),
                n: Some(1),
                rate: 0.1 + 0.2,
                applying: true,
            }],
        });
        let sample = |seq, t_ms, counts: &[u32]| {
            Input::Sample(Sample {
                seq,
                t_ms,
                counts: SensorCounts::from_slice(counts),
            })
        };
        let inputs = vec![
            Recorded {
                input: sample(41, 4_100, &[u32::MAX - 3, 7]),
                control: Control::Followed,
            },
            Recorded {
                input: sample(42, 4_200, &[2, 9]),
                control: Control::Held,
            },
            Recorded {
                input: Input::Key(KeyPress {
                    seq: Some(43),
                    t_ms: 1_000,
                    key: Key::PassEnd,
                }),
                control: Control::Reported {
                    commanded: reported.clone(),
                    check: true,
                },
            },
            Recorded {
                input: Input::Key(KeyPress {
                    seq: None,
                    t_ms: 4_300,
                    key: Key::Marker,
                }),
                control: Control::Reported {
                    commanded: reported,
                    check: true,
                },
            },
            Recorded {
                input: Input::Boot,
                control: Control::Followed,
            },
            Recorded {
                input: sample(1, 100, &[5]),
                control: Control::Followed,
            },
        ];
        let rows = encode(&inputs);
        let text = serde_json::to_string(&rows).expect("json");
        let back: Vec<Row> = serde_json::from_str(&text).expect("rows");
        assert_eq!(decode(&back).expect("decode"), inputs);
        assert!(text.len() < 400, "{text}");
    }

    #[test]
    fn a_row_that_codes_nothing_is_named() {
        let rows: Vec<Row> =
            serde_json::from_str(r#"[{"s":1,"t":100,"c":[1]},{"t":5}]"#).expect("rows");
        assert_eq!(
            decode(&rows).expect_err("bad"),
            "input 1: neither a boot, a sample nor a key"
        );
    }
}
