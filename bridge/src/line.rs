//! The line protocol a microcontroller prints to the bridge (serial port or stdin).
//!
//! One reading a line, fields separated by spaces:
//!
//! ```text
//! S <t_ms> <count> [<count> ...]   cumulative counts, in the order of --sensors
//! K <t_ms> <key>                   a key: pass_start, pass_end, pause, resume, marker
//! R                                the counters were reset: a new boot epoch begins
//! # anything                       a comment, ignored (so are blank lines)
//! ```
//!
//! `t_ms` is the microcontroller's millisecond clock since it started (Arduino's
//! `millis()`); counts are unsigned 32-bit and may wrap. A meter sensor (a shaft encoder
//! on the metering drive, a flow meter) is one more named counter: its name goes in
//! `--sensors` where its count stands in the line, like a wheel sensor's. If `t_ms` ever goes backwards the
//! microcontroller restarted, which the bridge treats as `R`. The bridge answers rate
//! commands on the same port, one a line:
//!
//! ```text
//! C <applying 0|1> <rate> <flow_kg_min> <m|-> <n|-> [<applying 0|1>:<rate> ...]
//! ```
//!
//! The fields after `n` are there only for an implement with sections: one a section,
//! left to right in the driving direction, whether it meters and its rate (`1:180 0:0`).
//! A controller with one channel reads the first five fields and may ignore the rest.

use std::collections::BTreeMap;
use wheelgrid_core::units::Key;
use wheelgrid_core::wire::Command;

/// One reading from a source.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Reading {
    /// Cumulative counts by sensor name.
    Sample {
        /// The source's clock, ms.
        t_ms: u64,
        /// Counts by sensor.
        counts: BTreeMap<String, u32>,
    },
    /// A key press.
    Key {
        /// The source's clock, ms.
        t_ms: u64,
        /// Which key.
        key: Key,
    },
    /// The counters restarted at 0: a new boot epoch.
    Reset,
}

/// What is wrong with one line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("line {line}: {message}: '{text}'")]
pub struct LineError {
    /// 1-based line number.
    pub line: u64,
    /// What is wrong.
    pub message: String,
    /// The line (cut to 80 characters).
    pub text: String,
}

/// Reads lines, naming the counts by `sensors`.
#[derive(Debug, Clone)]
pub struct LineReader {
    sensors: Vec<String>,
    line: u64,
    last_t_ms: Option<u64>,
}

impl LineReader {
    /// A reader for counts of these sensors, in this order.
    pub fn new(sensors: Vec<String>) -> LineReader {
        LineReader {
            sensors,
            line: 0,
            last_t_ms: None,
        }
    }

    /// Reads one line: `Ok(None)` for comments and blank lines. A clock that went
    /// backwards gives a [`Reading::Reset`] before the reading.
    pub fn read(&mut self, text: &str) -> Result<Vec<Reading>, LineError> {
        self.line += 1;
        let fail = |message: String| LineError {
            line: self.line,
            message,
            text: text.chars().take(80).collect(),
        };
        let mut fields = text.split_whitespace();
        let Some(kind) = fields.next() else {
            return Ok(Vec::new());
        };
        if kind.starts_with('#') {
            return Ok(Vec::new());
        }
        let mut out = Vec::new();
        let mut clock = |fields: &mut std::str::SplitWhitespace<'_>,
                         out: &mut Vec<Reading>|
         -> Result<u64, LineError> {
            let t = fields.next().ok_or_else(|| fail("missing t_ms".into()))?;
            let t_ms: u64 = t
                .parse()
                .map_err(|_| fail(format!("t_ms '{t}' is not a whole number of milliseconds")))?;
            if self.last_t_ms.is_some_and(|last| t_ms < last) {
                out.push(Reading::Reset);
            }
            self.last_t_ms = Some(t_ms);
            Ok(t_ms)
        };
        match kind {
            "S" | "s" => {
                let t_ms = clock(&mut fields, &mut out)?;
                let values: Vec<&str> = fields.collect();
                if values.len() != self.sensors.len() {
                    return Err(fail(format!(
                        "expected {} counts ({}), got {}",
                        self.sensors.len(),
                        self.sensors.join(" "),
                        values.len()
                    )));
                }
                let mut counts = BTreeMap::new();
                for (name, value) in self.sensors.iter().zip(values) {
                    let count: u32 = value.parse().map_err(|_| {
                        fail(format!(
                            "count '{value}' of {name} is not a 32-bit unsigned number"
                        ))
                    })?;
                    counts.insert(name.clone(), count);
                }
                out.push(Reading::Sample { t_ms, counts });
            }
            "K" | "k" => {
                let t_ms = clock(&mut fields, &mut out)?;
                let name = fields
                    .next()
                    .ok_or_else(|| fail("missing the key".into()))?;
                let key = Key::from_name(name).ok_or_else(|| {
                    fail(format!(
                        "unknown key '{name}' (pass_start, pass_end, pause, resume or marker)"
                    ))
                })?;
                out.push(Reading::Key { t_ms, key });
            }
            "R" | "r" => {
                self.last_t_ms = None;
                out.push(Reading::Reset);
            }
            other => {
                return Err(fail(format!(
                    "unknown reading '{other}': S, K, R or # comment"
                )));
            }
        }
        Ok(out)
    }
}

