//! Small domain types where a mix-up is possible.
//!
//! Distances stay `f64` metres with the unit in every name (`_m`, `_m_s`): they are
//! added, scaled and compared everywhere, and a newtype would only add noise. What does get
//! a type is what is easy to confuse: a wrapping pulse count is not a number of pulses, a
//! cell is two 1-based indices in a fixed order, and a direction is not a boolean.

use serde::{Deserialize, Serialize};
use std::fmt;

/// A cumulative pulse count as a bridge reports it: unsigned 32-bit, wrapping to 0 after
/// `u32::MAX` (docs/bridge-protocol.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct PulseCount(pub u32);

impl PulseCount {
    /// Pulses counted from `earlier` to `self`, modulo 2^32: a counter that wrapped is no
    /// jump. (A counter that went backwards shows as a huge count, which the plausibility
    /// rule then rejects.)
    pub fn since(self, earlier: PulseCount) -> u32 {
        self.0.wrapping_sub(earlier.0)
    }
}

/// A grid cell: `m` counts along the rows from the start edge, `n` across from the origin,
/// both from 1 (docs/method.md section 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct CellIndex {
    /// Along the rows, `1..=cells_along`.
    pub m: u32,
    /// Across the rows, `1..=cells_across`.
    pub n: u32,
}

impl fmt::Display for CellIndex {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}, {})", self.m, self.n)
    }
}

/// The direction of a pass: forward is away from the start edge (`F = 1`), reverse is back
/// towards it (`F = 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Away from the start edge.
    Forward,
    /// Towards the start edge.
    Reverse,
}

impl Direction {
    /// The other direction: each turn at the headland flips it.
    pub fn flipped(self) -> Direction {
        match self {
            Direction::Forward => Direction::Reverse,
            Direction::Reverse => Direction::Forward,
        }
    }

    /// The direction of pass `pass` (from 0) of a job whose first pass ran `start`: each
    /// turn at the headland flips it, so every other pass runs as the first.
    pub fn of_pass(start: Direction, pass: u32) -> Direction {
        if pass.is_multiple_of(2) {
            start
        } else {
            start.flipped()
        }
    }

    /// The name used on the wire and in the API.
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Forward => "forward",
            Direction::Reverse => "reverse",
        }
    }
}

/// A key the driver presses (docs/method.md section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[serde(rename_all = "snake_case")]
pub enum Key {
    /// The next pass begins here: distance restarts from 0 and application resumes.
    PassStart,
    /// The headland is reached: application stops, the pass count rises, direction flips.
    PassEnd,
    /// Application stops within a pass; distance keeps counting.
    Pause,
    /// Application restarts after a pause.
    Resume,
    /// The implement is level with a marker pole.
    Marker,
}

impl Key {
    /// Every key, in the order the cab page shows them.
    pub const ALL: [Key; 5] = [
        Key::PassStart,
        Key::PassEnd,
        Key::Pause,
        Key::Resume,
        Key::Marker,
    ];

    /// The name used on the wire and in the API.
    pub fn as_str(self) -> &'static str {
        match self {
            Key::PassStart => "pass_start",
            Key::PassEnd => "pass_end",
            Key::Pause => "pause",
            Key::Resume => "resume",
            Key::Marker => "marker",
        }
    }

    /// The key with this wire name, if any.
    pub fn from_name(name: &str) -> Option<Key> {
        Key::ALL.into_iter().find(|k| k.as_str() == name)
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_other_pass_runs_as_the_first() {
        use Direction::{Forward, Reverse};
        for (start, pass, expected) in [
            (Forward, 0, Forward),
            (Forward, 1, Reverse),
            (Forward, 6, Forward),
            (Reverse, 0, Reverse),
            (Reverse, 3, Forward),
            (Reverse, u32::MAX, Forward),
        ] {
            assert_eq!(
                Direction::of_pass(start, pass),
                expected,
                "{start:?} {pass}"
            );
        }
    }

    #[test]
    fn pulse_difference_wraps_modulo_2_pow_32() {
        let cases = [
            (0, 0, 0),
            (10, 25, 15),
            (u32::MAX, 4, 5),
            (u32::MAX - 9, 0, 10),
            (5, 4, u32::MAX),
        ];
        for (earlier, later, expected) in cases {
            assert_eq!(
                PulseCount(later).since(PulseCount(earlier)),
                expected,
                "{earlier} -> {later}"
            );
        }
    }

    #[test]
    fn key_names_round_trip() {
        for key in Key::ALL {
            assert_eq!(Key::from_name(key.as_str()), Some(key));
        }
        assert_eq!(Key::from_name("PassStart"), None);
    }
}
