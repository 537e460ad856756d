//! The bridge protocol, versions 1 and 2: the frames bridges and the server exchange.
//!
//! This module is the one place the protocol's names and shapes live (restated in
//! docs/bridge-protocol.md). Both the server and the bridge program use it, and it turns
//! frames into domain types at the edge: [`parse_bridge_frame`] answers either a message
//! or the [`FrameError`] the server sends back, with the protocol's error code.
//!
//! Version 2 (the job on the implement, [`crate::edge`]) adds to version 1: what the
//! bridge holds in its `hello` ([`HeldJob`]), what it gave the controller on each
//! message ([`Report`]), a key pressed on the cab page entered by the bridge
//! ([`KeyFrame::press`]), and from the server the job itself ([`JobNotice`], after the
//! job's binary frames) and requests to press a key ([`PressRequest`]).

use crate::job::{Commanded, SectionState};
use crate::odometry::MAX_SECTIONS;
use crate::units::Key;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// The protocol version a bridge that takes its commands from the server speaks.
pub const PROTOCOL_VERSION: u32 = 1;
/// The protocol version of a bridge that runs the job itself ([`crate::edge`]).
pub const PROTOCOL_EDGE: u32 = 2;

/// The longest press id and job revision.
pub const MAX_ID_LEN: usize = 64;
/// The longest reason a report gives.
pub const MAX_REASON_LEN: usize = 200;

/// Frames larger than this close the connection with code 1009.
pub const MAX_FRAME_BYTES: usize = 16 * 1024;

/// Longest `boot` epoch name.
pub const MAX_BOOT_LEN: usize = 64;

/// The most sensor names one frame may carry: hello's `sensors`, a sample's `counts`.
pub const MAX_SENSORS_PER_FRAME: usize = 8;

/// Longest sensor name, in characters.
pub const MAX_SENSOR_NAME_LEN: usize = 64;

/// The highest `seq` a message may have: seqs stay below 2^63, so every one fits the
/// signed 64-bit integers databases store.
pub const MAX_SEQ: u64 = i64::MAX as u64;

/// A frame from a bridge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum BridgeMessage {
    /// The first frame of every connection.
    Hello(Hello),
    /// Cumulative counts at one moment.
    Sample(SampleFrame),
    /// A key the driver pressed.
    Key(KeyFrame),
}

impl BridgeMessage {
    /// The message's `seq`, if it has one (`hello` has none).
    pub fn seq(&self) -> Option<u64> {
        match self {
            BridgeMessage::Hello(_) => None,
            BridgeMessage::Sample(s) => Some(s.seq),
            BridgeMessage::Key(k) => Some(k.seq),
        }
    }

    /// The frame as JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(unreachable_serialisation)
    }
}

/// `{"type":"hello","protocol":1,"boot":"2f6c1e0a","sensors":["encoder","proximity"]}`
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Hello {
    /// The protocol version the bridge speaks.
    pub protocol: u32,
    /// The counter epoch: new at each power-up or counter reset, kept across reconnects.
    pub boot: String,
    /// The sensors whose counts the bridge sends, at most [`MAX_SENSORS_PER_FRAME`].
    #[serde(default, deserialize_with = "sensor_list")]
    pub sensors: Vec<String>,
    /// Version 2: the job the bridge holds (on disk), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub job: Option<HeldJob>,
}

/// A job a bridge holds: `{"id":7,"revision":"3f2a9c01d4e5b6a7"}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HeldJob {
    /// The job.
    pub id: i64,
    /// Its revision, as the server named it.
    pub revision: String,
}

/// `{"type":"sample","seq":1,"t_ms":100,"counts":{"encoder":0,"proximity":0}}`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleFrame {
    /// One sequence for samples and keys together, from 1 in each boot.
    pub seq: u64,
    /// The bridge's monotonic clock, milliseconds since boot.
    pub t_ms: u64,
    /// Cumulative count per sensor since boot, wrapping after `u32::MAX`; at most
    /// [`MAX_SENSORS_PER_FRAME`] sensors, each named once.
    #[serde(deserialize_with = "count_map")]
    pub counts: BTreeMap<String, u32>,
    /// Version 2: what the bridge gave the controller as a result of this message.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<Report>,
}

