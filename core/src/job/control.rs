//! What the rate controller is told, and what it was really given.
//!
//! A job computes a command after every input ([`Commanded`], the part of a command that
//! says where and what to meter). Where the job runs on the implement, the controller
//! gets exactly that. Where it runs in the office, the controller may have got something
//! else: a protocol-1 bridge hears nothing while only its backlog reaches the server, and
//! a protocol-2 bridge reports what its own copy of the job commanded. [`Control`] tells
//! the job which, so that its record follows what the controller had.

use super::SectionState;
use crate::wire::Command;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// The part of a rate command that says what to meter: whether, where and at what rate,
/// for the whole implement and each section. Two copies of one job fed the same inputs
/// compute equal ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Commanded {
    /// Whether the controller meters product.
    pub applying: bool,
    /// The cell along the rows under the implement's outer edge, inside the field.
    pub m: Option<u32>,
    /// The cell across the rows under the implement's outer edge, inside the field.
    pub n: Option<u32>,
    /// The target rate, 0 when not applying.
    pub rate: f64,
    /// Each section's, left to right, when the implement has sections.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sections: Vec<SectionState>,
}

impl Commanded {
    /// Metering nothing, on every one of `sections` sections.
    pub fn stopped(sections: usize) -> Commanded {
        Commanded {
            applying: false,
            m: None,
            n: None,
            rate: 0.0,
            sections: vec![
                SectionState {
                    m: None,
                    n: None,
                    rate: 0.0,
                    applying: false,
                };
                sections
            ],
        }
    }

    /// What metering channel `ch` puts down: channel 0 is the whole implement, channel
    /// `i` section `i - 1`; 0 for one that is not metering (or that this command does not
    /// name).
    pub fn channel_value(&self, ch: usize) -> f64 {
        let (applying, rate) = match ch {
            0 => (self.applying, self.rate),
            _ => match self.sections.get(ch - 1) {
                Some(s) => (s.applying, s.rate),
                None => (false, 0.0),
            },
        };
        if applying { rate } else { 0.0 }
    }

    /// Whether every number in it is finite.
    pub fn is_finite(&self) -> bool {
        self.rate.is_finite() && self.sections.iter().all(|s| s.rate.is_finite())
    }

    /// The part of a full command that says what to meter.
    pub fn of_command(command: &Command) -> Commanded {
        Commanded {
            applying: command.applying,
            m: command.m,
            n: command.n,
            rate: command.rate,
            sections: command.sections.clone(),
        }
    }
}

/// What the rate controller got as a result of one input, as the job is told it.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Control {
    /// What the job commands: the job runs where the controller is, or the command went
    /// out at once (a protocol-1 message that arrived in time).
    #[default]
    Followed,
    /// Nothing new: the controller holds what it had (a protocol-1 message from a
    /// backlog, which commanded nothing).
    Held,
    /// What a protocol-2 bridge reports it gave the controller. With `check`, the job
    /// compares it with its own command and warns `command_diverged` where they differ
    /// (off for a report made with another revision of the job, and for commands that
    /// stood while a late key was placed). Either way the record follows the report.
    Reported {
        /// The report.
        commanded: Arc<Commanded>,
        /// Whether to compare it with the job's own.
        check: bool,
    },
}

/// The full command for a rate controller from a job's state: what to meter, with the
/// job, the unit, and speed and flow to 0.1 (m/s, kg/min: finer is noise to a rate
/// controller, and it would make every sample a change worth a command). A number that
/// is not finite never goes out: the command then says not to apply.
pub fn command_of(job_id: i64, seq: u64, state: &super::JobState) -> Command {
    let tenth = |v: f64| (v * 10.0).round() / 10.0;
    let command = Command {
        seq,
        job_id,
        applying: state.applying,
        m: state.m,
        n: state.n,
        rate: state.rate,
        unit: state.unit.clone(),
        speed_m_s: tenth(state.speed_m_s),
        flow_kg_min: tenth(state.flow_kg_min),
        sections: state.sections.clone(),
    };
    let rates = command.sections.iter().map(|s| s.rate);
    if [command.rate, command.speed_m_s, command.flow_kg_min]
        .into_iter()
        .chain(rates)
        .all(|v| v.is_finite())
    {
        command
    } else {
        stop_command(job_id, seq, &state.unit, state.sections.len())
    }
}

/// A command to stop metering, every one of `sections` sections too.
pub fn stop_command(job_id: i64, seq: u64, unit: &str, sections: usize) -> Command {
    let stopped = Commanded::stopped(sections);
    Command {
        seq,
        job_id,
        applying: false,
        m: None,
        n: None,
        rate: 0.0,
        unit: unit.to_string(),
        speed_m_s: 0.0,
        flow_kg_min: 0.0,
        sections: stopped.sections,
    }
}