/// A rate command as a line for a microcontroller.
pub fn command_line(c: &Command) -> String {
    let cell = |v: Option<u32>| v.map(|v| v.to_string()).unwrap_or_else(|| "-".into());
    let mut line = format!(
        "C {} {} {} {} {}",
        u8::from(c.applying),
        c.rate,
        c.flow_kg_min,
        cell(c.m),
        cell(c.n)
    );
    for section in &c.sections {
        line.push_str(&format!(" {}:{}", u8::from(section.applying), section.rate));
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;
    use wheelgrid_core::job::SectionState;

    fn reader() -> LineReader {
        LineReader::new(vec!["encoder".into(), "proximity".into()])
    }

    #[test]
    fn readings_parse_in_order() {
        let mut r = reader();
        assert_eq!(r.read("# a comment").expect("ok"), []);
        assert_eq!(r.read("").expect("ok"), []);
        let sample = r.read("S 100 360 30").expect("ok");
        assert_eq!(
            sample,
            [Reading::Sample {
                t_ms: 100,
                counts: [("encoder".into(), 360), ("proximity".into(), 30)].into()
            }]
        );
        assert_eq!(
            r.read("K 180 pass_start").expect("ok"),
            [Reading::Key {
                t_ms: 180,
                key: Key::PassStart
            }]
        );
        assert_eq!(r.read("R").expect("ok"), [Reading::Reset]);
        // After R the clock may start again from 0 without a second reset.
        assert_eq!(r.read("S 0 0 0").expect("ok").len(), 1);
    }

    #[test]
    fn a_meter_is_one_more_named_counter() {
        let mut r = LineReader::new(vec!["encoder".into(), "meter".into(), "proximity".into()]);
        assert_eq!(
            r.read("S 100 360 4294967295 30").expect("ok"),
            [Reading::Sample {
                t_ms: 100,
                counts: [
                    ("encoder".into(), 360),
                    ("meter".into(), u32::MAX),
                    ("proximity".into(), 30)
                ]
                .into()
            }]
        );
        let err = r.read("S 200 361 x 30").expect_err("not a count");
        assert!(err.message.contains("of meter"), "{}", err.message);
    }

    #[test]
    fn a_clock_going_backwards_is_a_reset() {
        let mut r = reader();
        r.read("S 5000 10 1").expect("ok");
        let out = r.read("S 20 0 0").expect("ok");
        assert_eq!(out[0], Reading::Reset);
        assert!(matches!(out[1], Reading::Sample { t_ms: 20, .. }));
    }

    #[test]
    fn bad_lines_say_which_and_why() {
        let mut r = reader();
        let cases = [
            ("S 100 1", "expected 2 counts"),
            ("S abc 1 2", "t_ms 'abc'"),
            ("S 100 1 -2", "count '-2' of proximity"),
            ("S 100 1 4294967296", "32-bit"),
            ("K 100 reverse", "unknown key 'reverse'"),
            ("X 1", "unknown reading 'X'"),
            ("K", "missing t_ms"),
        ];
        for (i, (line, fragment)) in cases.iter().enumerate() {
            let err = r.read(line).expect_err(line);
            assert_eq!(err.line, i as u64 + 1);
            assert!(err.message.contains(fragment), "{line}: {}", err.message);
        }
    }

    #[test]
    fn commands_become_lines() {
        let c = Command {
            seq: 4,
            job_id: 1,
            applying: true,
            m: Some(3),
            n: None,
            rate: 180.0,
            unit: "kg/ha".into(),
            speed_m_s: 2.5,
            flow_kg_min: 9.72,
            sections: Vec::new(),
        };
        assert_eq!(command_line(&c), "C 1 180 9.72 3 -");
        let section = |applying, rate| SectionState {
            m: Some(3),
            n: Some(1),
            rate,
            applying,
        };
        let sectioned = Command {
            sections: vec![
                section(true, 180.0),
                section(true, 160.5),
                section(false, 0.0),
            ],
            ..c
        };
        assert_eq!(
            command_line(&sectioned),
            "C 1 180 9.72 3 - 1:180 1:160.5 0:0"
        );
    }
}