/// `{"type":"key","seq":2,"t_ms":180,"key":"pass_start"}`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KeyFrame {
    /// As for samples.
    pub seq: u64,
    /// As for samples; for a key pressed on the cab page, the moment it was pressed.
    pub t_ms: u64,
    /// Which key.
    pub key: Key,
    /// Version 2: what the bridge gave the controller as a result of this message.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub controller: Option<Report>,
    /// Version 2: the id of the cab page's press this key enters ([`PressRequest`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub press: Option<String>,
}

/// What a protocol-2 bridge gave its rate controller as a result of one message: the
/// command (when it changed, or on the first message of a connection or of a job), or
/// `"unchanged"` when the controller kept the one it had.
#[derive(Debug, Clone, PartialEq)]
pub enum Report {
    /// The controller kept what it had.
    Unchanged,
    /// The controller was given this.
    Gave(Box<Gave>),
}

/// A command a bridge gave its controller, with the job that computed it:
/// `{"job_id":7,"revision":"3f2a9c01d4e5b6a7","applying":true,"m":3,"n":2,"rate":180.0}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gave {
    /// The job whose copy computed it; `null` when the bridge has none.
    pub job_id: Option<i64>,
    /// That job's revision.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision: Option<String>,
    /// What to meter.
    #[serde(flatten)]
    pub commanded: Commanded,
    /// Why the bridge is not applying, when it has no job it can run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

impl Serialize for Report {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Report::Unchanged => s.serialize_str("unchanged"),
            Report::Gave(gave) => gave.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for Report {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Report, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = Report;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "\"unchanged\" or a command")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Report, E> {
                match v {
                    "unchanged" => Ok(Report::Unchanged),
                    other => Err(E::invalid_value(serde::de::Unexpected::Str(other), &self)),
                }
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<Report, A::Error> {
                let gave = Gave::deserialize(serde::de::value::MapAccessDeserializer::new(map))?;
                Ok(Report::Gave(Box::new(gave)))
            }
        }
        d.deserialize_any(Visit)
    }
}

/// A frame from the server.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ServerMessage {
    /// The answer to `hello`.
    Welcome {
        /// The protocol version the server speaks.
        protocol: u32,
        /// The device the token belongs to.
        device_id: i64,
        /// The highest `seq` of this device and boot stored durably, 0 if none.
        last_seq: u64,
    },
    /// Every message of this boot up to `seq` is stored durably; forget them.
    Ack {
        /// The highest acknowledged `seq`.
        seq: u64,
    },
    /// What the rate controller should do now.
    Command(Command),
    /// What was wrong with one frame; the connection stays open.
    Error(FrameError),
    /// Version 2: the bridge's job.
    Job(JobNotice),
    /// Version 2: a key pressed on the cab page, for the bridge to enter.
    Press(PressRequest),
}

/// The bridge's job, in version 2: `{"type":"job","job_id":7,"revision":"3f2a...","bytes":5120}`
/// after the binary frames that hold it ([`crate::edge::JobFrame`]); without `bytes`, the
/// job the bridge said it holds is the running one; with `job_id` `null`, the bridge has
/// none (`reason` says why) and stops applying.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobNotice {
    /// The job, `null` for none.
    pub job_id: Option<i64>,
    /// Its revision.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision: Option<String>,
    /// The length of the job the binary frames just sent hold, all together.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bytes: Option<u64>,
    /// Why there is no job.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
}

/// A key pressed on the cab page, for a version-2 bridge to enter as its next message:
/// `{"type":"press","press":"c7f3","key":"pass_end","t_ms":41200}`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PressRequest {
    /// The page's id for the press; the key frame carries it back.
    pub press: String,
    /// Which key.
    pub key: Key,
    /// The moment it was pressed, in the bridge's clock (of its current boot).
    pub t_ms: u64,
}

impl ServerMessage {
    /// The frame as JSON text.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_else(unreachable_serialisation)
    }
}

