//! The job on the implement (bridge protocol version 2, docs/bridge-protocol.md).
//!
//! A protocol-2 bridge computes its job's commands itself, the moment it reads each
//! message, so the rate never waits for the link. The server sends it the job as a
//! [`JobFrame`]: what the job is computed with, and the inputs it was fed up to a named
//! message of the bridge's own stream. The bridge feeds those to a new [`Job`], then its
//! own messages after the named one, turned into inputs by [`OwnReader`] exactly as the
//! server's log reader turns their stored copies. Both copies are then fed the same
//! inputs in the same order, so they compute the same commands; the bridge reports what
//! it commanded on every message and the server checks it.

use crate::grid::FieldGrid;
use crate::job::recorded::{self, Recorded, Row};
use crate::job::{Input, Job, JobSetup, KeyPress, Sample};
use crate::odometry::{Implement, SensorCounts};
use crate::prescription::Prescription;
use crate::units::PulseCount;
use crate::wire::BridgeMessage;
use serde::{Deserialize, Serialize};
use std::io::{Read, Write};
use std::sync::Arc;

/// The version of [`JobFrame`] this module reads and writes.
pub const JOB_FORMAT: u32 = 1;
/// The server sends a job in binary frames of at most this many bytes.
pub const JOB_CHUNK_BYTES: usize = 32 * 1024;
/// The largest job a bridge takes, compressed.
pub const MAX_JOB_BYTES: usize = 64 * 1024 * 1024;
/// The largest job a bridge takes once decompressed: a 4,000,000-cell prescription of
/// distinct rates and a long day of samples fit well inside it.
pub const MAX_JOB_JSON_BYTES: u64 = 512 * 1024 * 1024;

/// A message of a bridge's stream, named by its boot and seq.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Position {
    /// The boot epoch's name, as the bridge's `hello` gave it.
    pub boot: String,
    /// The seq within it.
    pub seq: u64,
}

/// A job as the server sends it to a protocol-2 bridge: compressed JSON, in binary frames
/// ([`JobFrame::encode`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobFrame {
    /// [`JOB_FORMAT`]; a bridge refuses one it does not know and stops applying.
    pub format: u32,
    /// The job.
    pub job_id: i64,
    /// Its revision: changes whenever what it is computed with changes (a recompute).
    pub revision: String,
    /// Its name, for the bridge's log.
    pub name: String,
    /// What it is computed with.
    pub setup: JobSetup,
    /// The prescription's rates, in their stored form ([`Prescription::to_stored`]).
    pub prescription: String,
    /// The highest rate the job meters.
    pub max_rate: f64,
    /// The inputs the job was fed, up to and including the message `after`.
    pub inputs: Vec<Row>,
    /// The last message of the bridge's stream among them (the last the device sent
    /// before the job began, when there are none): the bridge's messages after it are
    /// the job's next inputs.
    pub after: Option<Position>,
    /// The boot whose counts the job reads now, `None` before it has read any: the first
    /// message of another boot begins a new epoch.
    pub epoch: Option<String>,
}

/// Why a job frame cannot be taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JobFrameError {
    /// Not compressed JSON of the right shape.
    #[error("the job cannot be read: {0}")]
    Unreadable(String),
    /// Of a format this bridge does not know.
    #[error("the job is of format {0}, this bridge reads format {JOB_FORMAT}: update the bridge")]
    UnknownFormat(u32),
    /// What it is computed with does not check out.
    #[error("the job does not check out: {0}")]
    Invalid(String),
}

impl JobFrame {
    /// The frame as gzip-compressed JSON.
    pub fn encode(&self) -> Vec<u8> {
        let json = serde_json::to_vec(self).unwrap_or_default();
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        // Writing to a Vec cannot fail.
        let _ = gz.write_all(&json);
        gz.finish().unwrap_or_default()
    }

    /// Reads a frame, refusing one that decompresses past [`MAX_JOB_JSON_BYTES`] or of
    /// another format.
    pub fn decode(bytes: &[u8]) -> Result<JobFrame, JobFrameError> {
        let unreadable = |e: String| JobFrameError::Unreadable(e);
        let mut json = Vec::new();
        flate2::read::GzDecoder::new(bytes)
            .take(MAX_JOB_JSON_BYTES + 1)
            .read_to_end(&mut json)
            .map_err(|e| unreadable(e.to_string()))?;
        if json.len() as u64 > MAX_JOB_JSON_BYTES {
            return Err(unreadable(format!(
                "it is larger than {} MiB",
                MAX_JOB_JSON_BYTES >> 20
            )));
        }
        #[derive(Deserialize)]
        struct Format {
            format: u32,
        }
        let format: Format =
            serde_json::from_slice(&json).map_err(|e| unreadable(e.to_string()))?;
        if format.format != JOB_FORMAT {
            return Err(JobFrameError::UnknownFormat(format.format));
        }
        serde_json::from_slice(&json).map_err(|e| unreadable(e.to_string()))
    }