/// `{"type":"command","seq":42,"job_id":7,"applying":true,"m":3,"n":2,"rate":180.0,...}`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Command {
    /// The message this command answers.
    pub seq: u64,
    /// The job the device is attached to.
    pub job_id: i64,
    /// Whether the controller should meter product now.
    pub applying: bool,
    /// The current cell along the rows, when inside the field.
    pub m: Option<u32>,
    /// The current cell across the rows, when inside the field.
    pub n: Option<u32>,
    /// The target rate, in `unit`; 0 when not applying.
    pub rate: f64,
    /// The rate's unit, `kg/ha` by default.
    pub unit: String,
    /// Ground speed, corrected, m/s.
    pub speed_m_s: f64,
    /// The product flow the rate implies at this speed, kg/min.
    pub flow_kg_min: f64,
    /// Each section's cell, rate and whether it meters, left to right in the driving
    /// direction, when the implement has sections (docs/method.md section 9); the
    /// fields above are then for a controller with one channel.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sections: Vec<SectionState>,
}

/// The protocol's error codes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// The frame is not a JSON object.
    BadJson,
    /// `type` names no message this protocol knows.
    UnknownType,
    /// A field is missing, of the wrong type or out of range.
    BadField,
    /// The first frame of a connection was not `hello`.
    NotHello,
    /// `hello` asked for a protocol version the server does not speak.
    UnsupportedProtocol,
    /// `counts` names a sensor the implement does not have.
    UnknownSensor,
    /// A count implies an impossible speed; that sensor's reading was rejected.
    ImplausibleCount,
    /// The server's disk is below its free-space floor: nothing more is stored for now.
    StorageFull,
}

impl ErrorCode {
    /// The code as it appears on the wire.
    pub fn as_str(self) -> &'static str {
        match self {
            ErrorCode::BadJson => "bad_json",
            ErrorCode::UnknownType => "unknown_type",
            ErrorCode::BadField => "bad_field",
            ErrorCode::NotHello => "not_hello",
            ErrorCode::UnsupportedProtocol => "unsupported_protocol",
            ErrorCode::UnknownSensor => "unknown_sensor",
            ErrorCode::ImplausibleCount => "implausible_count",
            ErrorCode::StorageFull => "storage_full",
        }
    }
}

/// Why the server closes a bridge's connection: the WebSocket close code and the reason
/// sent with it. A bridge tells them apart with [`Close::of_frame`], never by reading the
/// reason's words.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Close {
    /// The server is shutting down, or the connection was silent for 60 s (1001).
    GoingAway,
    /// The device's token was revoked (1008): stop, do not reconnect.
    Revoked,
    /// More than 100 bad frames in 10 s (1008).
    BadFrames,
    /// Frames faster than the server reads a device for 10 s (1008).
    TooFast,
    /// A frame over 16 KiB (1009).
    FrameTooLarge,
    /// The server could not store a message (1011): reconnect and resend.
    StoreFailed,
    /// The server's disk is below its free-space floor (1013): reconnect later and resend.
    StorageFull,
    /// A newer connection of this device replaced this one (4000).
    Replaced,
}

impl Close {
    /// The WebSocket close code.
    pub fn code(self) -> u16 {
        match self {
            Close::GoingAway => 1001,
            Close::Revoked | Close::BadFrames | Close::TooFast => 1008,
            Close::FrameTooLarge => 1009,
            Close::StoreFailed => 1011,
            Close::StorageFull => 1013,
            Close::Replaced => 4000,
        }
    }

    /// The reason sent with the code, in words.
    pub fn reason(self) -> &'static str {
        match self {
            Close::GoingAway => "the server is going away; reconnect",
            Close::Revoked => "this device's token was revoked",
            Close::BadFrames => "too many bad frames",
            Close::TooFast => "frames faster than 1000 a second for 10 s; wait for acks",
            Close::FrameTooLarge => "a frame may be at most 16 KiB",
            Close::StoreFailed => "the server could not store a message; resend it",
            Close::StorageFull => "the server's disk is nearly full; reconnect later and resend",
            Close::Replaced => "replaced by a newer connection of this device",
        }
    }

    /// The reason a close frame from the server gives, when it is one of these.
    pub fn of_frame(code: u16, reason: &str) -> Option<Close> {
        const ALL: [Close; 8] = [
            Close::GoingAway,
            Close::Revoked,
            Close::BadFrames,
            Close::TooFast,
            Close::FrameTooLarge,
            Close::StoreFailed,
            Close::StorageFull,
            Close::Replaced,
        ];
        ALL.into_iter()
            .find(|c| c.code() == code && c.reason() == reason)
            .or_else(|| ALL.into_iter().find(|c| c.code() == code && code != 1008))
    }
}

/// `{"type":"error","seq":43,"code":"implausible_count","message":"..."}`
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, thiserror::Error)]
pub struct FrameError {
    /// The frame's `seq`, when it had a readable one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seq: Option<u64>,
    /// What kind of problem.
    pub code: ErrorCode,
    /// The problem in words.
    pub message: String,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.code.as_str(), self.message)
    }
}

impl FrameError {
    /// An error about the frame with `seq`.
    pub fn new(seq: Option<u64>, code: ErrorCode, message: impl Into<String>) -> FrameError {
        FrameError {
            seq,
            code,
            message: message.into(),
        }
    }
}

/// Only what is needed to classify a frame before reading it whole.
#[derive(Deserialize)]
struct Envelope {
    #[serde(rename = "type")]
    kind: Option<serde_json::Value>,
    seq: Option<serde_json::Value>,
}

/// Every field any message has, read in one pass: the shape of nearly every frame a
/// bridge sends. Strings are borrowed from the frame where they have no escapes.
#[derive(Deserialize)]
struct AnyMessage<'a> {
    #[serde(rename = "type", borrow)]
    kind: &'a str,
    seq: Option<u64>,
    t_ms: Option<u64>,
    #[serde(default, deserialize_with = "some_count_map")]
    counts: Option<BTreeMap<String, u32>>,
    key: Option<Key>,
    protocol: Option<u32>,
    boot: Option<String>,
    #[serde(default, deserialize_with = "some_sensor_list")]
    sensors: Option<Vec<String>>,
    job: Option<HeldJob>,
    controller: Option<Report>,
    press: Option<String>,
}

/// The frame read in one pass, when it is a well-formed message; `None` sends it to the
/// slower path that finds what is wrong and says so.
fn parse_fast(text: &str) -> Option<BridgeMessage> {
    let m: AnyMessage = serde_json::from_str(text).ok()?;
    match m.kind {
        "hello" => Some(BridgeMessage::Hello(Hello {
            protocol: m.protocol?,
            boot: m.boot?,
            sensors: m.sensors.unwrap_or_default(),
            job: m.job,
        })),
        "sample" => Some(BridgeMessage::Sample(SampleFrame {
            seq: m.seq?,
            t_ms: m.t_ms?,
            counts: m.counts?,
            controller: m.controller,
        })),
        "key" => Some(BridgeMessage::Key(KeyFrame {
            seq: m.seq?,
            t_ms: m.t_ms?,
            key: m.key?,
            controller: m.controller,
            press: m.press,
        })),
        _ => None,
    }
}

/// Reads one text frame from a bridge, checking every field the protocol constrains.
///
/// Unknown extra fields are ignored, as the protocol asks for forward compatibility. A
/// good frame is read once; only a frame that fails is read again, field by field, to
/// name what is wrong with it.
pub fn parse_bridge_frame(text: &str) -> Result<BridgeMessage, FrameError> {
    if text.trim_start().starts_with('{')
        && let Some(message) = parse_fast(text)
    {
        check_ranges(&message)?;
        return Ok(message);
    }
    parse_slow(text)
}