    /// The job, fed every input the frame carries, and the reader of the bridge's
    /// messages after them.
    pub fn job(&self) -> Result<(Job, OwnReader), JobFrameError> {
        let invalid = |e: String| JobFrameError::Invalid(e);
        let grid: FieldGrid = self
            .setup
            .field_grid()
            .map_err(|e| invalid(e.to_string()))?;
        let prescription = Prescription::from_stored(&grid, self.prescription.as_bytes())
            .map_err(|e| invalid(format!("prescription: {e}")))?;
        let config = self
            .setup
            .config(&Arc::new(prescription), self.max_rate)
            .map_err(|e| invalid(e.to_string()))?;
        let inputs = recorded::decode(&self.inputs).map_err(invalid)?;
        let reader = OwnReader::new(&config.implement, self.epoch.clone());
        let mut job = Job::new(config);
        for Recorded { input, control } in inputs {
            job.feed_with(input, &control);
        }
        Ok((job, reader))
    }
}

/// Turns a bridge's own messages into a job's inputs, as the server's log reader turns
/// the stored copies of them: a message of another boot than the last begins a new
/// epoch ([`Input::Boot`]); a sample's counts become the implement's sensors by name (a
/// count of a sensor the implement lacks is left out, as the server refuses it).
#[derive(Debug, Clone)]
pub struct OwnReader {
    implement: Implement,
    epoch: Option<String>,
}

impl OwnReader {
    /// A reader for `implement`'s sensors, whose current boot epoch is `epoch`.
    pub fn new(implement: &Implement, epoch: Option<String>) -> OwnReader {
        OwnReader {
            implement: implement.clone(),
            epoch,
        }
    }