/// Reads a frame field by field, to say exactly what is wrong with it.
fn parse_slow(text: &str) -> Result<BridgeMessage, FrameError> {
    // serde reads a struct from an array too; the protocol says object.
    if !text.trim_start().starts_with('{')
        && serde_json::from_str::<serde::de::IgnoredAny>(text).is_ok()
    {
        return Err(FrameError::new(
            None,
            ErrorCode::BadJson,
            "a frame must be one JSON object",
        ));
    }
    let envelope: Envelope = serde_json::from_str(text).map_err(|e| {
        let message = if e.is_data() {
            "a frame must be one JSON object".to_string()
        } else {
            format!("not JSON: {e}")
        };
        FrameError::new(None, ErrorCode::BadJson, message)
    })?;
    let seq = envelope.seq.as_ref().and_then(serde_json::Value::as_u64);
    let kind = match &envelope.kind {
        Some(serde_json::Value::String(kind)) => kind.as_str(),
        Some(_) => {
            return Err(FrameError::new(
                seq,
                ErrorCode::BadField,
                "type: must be a string",
            ));
        }
        None => return Err(FrameError::new(seq, ErrorCode::BadField, "type: missing")),
    };
    // The path of the field that failed, so a bridge author reads "protocol: invalid
    // type", not only "invalid type".
    let bad_field = |e: serde_path_to_error::Error<serde_json::Error>| {
        let path = e.path().to_string();
        let message = strip_position(e.inner());
        let text = if path == "." {
            message
        } else {
            format!("{path}: {message}")
        };
        FrameError::new(seq, ErrorCode::BadField, text)
    };
    let message = match kind {
        "hello" => BridgeMessage::Hello(read(text).map_err(bad_field)?),
        "sample" => BridgeMessage::Sample(read(text).map_err(bad_field)?),
        "key" => BridgeMessage::Key(read(text).map_err(bad_field)?),
        other => {
            return Err(FrameError::new(
                seq,
                ErrorCode::UnknownType,
                format!("unknown message type '{}'", truncate(other, 40)),
            ));
        }
    };
    check_ranges(&message)?;
    Ok(message)
}

fn read<T: serde::de::DeserializeOwned>(
    text: &str,
) -> Result<T, serde_path_to_error::Error<serde_json::Error>> {
    serde_path_to_error::deserialize(&mut serde_json::Deserializer::from_str(text))
}

fn check_ranges(message: &BridgeMessage) -> Result<(), FrameError> {
    let bad = |seq, text: &str| Err(FrameError::new(seq, ErrorCode::BadField, text));
    let id_bad = |id: &str| id.is_empty() || id.chars().count() > MAX_ID_LEN;
    let report = match message {
        BridgeMessage::Hello(_) => None,
        BridgeMessage::Sample(s) => s.controller.as_ref().map(|r| (s.seq, r)),
        BridgeMessage::Key(k) => k.controller.as_ref().map(|r| (k.seq, r)),
    };
    if let Some((seq, Report::Gave(gave))) = report {
        if !gave.commanded.is_finite() {
            return bad(Some(seq), "controller: every rate must be a finite number");
        }
        if gave.commanded.sections.len() > MAX_SECTIONS {
            return bad(
                Some(seq),
                &format!("controller.sections: at most {MAX_SECTIONS}"),
            );
        }
        if gave.revision.as_deref().is_some_and(id_bad) {
            return bad(Some(seq), "controller.revision: must be 1 to 64 characters");
        }
        if gave
            .reason
            .as_ref()
            .is_some_and(|r| r.chars().count() > MAX_REASON_LEN)
        {
            return bad(Some(seq), "controller.reason: at most 200 characters");
        }
    }
    if let BridgeMessage::Key(k) = message
        && k.press.as_deref().is_some_and(id_bad)
    {
        return bad(Some(k.seq), "press: must be 1 to 64 characters");
    }
    if let BridgeMessage::Hello(h) = message
        && h.job.as_ref().is_some_and(|j| id_bad(&j.revision))
    {
        return bad(None, "job.revision: must be 1 to 64 characters");
    }
    match message {
        BridgeMessage::Hello(h) => {
            if h.boot.is_empty() || h.boot.chars().count() > MAX_BOOT_LEN {
                return bad(None, "boot: must be 1 to 64 characters");
            }
            for (i, name) in h.sensors.iter().enumerate() {
                if name.is_empty() || name.chars().count() > MAX_SENSOR_NAME_LEN {
                    return bad(None, &format!("sensors[{i}]: must be 1 to 64 characters"));
                }
                if h.sensors[..i].contains(name) {
                    return bad(
                        None,
                        &format!("sensors[{i}]: '{}' is named twice", truncate(name, 40)),
                    );
                }
            }
        }
        BridgeMessage::Sample(SampleFrame { seq, .. })
        | BridgeMessage::Key(KeyFrame { seq, .. }) => {
            if *seq == 0 {
                return bad(Some(0), "seq: starts at 1");
            }
            if *seq > MAX_SEQ {
                return bad(Some(*seq), "seq: must be below 2^63");
            }
        }
    }
    Ok(())
}

/// serde_json appends "at line 1 column 57" to data errors; a frame is one line, so the
/// column says nothing a bridge author can use that the message does not.
fn strip_position(e: &serde_json::Error) -> String {
    let text = e.to_string();
    match text.rfind(" at line ") {
        Some(i) => text[..i].to_string(),
        None => text,
    }
}

fn truncate(s: &str, max: usize) -> &str {
    match s.char_indices().nth(max) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}

/// Reads `counts`: a map of at most [`MAX_SENSORS_PER_FRAME`] sensors, each named once.
/// It stops at the first name too many, so a frame stuffed with names costs no more
/// than a good one.
fn count_map<'de, D: serde::Deserializer<'de>>(d: D) -> Result<BTreeMap<String, u32>, D::Error> {
    struct Counts;
    impl<'de> serde::de::Visitor<'de> for Counts {
        type Value = BTreeMap<String, u32>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            write!(
                f,
                "an object of at most {MAX_SENSORS_PER_FRAME} sensor counts"
            )
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(
            self,
            mut map: A,
        ) -> Result<Self::Value, A::Error> {
            let mut out = BTreeMap::new();
            while let Some(name) = map.next_key::<String>()? {
                if out.len() == MAX_SENSORS_PER_FRAME {
                    return Err(serde::de::Error::custom(format_args!(
                        "at most {MAX_SENSORS_PER_FRAME} sensors"
                    )));
                }
                let count: u32 = map.next_value()?;
                if out.insert(name, count).is_some() {
                    return Err(serde::de::Error::custom("a sensor is named twice"));
                }
            }
            Ok(out)
        }
    }
    d.deserialize_map(Counts)
}

fn some_count_map<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<BTreeMap<String, u32>>, D::Error> {
    count_map(d).map(Some)
}

/// Reads hello's `sensors`: a list of at most [`MAX_SENSORS_PER_FRAME`] names.
fn sensor_list<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
    struct Names;
    impl<'de> serde::de::Visitor<'de> for Names {
        type Value = Vec<String>;
        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            write!(f, "a list of at most {MAX_SENSORS_PER_FRAME} sensor names")
        }
        fn visit_seq<A: serde::de::SeqAccess<'de>>(
            self,
            mut seq: A,
        ) -> Result<Self::Value, A::Error> {
            let mut out = Vec::new();
            while let Some(name) = seq.next_element::<String>()? {
                if out.len() == MAX_SENSORS_PER_FRAME {
                    return Err(serde::de::Error::custom(format_args!(
                        "at most {MAX_SENSORS_PER_FRAME} sensors"
                    )));
                }
                out.push(name);
            }
            Ok(out)
        }
    }
    d.deserialize_seq(Names)
}

fn some_sensor_list<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<Vec<String>>, D::Error> {
    sensor_list(d).map(Some)
}