    /// Gives `f` the inputs of one of the bridge's messages, of boot `boot`: at most a
    /// boot and the message. A hello gives none.
    pub fn read(&mut self, boot: &str, message: &BridgeMessage, mut f: impl FnMut(Input)) {
        if matches!(message, BridgeMessage::Hello(_)) {
            return;
        }
        match &self.epoch {
            Some(current) if current != boot => {
                f(Input::Boot);
                self.epoch = Some(boot.to_string());
            }
            None => self.epoch = Some(boot.to_string()),
            Some(_) => {}
        }
        match message {
            BridgeMessage::Hello(_) => {}
            BridgeMessage::Sample(s) => {
                let mut counts = SensorCounts::default();
                for (name, count) in &s.counts {
                    if let Some(id) = self.implement.sensor_id(name) {
                        counts.set(id, PulseCount(*count));
                    }
                }
                f(Input::Sample(Sample {
                    seq: s.seq,
                    t_ms: s.t_ms,
                    counts,
                }));
            }
            BridgeMessage::Key(k) => f(Input::Key(KeyPress {
                seq: Some(k.seq),
                t_ms: k.t_ms,
                key: k.key,
            })),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridSpec;
    use crate::job::Control;
    use crate::odometry::ImplementSpec;
    use crate::simulate::{Drive, Simulator};
    use crate::units::Direction;
    use std::collections::BTreeMap;

    fn frame(inputs: &[Recorded]) -> JobFrame {
        let grid = GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 3.6,
            lean_deg: 0.0,
            cells_along: 7,
            cells_across: 2,
        };
        let checked = FieldGrid::new(grid).expect("grid");
        let cells: Vec<_> = checked
            .cells()
            .map(|c| (c, f64::from(100 * c.m + c.n) + 0.1))
            .collect();
        let prescription =
            Prescription::from_cells(&checked, "kg/ha", 0.0, cells, 5_000.0).expect("valid");
        JobFrame {
            format: JOB_FORMAT,
            job_id: 7,
            revision: "r1".into(),
            name: "North 12".into(),
            setup: JobSetup {
                grid,
                origin: None,
                implement: ImplementSpec::study(),
                coefficients: BTreeMap::from([("proximity".to_string(), 0.0383)]),
                start_direction: Direction::Forward,
                marks_m: vec![100.0],
                row_length_m: None,
                residual_per_m: 0.0,
                kg_per_pulse: None,
                off_rate: crate::job::DEFAULT_OFF_RATE,
            },
            prescription: prescription.to_stored(),
            max_rate: 5_000.0,
            inputs: recorded::encode(inputs),
            after: Some(Position {
                boot: "b1".into(),
                seq: inputs.len() as u64,
            }),
            epoch: Some("b1".into()),
        }
    }

    #[test]
    fn a_job_sent_whole_is_the_job_fed_the_same_inputs() {
        let implement = Implement::new(&ImplementSpec::study()).expect("implement");
        let drive = Drive {
            passes: 2,
            pass_length_m: 279.0,
            ..Drive::default()
        };
        let inputs: Vec<Recorded> = Simulator::new(&implement, drive)
            .map(|s| Recorded {
                input: s.input(),
                control: Control::Followed,
            })
            .collect();
        let (first, rest) = inputs.split_at(inputs.len() / 2);
        let sent = frame(first);
        let bytes = sent.encode();
        let back = JobFrame::decode(&bytes).expect("decode");
        assert_eq!(back, sent);
        let (mut job, _) = back.job().expect("job");
        let (mut whole, _) = frame(&inputs).job().expect("job");
        for r in rest {
            job.feed(r.input);
        }
        whole.finish();
        job.finish();
        assert_eq!(job.stays(), whole.stays());
        assert!(!job.stays().is_empty());
    }

    #[test]
    fn a_million_cell_prescription_of_distinct_rates_fits_a_job_frame() {
        let grid = GridSpec {
            cell_length_m: 10.0,
            cell_width_m: 3.6,
            lean_deg: 0.0,
            cells_along: 1_000,
            cells_across: 1_000,
        };
        let checked = FieldGrid::new(grid).expect("grid");
        // Rates that change from each cell to the next, as a fine soil map's would: no run
        // of equal rates for the stored form to fold.
        let rate = |m: u32, n: u32| 80.0 + f64::from((m * 7_919 + n * 104_729) % 2_000) / 10.0;
        let cells: Vec<_> = checked.cells().map(|c| (c, rate(c.m, c.n))).collect();
        let prescription =
            Prescription::from_cells(&checked, "kg/ha", 0.0, cells, 5_000.0).expect("valid");
        let mut sent = frame(&[]);
        sent.setup.grid = grid;
        sent.setup.marks_m.clear();
        sent.prescription = prescription.to_stored();
        let bytes = sent.encode();
        assert!(
            bytes.len() < MAX_JOB_BYTES / 4,
            "{} bytes for a million cells",
            bytes.len()
        );
        let (job, _) = JobFrame::decode(&bytes)
            .expect("decode")
            .job()
            .expect("job");
        let far = crate::units::CellIndex { m: 1_000, n: 1_000 };
        assert_eq!(
            job.config().prescription.rate(far),
            Some(rate(1_000, 1_000))
        );
    }

    #[test]
    fn a_frame_of_another_format_or_not_gzip_is_refused_with_why() {
        let mut other = frame(&[]);
        other.format = 2;
        assert_eq!(
            JobFrame::decode(&other.encode()).expect_err("format"),
            JobFrameError::UnknownFormat(2)
        );
        assert!(matches!(
            JobFrame::decode(b"{\"format\":1}"),
            Err(JobFrameError::Unreadable(_))
        ));
        let mut bad = frame(&[]);
        bad.prescription =
            "{\"format\":\"runs\",\"unit\":\"kg/ha\",\"default_rate\":0,\"runs\":[[3,1.0]]}".into();
        let bad = JobFrame::decode(&bad.encode()).expect("decodes");
        assert!(
            matches!(bad.job(), Err(JobFrameError::Invalid(e)) if e.contains("14")),
            "{:?}",
            bad.job().err()
        );
    }

    #[test]
    fn a_bridges_messages_become_the_inputs_the_server_reads_from_its_log() {
        let implement = Implement::new(&ImplementSpec::study()).expect("implement");
        let mut reader = OwnReader::new(&implement, Some("b1".into()));
        let sample = crate::wire::parse_bridge_frame(
            r#"{"type":"sample","seq":5,"t_ms":500,"counts":{"encoder":99,"proximity":8,"spare":1},"controller":"unchanged"}"#,
        )
        .expect("sample");
        let mut got = Vec::new();
        reader.read("b1", &sample, |i| got.push(i));
        reader.read("b2", &sample, |i| got.push(i));
        let encoder = implement.sensor_id("encoder").expect("encoder");
        let proximity = implement.sensor_id("proximity").expect("proximity");
        let mut counts = SensorCounts::default();
        counts.set(encoder, PulseCount(99));
        counts.set(proximity, PulseCount(8));
        let s = Input::Sample(Sample {
            seq: 5,
            t_ms: 500,
            counts,
        });
        assert_eq!(got, [s, Input::Boot, s]);
    }
}