fn unreachable_serialisation(e: serde_json::Error) -> String {
    // Every message type serialises: string keys, finite or null numbers. Should one ever
    // fail, an empty object is a frame the peer rejects rather than a crash.
    debug_assert!(false, "serialising a protocol message failed: {e}");
    "{}".to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_err(frame: &str, code: ErrorCode, seq: Option<u64>, fragment: &str) {
        let err = parse_bridge_frame(frame).expect_err(frame);
        assert_eq!(err.code, code, "{frame}: {}", err.message);
        assert_eq!(err.seq, seq, "{frame}");
        assert!(
            err.message.contains(fragment),
            "{frame}: '{}' lacks '{fragment}'",
            err.message
        );
    }

    #[test]
    fn the_protocol_examples_parse() {
        let hello = parse_bridge_frame(
            r#"{"type":"hello","protocol":1,"boot":"2f6c1e0a","sensors":["encoder","proximity"]}"#,
        )
        .expect("hello");
        assert_eq!(
            hello,
            BridgeMessage::Hello(Hello {
                protocol: 1,
                boot: "2f6c1e0a".into(),
                sensors: vec!["encoder".into(), "proximity".into()],
                job: None,
            })
        );
        let sample = parse_bridge_frame(
            r#"{"type":"sample","seq":1,"t_ms":100,"counts":{"encoder":0,"proximity":0}}"#,
        )
        .expect("sample");
        assert_eq!(sample.seq(), Some(1));
        let key = parse_bridge_frame(r#"{"type":"key","seq":2,"t_ms":180,"key":"pass_start"}"#)
            .expect("key");
        assert!(matches!(
            key,
            BridgeMessage::Key(KeyFrame {
                key: Key::PassStart,
                ..
            })
        ));
    }

    #[test]
    fn unknown_extra_fields_are_ignored() {
        let m =
            parse_bridge_frame(r#"{"type":"key","seq":3,"t_ms":1,"key":"marker","battery":0.8}"#);
        assert!(m.is_ok());
    }

    #[test]
    fn bad_frames_get_their_protocol_code() {
        check_err("{not json", ErrorCode::BadJson, None, "not JSON");
        check_err("[1,2]", ErrorCode::BadJson, None, "one JSON object");
        check_err("42", ErrorCode::BadJson, None, "one JSON object");
        check_err(
            r#"{"seq":4}"#,
            ErrorCode::BadField,
            Some(4),
            "type: missing",
        );
        check_err(
            r#"{"type":7}"#,
            ErrorCode::BadField,
            None,
            "type: must be a string",
        );
        check_err(
            r#"{"type":"gps","seq":9}"#,
            ErrorCode::UnknownType,
            Some(9),
            "'gps'",
        );
        check_err(
            r#"{"type":"sample","seq":5,"t_ms":1}"#,
            ErrorCode::BadField,
            Some(5),
            "counts",
        );
        check_err(
            r#"{"type":"sample","seq":5,"t_ms":1,"counts":{"encoder":-1}}"#,
            ErrorCode::BadField,
            Some(5),
            "-1",
        );
        check_err(
            r#"{"type":"sample","seq":5,"t_ms":1,"counts":{"encoder":4294967296}}"#,
            ErrorCode::BadField,
            Some(5),
            "4294967296",
        );
        check_err(
            r#"{"type":"sample","seq":0,"t_ms":1,"counts":{}}"#,
            ErrorCode::BadField,
            Some(0),
            "seq",
        );
        check_err(
            r#"{"type":"key","seq":6,"t_ms":1,"key":"reverse"}"#,
            ErrorCode::BadField,
            Some(6),
            "reverse",
        );
        check_err(
            r#"{"type":"hello","protocol":1,"boot":""}"#,
            ErrorCode::BadField,
            None,
            "boot",
        );
        let long = format!(
            r#"{{"type":"hello","protocol":1,"boot":"{}"}}"#,
            "b".repeat(65)
        );
        check_err(&long, ErrorCode::BadField, None, "boot");
        check_err(
            r#"{"type":"hello","boot":"x"}"#,
            ErrorCode::BadField,
            None,
            "protocol",
        );
    }

    #[test]
    fn sensor_names_are_bounded_and_seqs_stay_below_2_pow_63() {
        let names: Vec<String> = (0..9).map(|i| format!("s{i}")).collect();
        let counts: String = names
            .iter()
            .map(|n| format!("\"{n}\":1"))
            .collect::<Vec<_>>()
            .join(",");
        check_err(
            &format!(r#"{{"type":"sample","seq":7,"t_ms":1,"counts":{{{counts}}}}}"#),
            ErrorCode::BadField,
            Some(7),
            "counts: at most 8 sensors",
        );
        check_err(
            r#"{"type":"sample","seq":7,"t_ms":1,"counts":{"a":1,"a":2}}"#,
            ErrorCode::BadField,
            Some(7),
            "named twice",
        );
        check_err(
            &format!(r#"{{"type":"hello","protocol":1,"boot":"b","sensors":{names:?}}}"#),
            ErrorCode::BadField,
            None,
            "sensors: at most 8 sensors",
        );
        check_err(
            r#"{"type":"hello","protocol":1,"boot":"b","sensors":["a","a"]}"#,
            ErrorCode::BadField,
            None,
            "sensors[1]: 'a' is named twice",
        );
        check_err(
            r#"{"type":"hello","protocol":1,"boot":"b","sensors":[""]}"#,
            ErrorCode::BadField,
            None,
            "sensors[0]",
        );
        check_err(
            r#"{"type":"key","seq":9223372036854775808,"t_ms":1,"key":"pause"}"#,
            ErrorCode::BadField,
            Some(1 << 63),
            "below 2^63",
        );
        assert!(
            parse_bridge_frame(
                r#"{"type":"key","seq":9223372036854775807,"t_ms":1,"key":"pause"}"#
            )
            .is_ok()
        );
    }

    #[test]
    fn the_one_pass_reading_agrees_with_the_careful_one() {
        let frames = [
            r#"{"type":"hello","protocol":1,"boot":"b","sensors":["encoder"]}"#,
            r#"{"type":"hello","protocol":1,"boot":"b"}"#,
            r#"{"type":"hello","protocol":"1","boot":"b"}"#,
            r#"{"type":"sample","seq":1,"t_ms":100,"counts":{"encoder":4294967295}}"#,
            r#"{"type":"sample","seq":1,"t_ms":100,"counts":{"encoder":1},"key":7}"#,
            r#"{"type":"sample","seq":1,"t_ms":100,"counts":{"enc\u006fder":1}}"#,
            r#"{"type":"s\u0061mple","seq":1,"t_ms":100,"counts":{}}"#,
            r#"{"type":"key","seq":2,"t_ms":180,"key":"pass_end","battery":0.8}"#,
            r#"{"type":"key","seq":2,"seq":3,"t_ms":180,"key":"pass_end"}"#,
            r#"{"type":"key","seq":0,"t_ms":180,"key":"pass_end"}"#,
            r#"{"type":"gps","seq":4}"#,
            r#"["key",2,180,"pass_end"]"#,
        ];
        for frame in frames {
            assert_eq!(parse_bridge_frame(frame), parse_slow(frame), "{frame}");
        }
    }

    #[test]
    fn server_messages_have_the_protocol_shapes() {
        let welcome = ServerMessage::Welcome {
            protocol: 1,
            device_id: 3,
            last_seq: 41,
        };
        assert_eq!(
            welcome.to_json(),
            r#"{"type":"welcome","protocol":1,"device_id":3,"last_seq":41}"#
        );
        assert_eq!(
            ServerMessage::Ack { seq: 42 }.to_json(),
            r#"{"type":"ack","seq":42}"#
        );
        let error = ServerMessage::Error(FrameError::new(
            Some(43),
            ErrorCode::ImplausibleCount,
            "too fast",
        ));
        assert_eq!(
            error.to_json(),
            r#"{"type":"error","seq":43,"code":"implausible_count","message":"too fast"}"#
        );
        let command = ServerMessage::Command(Command {
            seq: 42,
            job_id: 7,
            applying: true,
            m: Some(3),
            n: Some(2),
            rate: 180.0,
            unit: "kg/ha".into(),
            speed_m_s: 2.71,
            flow_kg_min: 17.6,
            sections: Vec::new(),
        });
        assert_eq!(
            command.to_json(),
            r#"{"type":"command","seq":42,"job_id":7,"applying":true,"m":3,"n":2,"rate":180.0,"unit":"kg/ha","speed_m_s":2.71,"flow_kg_min":17.6}"#
        );
        // With sections, each one's cell, rate and state beside the whole implement's.
        let ServerMessage::Command(whole) = command else {
            unreachable!()
        };
        let sectioned = ServerMessage::Command(Command {
            sections: vec![
                SectionState {
                    m: Some(3),
                    n: Some(1),
                    rate: 160.0,
                    applying: true,
                },
                SectionState {
                    m: None,
                    n: None,
                    rate: 0.0,
                    applying: false,
                },
            ],
            ..whole
        });
        assert_eq!(
            sectioned.to_json(),
            r#"{"type":"command","seq":42,"job_id":7,"applying":true,"m":3,"n":2,"rate":180.0,"unit":"kg/ha","speed_m_s":2.71,"flow_kg_min":17.6,"sections":[{"m":3,"n":1,"rate":160.0,"applying":true},{"m":null,"n":null,"rate":0.0,"applying":false}]}"#
        );
    }

    #[test]
    fn bridge_messages_round_trip() {
        let frames = [
            r#"{"type":"hello","protocol":1,"boot":"b","sensors":["encoder"]}"#,
            r#"{"type":"sample","seq":1,"t_ms":100,"counts":{"encoder":4294967295}}"#,
            r#"{"type":"key","seq":2,"t_ms":180,"key":"pass_end"}"#,
        ];
        for frame in frames {
            let parsed = parse_bridge_frame(frame).expect(frame);
            assert_eq!(parsed.to_json(), frame);
        }
    }
}
