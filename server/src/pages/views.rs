//! What each page shows, ready to format: the templates only lay it out.
#![allow(missing_docs)] // Page views are plain data for one template each.

use super::report::{AgronomyView, OffRateRow, Totals};
use crate::db::{self, jobs::JobStatus};
#[allow(unused_imports)] // The templates call them: `{{ t("key") }}`.
use crate::i18n::Words;
use crate::i18n::{t, t1, ta, tn};
use crate::live::BridgeStatus;
use crate::service::calibrations::CalibrationView;
use askama::Template;
use wheelgrid_core::calibration::PLAUSIBLE_DEVIATION;
use wheelgrid_core::odometry::{SensorKind, SensorSpec};
use wheelgrid_core::units::{HECTARES_PER_ACRE, Units};

/// JSON for a `<script type="application/json">`, with `<` escaped so no value can end
/// the script element.
pub(super) fn script_json(value: &serde_json::Value) -> String {
    value.to_string().replace('<', "\\u003c")
}

/// A moment past, in words (`13 min ago`, `never`), written as a `<time>` that the pages'
/// script gives the date and time in the reader's own zone beside the words.
pub(super) fn when(ms: Option<i64>) -> When {
    When(ms)
}

/// See [`when`].
pub(super) struct When(Option<i64>);

impl std::fmt::Display for When {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let Some(ms) = self.0 else {
            return f.write_str(&t("srv-never"));
        };
        let age = (db::now_ms() - ms).max(0) / 1000;
        let words = match age {
            0..=59 => tn("srv-seconds-ago", age as f64),
            60..=3599 => tn("srv-minutes-ago", (age / 60) as f64),
            3600..=86_399 => tn("srv-hours-ago", (age / 3600) as f64),
            _ => tn("srv-days-ago", (age / 86_400) as f64),
        };
        write!(f, r#"<time data-ms="{ms}">{words}</time>"#)
    }
}

/// Digits and fixed words only: nothing in it needs escaping.
impl askama::filters::HtmlSafe for When {}

/// How long until a moment still to come, in words: `in 5 min`, `in 72 h`, `in 4 days`.
fn from_now(ms: i64) -> String {
    let left = (ms - db::now_ms()).max(0) / 1000;
    match left {
        0..=59 => tn("srv-in-seconds", left as f64),
        60..=3599 => tn("srv-in-minutes", (left / 60) as f64),
        3600..=259_199 => tn("srv-in-hours", (left / 3600) as f64),
        _ => tn("srv-in-days", (left / 86_400) as f64),
    }
}

/// The frame of every page: title, who is signed in, the CSRF token.
#[derive(Debug, Clone)]
pub(super) struct Chrome {
    /// The page's title.
    pub title: String,
    /// Who is signed in.
    pub username: String,
    /// Their role.
    pub role: String,
    /// Their role in the page's language.
    pub role_name: String,
    /// The session's CSRF token, for forms and scripts.
    pub csrf: String,
    /// Whether they may change things (operator or admin).
    pub can_write: bool,
    /// Whether they manage users and devices.
    pub is_admin: bool,
    /// The units they read figures in.
    pub units: wheelgrid_core::units::Units,
}

/// A field in a list.
pub(super) struct FieldItem {
    pub id: i64,
    pub name: String,
    pub grid: String,
    pub cells: String,
    pub area: String,
    pub has_prescription: bool,
    pub origin: String,
    /// The reference marks in words.
    pub marks: String,
}

impl FieldItem {
    /// The field as a reader of `units` reads it: its area in acres (the hectares beside)
    /// in US units.
    pub(super) fn of(f: &db::fields::FieldRow, units: Units) -> FieldItem {
        let w = f.cell_width_m * f.lean_deg.to_radians().cos();
        FieldItem {
            id: f.id,
            name: f.name.clone(),
            grid: ta(
                "srv-field-grid",
                &[
                    ("along", &f.cells_along),
                    ("across", &f.cells_across),
                    ("length", &f.cell_length_m),
                    ("width", &f.cell_width_m),
                    ("lean", &f.lean_deg),
                ],
            ),
            cells: (f.cells_along * f.cells_across).to_string(),
            area: {
                let ha = f.cell_length_m * w * (f.cells_along * f.cells_across) as f64 / 10_000.0;
                match units {
                    Units::Us => format!("{:.2} ac ({ha:.2} ha)", ha / HECTARES_PER_ACRE),
                    _ => format!("{ha:.2} ha"),
                }
            },
            has_prescription: f.has_prescription,
            origin: match (f.origin_lat, f.origin_lon, f.origin_bearing_deg) {
                (Some(lat), Some(lon), Some(b)) => ta(
                    "srv-field-origin",
                    &[
                        ("lat", &format!("{lat:.5}")),
                        ("lon", &format!("{lon:.5}")),
                        ("bearing", &b),
                    ],
                ),
                _ => t("srv-field-not-on-map"),
            },
            marks: match f.marks_m().unwrap_or_default().as_slice() {
                [] => t("srv-field-no-marks"),
                marks => t1(
                    "srv-field-marks",
                    "marks",
                    marks
                        .iter()
                        .map(|m| m.to_string())
                        .collect::<Vec<_>>()
                        .join(", "),
                ),
            },
        }
    }
}

/// An implement in a list.
pub(super) struct ImplementItem {
    pub id: i64,
    pub name: String,
    pub sensor_names: Vec<String>,
    pub width: String,
    pub wheel: String,
    pub sensors: String,
    pub primary: String,
    /// The metering delay in words.
    pub delay: String,
    /// The metering delay as a list shows it: `1.5 s`, or `none`.
    pub delay_short: String,
    /// The sections in words.
    pub sections: String,
}

impl ImplementItem {
    pub(super) fn of(i: &db::implements::ImplementRow) -> ImplementItem {
        let sensors: Vec<wheelgrid_core::odometry::SensorSpec> =
            serde_json::from_str(&i.sensors).unwrap_or_default();
        ImplementItem {
            id: i.id,
            name: i.name.clone(),
            sensor_names: sensors.iter().map(|s| s.name.clone()).collect(),
            width: format!("{} m", i.working_width_m),
            wheel: format!("{} m", i.wheel_diameter_m),
            sensors: sensors
                .iter()
                .map(|s| match s.kind {
                    SensorKind::Wheel => ta(
                        "srv-sensor-wheel",
                        &[("name", &s.name), ("pulses", &s.pulses_per_rev)],
                    ),
                    SensorKind::Meter => t1("srv-sensor-meter", "name", &s.name),
                })
                .collect::<Vec<_>>()
                .join(", "),
            primary: i.primary_sensor.clone(),
            delay: match i.metering_delay_s {
                0.0 => t("srv-delay-none"),
                d => t1("srv-delay-ahead", "seconds", d),
            },
            delay_short: match i.metering_delay_s {
                0.0 => t("srv-none"),
                d => format!("{d} s"),
            },
            sections: section_words(&i.sections),
        }
    }
}

/// An implement's stored sections as widths.
fn section_widths(sections: &str) -> Vec<String> {
    let sections: Vec<wheelgrid_core::odometry::SectionSpec> =
        serde_json::from_str(sections).unwrap_or_default();
    sections.iter().map(|s| s.width_m.to_string()).collect()
}

/// An implement's sections in words.
fn section_words(sections: &str) -> String {
    match section_widths(sections).as_slice() {
        [] => t("srv-sections-none"),
        widths => format!("{}: {} m", widths.len(), widths.join(" + ")),
    }
}

/// A device in a list.
pub(super) struct DeviceItem {
    pub id: i64,
    pub name: String,
    pub revoked: bool,
    pub online: bool,
    pub last_seen: When,
}

impl DeviceItem {
    pub(super) fn of(d: &db::devices::DeviceRow, status: BridgeStatus) -> DeviceItem {
        DeviceItem {
            id: d.id,
            name: d.name.clone(),
            revoked: d.revoked_ms.is_some(),
            online: status.online,
            last_seen: when(status.last_seen_ms),
        }
    }
}

/// A job in a list.
pub(super) struct JobItem {
    pub id: i64,
    pub name: String,
    pub running: bool,
    pub archived: bool,
    pub field_id: i64,
    pub device_id: i64,
    pub started: When,
    /// The field's and the device's names, where a list knows them.
    pub field: String,
    pub device: String,
    /// How far a running job is (the dashboard's), empty elsewhere.
    pub progress: String,
}

impl JobItem {
    pub(super) fn of(j: &db::jobs::JobRow) -> JobItem {
        JobItem {
            id: j.id,
            name: j.name.clone(),
            running: j.state == JobStatus::Running,
            archived: j.archived_ms.is_some(),
            field_id: j.field_id,
            device_id: j.device_id,
            started: when(Some(j.created_ms)),
            field: format!("field {}", j.field_id),
            device: format!("device {}", j.device_id),
            progress: String::new(),
        }
    }

    /// With the names of its field and device from those lists.
    pub(super) fn named(
        mut self,
        fields: &[db::fields::FieldRow],
        devices: &[db::devices::DeviceRow],
    ) -> JobItem {
        if let Some(f) = fields.iter().find(|f| f.id == self.field_id) {
            self.field = f.name.clone();
        }
        if let Some(d) = devices.iter().find(|d| d.id == self.device_id) {
            self.device = d.name.clone();
        }
        self
    }
}

/// A calibration in a list.
pub(super) struct CalibrationItem {
    pub id: i64,
    pub name: String,
    pub kind: String,
    pub spacing: String,
    pub runs: i64,
    pub implement_id: i64,
    /// Each sensor's `u`, for the calibrations list (empty elsewhere).
    pub coefficients: String,
}

impl CalibrationItem {
    /// Each sensor's `u` from a setup's results, as the calibrations list shows them.
    pub(super) fn with_coefficients(mut self, v: &CalibrationView) -> CalibrationItem {
        let each: Vec<String> = v
            .report
            .sensors
            .iter()
            .map(|(name, s)| match s.coefficient {
                Some(u) => format!("{name} {:.4} %", u * 100.0),
                None => t1("srv-no-run-yet", "name", name),
            })
            .collect();
        self.coefficients = each.join(", ");
        self
    }

    pub(super) fn of(c: db::calibrations::CalibrationRow) -> CalibrationItem {
        CalibrationItem {
            id: c.id,
            name: c.name,
            kind: c.kind,
            spacing: format!("{} m", c.pole_spacing_m),
            runs: c.runs,
            implement_id: c.implement_id,
            coefficients: String::new(),
        }
    }
}

/// One pole of one sensor, formatted as the study's table.
pub(super) struct PoleLine {
    pub pole: u32,
    pub true_m: String,
    pub raw_m: String,
    pub relative_error: String,
    pub corrected_m: String,
    pub error_mean_m: String,
    pub error_max_m: String,
}

/// One sensor's results.
pub(super) struct SensorResult {
    pub name: String,
    pub coefficient: String,
    /// `u` in percent, for the page to write in the reader's locale.
    pub u_percent: Option<f64>,
    pub least_squares: String,
    pub poles: Vec<PoleLine>,
    pub warnings: Vec<String>,
}

/// A calibration with its results.
pub(super) struct CalibrationDetail {
    pub id: i64,
    pub kind: String,
    pub spacing: String,
    pub runs: usize,
    pub live_device: Option<i64>,
    pub sensors: Vec<SensorResult>,
    pub run_list: Vec<RunLine>,
}

/// One stored run of a calibration.
pub(super) struct RunLine {
    pub id: i64,
    pub number: usize,
    pub source: String,
    pub added: When,
    pub poles: usize,
    pub worst: String,
    /// Further from the true distances than slip explains: likely a typing error.
    pub implausible: bool,
}

impl CalibrationDetail {
    pub(super) fn of(v: &CalibrationView) -> CalibrationDetail {
        let sensors = v
            .report
            .sensors
            .iter()
            .map(|(name, s)| SensorResult {
                name: name.clone(),
                coefficient: s
                    .coefficient
                    .map_or(t("srv-not-measured-yet"), |u| format!("{:.4} %", u * 100.0)),
                u_percent: s.coefficient.map(|u| u * 100.0),
                least_squares: s
                    .least_squares_scale
                    .map_or("—".into(), |k| format!("{k:.6}")),
                poles: s
                    .poles
                    .iter()
                    .map(|p| PoleLine {
                        pole: p.pole,
                        true_m: format!("{:.2}", p.true_m),
                        raw_m: format!("{:.2}", p.raw_m),
                        relative_error: format!("{:.4}", p.relative_error * 100.0),
                        corrected_m: format!("{:.3}", p.corrected_m),
                        error_mean_m: format!("{:.3}", p.error_mean_m),
                        error_max_m: format!("{:.3}", p.error_max_m),
                    })
                    .collect(),
                warnings: s.warnings.iter().map(|w| w.message.clone()).collect(),
            })
            .collect();
        CalibrationDetail {
            id: v.id,
            kind: serde_json::to_value(v.report.kind)
                .ok()
                .and_then(|k| k.as_str().map(String::from))
                .unwrap_or_default(),
            spacing: format!("{} m", v.report.pole_spacing_m),
            runs: v.report.runs,
            live_device: v.live.as_ref().map(|l| l.device_id),
            sensors,
            run_list: v
                .run_list
                .iter()
                .enumerate()
                .map(|(i, r)| RunLine {
                    id: r.id,
                    number: i + 1,
                    source: if r.source == "live" {
                        t("srv-run-live")
                    } else {
                        t("srv-run-typed")
                    },
                    added: when(Some(r.created_ms)),
                    poles: r.poles,
                    worst: format!("{:.1} %", r.worst_deviation * 100.0),
                    implausible: r.worst_deviation > PLAUSIBLE_DEVIATION,
                })
                .collect(),
        }
    }
}

/// A pass as people count it: the API counts passes from 0, the pages from 1.
pub(super) fn pass_number(index: u32) -> u32 {
    index.saturating_add(1)
}

#[derive(Template)]
#[template(path = "error.html")]
pub(super) struct ErrorPage {
    pub status: u16,
    pub message: String,
}

#[derive(Template)]
#[template(path = "login.html")]
pub(super) struct LoginPage {
    pub next: String,
    pub error: Option<String>,
    pub csrf: String,
}

#[derive(Template)]
#[template(path = "password.html")]
pub(super) struct PasswordPage {
    pub chrome: Chrome,
    pub must: bool,
    pub done: bool,
    pub error: Option<String>,
    /// The page the user was on the way to (`/` for none).
    pub next: String,
}

#[derive(Template)]
#[template(path = "dashboard.html")]
pub(super) struct Dashboard {
    pub chrome: Chrome,
    /// The database's disk is below its free-space floor: bridges' messages are refused.
    pub storage_full: bool,
    pub fields: Vec<FieldItem>,
    pub implements: Vec<ImplementItem>,
    pub devices: Vec<DeviceItem>,
    pub jobs: Vec<JobItem>,
    pub calibrations: Vec<CalibrationItem>,
}

#[derive(Template)]
#[template(path = "fields.html")]
pub(super) struct FieldsPage {
    pub chrome: Chrome,
    pub fields: Vec<FieldItem>,
}

#[derive(Template)]
#[template(path = "field_new.html")]
pub(super) struct FieldNewPage {
    pub chrome: Chrome,
    pub form: FieldForm,
}

/// The field form's values: a new field's suggestions, or a field being edited.
pub(super) struct FieldForm {
    /// `POST /api/v1/fields` or `PUT /api/v1/fields/{id}`.
    pub api: String,
    pub then: String,
    pub submit: String,
    pub name: String,
    pub cell_length_m: String,
    pub cell_width_m: String,
    pub lean_deg: String,
    pub cells_along: String,
    pub cells_across: String,
    pub lat: String,
    pub lon: String,
    pub bearing: String,
    /// Reference marks, metres separated by spaces.
    pub marks: String,
    /// The row's length when given.
    pub row_length: String,
    /// The grid cannot change while a prescription is stored for it.
    pub grid_locked: bool,
}

impl FieldForm {
    pub(super) fn new_field() -> FieldForm {
        FieldForm {
            api: "POST /api/v1/fields".into(),
            then: "/fields/{id}".into(),
            submit: t("srv-create-field"),
            name: String::new(),
            cell_length_m: "40".into(),
            cell_width_m: "20".into(),
            lean_deg: "0".into(),
            cells_along: "7".into(),
            cells_across: "10".into(),
            lat: String::new(),
            lon: String::new(),
            bearing: String::new(),
            marks: String::new(),
            row_length: String::new(),
            grid_locked: false,
        }
    }

    pub(super) fn edit(f: &db::fields::FieldRow) -> FieldForm {
        let opt = |v: Option<f64>| v.map(|v| v.to_string()).unwrap_or_default();
        FieldForm {
            api: format!("PUT /api/v1/fields/{}", f.id),
            then: format!("/fields/{}", f.id),
            submit: t("srv-save-changes"),
            name: f.name.clone(),
            cell_length_m: f.cell_length_m.to_string(),
            cell_width_m: f.cell_width_m.to_string(),
            lean_deg: f.lean_deg.to_string(),
            cells_along: f.cells_along.to_string(),
            cells_across: f.cells_across.to_string(),
            lat: opt(f.origin_lat),
            lon: opt(f.origin_lon),
            bearing: opt(f.origin_bearing_deg),
            marks: f
                .marks_m()
                .unwrap_or_default()
                .iter()
                .map(f64::to_string)
                .collect::<Vec<_>>()
                .join(" "),
            row_length: opt(f.row_length_m),
            grid_locked: f.has_prescription,
        }
    }
}

#[derive(Template)]
#[template(path = "field.html")]
pub(super) struct FieldPage {
    pub chrome: Chrome,
    pub field: FieldItem,
    pub data: String,
}

#[derive(Template)]
#[template(path = "implements.html")]
pub(super) struct ImplementsPage {
    pub chrome: Chrome,
    pub implements: Vec<ImplementItem>,
    pub form: ImplementForm,
}

/// The implement form's values: a new implement's suggestions, or one being edited.
pub(super) struct ImplementForm {
    pub api: String,
    pub then: String,
    pub submit: String,
    pub name: String,
    pub width: String,
    pub wheel: String,
    /// The sensor slots: the implement's, and one more while there is room.
    pub sensors: Vec<SensorSlot>,
    pub primary: String,
    /// Seconds from a command to the rate on the ground.
    pub delay: String,
    /// The sections' widths, separated by spaces.
    pub sections: String,
}

/// One sensor of the implement form: what the API's sensor shape holds, as typed.
#[derive(Debug, Clone)]
pub(super) struct SensorSlot {
    pub name: String,
    pub pulses: String,
    /// Whether it counts the metering drive rather than the ground wheel.
    pub meter: bool,
    /// A meter's section (0-based), kept as it is.
    pub section: Option<u32>,
    /// A meter's plausibility bound, kept as it is.
    pub max_pulses_per_s: Option<u32>,
}

impl SensorSlot {
    fn of(s: &SensorSpec) -> SensorSlot {
        SensorSlot {
            name: s.name.clone(),
            pulses: match (s.kind, s.pulses_per_rev) {
                (SensorKind::Meter, 0) => String::new(),
                (_, p) => p.to_string(),
            },
            meter: s.kind == SensorKind::Meter,
            section: s.section,
            max_pulses_per_s: s.max_pulses_per_s,
        }
    }

    fn empty() -> SensorSlot {
        SensorSlot {
            name: String::new(),
            pulses: String::new(),
            meter: false,
            section: None,
            max_pulses_per_s: None,
        }
    }
}

impl ImplementForm {
    pub(super) fn new_implement() -> ImplementForm {
        ImplementForm {
            api: "POST /api/v1/implements".into(),
            then: "/implements".into(),
            submit: t("srv-add-implement"),
            name: String::new(),
            width: "3.6".into(),
            wheel: "0.62".into(),
            sensors: vec![
                SensorSlot::of(&SensorSpec::wheel("encoder", 360)),
                SensorSlot::of(&SensorSpec::wheel("proximity", 30)),
                SensorSlot::empty(),
            ],
            primary: "proximity".into(),
            delay: "0".into(),
            sections: String::new(),
        }
    }

    pub(super) fn edit(i: &db::implements::ImplementRow) -> ImplementForm {
        let specs: Vec<SensorSpec> = serde_json::from_str(&i.sensors).unwrap_or_default();
        let mut sensors: Vec<SensorSlot> = specs.iter().map(SensorSlot::of).collect();
        let slots = (sensors.len() + 1).clamp(2, wheelgrid_core::odometry::MAX_SENSORS);
        sensors.resize_with(slots.max(sensors.len()), SensorSlot::empty);
        ImplementForm {
            api: format!("PUT /api/v1/implements/{}", i.id),
            then: "/implements".into(),
            submit: t("srv-save-changes"),
            name: i.name.clone(),
            width: i.working_width_m.to_string(),
            wheel: i.wheel_diameter_m.to_string(),
            sensors,
            primary: i.primary_sensor.clone(),
            delay: i.metering_delay_s.to_string(),
            sections: section_widths(&i.sections).join(" "),
        }
    }
}

#[derive(Template)]
#[template(path = "devices.html")]
pub(super) struct DevicesPage {
    pub chrome: Chrome,
    pub devices: Vec<DeviceItem>,
}

#[derive(Template)]
#[template(path = "users.html")]
pub(super) struct UsersPage {
    pub chrome: Chrome,
    pub users: Vec<UserItem>,
    /// How long a one-time password works, in words (`72 hours`).
    pub one_time_for: String,
}

/// A user in the users table.
pub(super) struct UserItem {
    pub id: i64,
    pub username: String,
    pub role: &'static str,
    /// Whose the password is, in words: the user's, or a one-time one until when.
    pub password: String,
    /// A one-time password whose time is up: the row says to set a new one.
    pub password_expired: bool,
    pub added: When,
}

impl UserItem {
    pub(super) fn of(u: &db::users::UserRow) -> UserItem {
        UserItem {
            id: u.id,
            username: u.username.clone(),
            role: u.role.as_str(),
            password: match (u.must_change_password, u.one_time_until_ms) {
                (false, _) => t("srv-password-set"),
                (true, _) if u.one_time_expired(db::now_ms()) => t("srv-password-expired"),
                (true, Some(until)) => t1("srv-password-expires", "when", from_now(until)),
                (true, None) => t("srv-password-one-time"),
            },
            password_expired: u.one_time_expired(db::now_ms()),
            added: when(Some(u.created_ms)),
        }
    }
}

#[derive(Template)]
#[template(path = "tokens.html")]
pub(super) struct TokensPage {
    pub chrome: Chrome,
    pub tokens: Vec<TokenItem>,
}

/// One of the caller's API tokens.
pub(super) struct TokenItem {
    pub id: i64,
    pub name: String,
    pub revoked: bool,
    pub added: When,
}

impl TokenItem {
    pub(super) fn of(t: &db::tokens::TokenRow) -> TokenItem {
        TokenItem {
            id: t.id,
            name: t.name.clone(),
            revoked: t.revoked_ms.is_some(),
            added: when(Some(t.created_ms)),
        }
    }
}

#[derive(Template)]
#[template(path = "calibrations.html")]
pub(super) struct CalibrationsPage {
    pub chrome: Chrome,
    pub calibrations: Vec<CalibrationItem>,
    pub implements: Vec<ImplementItem>,
}

#[derive(Template)]
#[template(path = "calibration.html")]
pub(super) struct CalibrationPage {
    pub chrome: Chrome,
    pub cal: CalibrationDetail,
    pub devices: Vec<DeviceItem>,
    pub data: String,
}

#[derive(Template)]
#[template(path = "jobs.html")]
pub(super) struct JobsPage {
    pub chrome: Chrome,
    pub jobs: Vec<JobItem>,
    /// How many of them are archived.
    pub archived: usize,
    pub fields: Vec<FieldItem>,
    pub implements: Vec<ImplementItem>,
    pub devices: Vec<DeviceItem>,
    pub calibrations: Vec<CalibrationItem>,
    /// The products a new job may name.
    pub products: Vec<super::records::ProductItem>,
    /// The list's filter, as the form shows it.
    pub filter: super::records::JobsFilter,
    /// For the form's script: each field's row length and cell length, and the row length
    /// each calibration supports on each field.
    pub data: String,
}

#[derive(Template)]
#[template(path = "job.html")]
pub(super) struct JobPage {
    pub chrome: Chrome,
    pub job: JobItem,
    pub data: String,
}

#[derive(Template)]
#[template(path = "cab.html")]
pub(super) struct CabPage {
    pub chrome: Chrome,
    pub job: JobItem,
}

#[derive(Template)]
#[template(path = "report.html")]
pub(super) struct ReportPage {
    pub chrome: Chrome,
    pub job: JobItem,
    pub totals: Totals,
    pub agronomy: AgronomyView,
    /// Where the measured rate was off, and why (the latest stretches).
    pub off_rates: Vec<OffRateRow>,
    /// The job's measured response time, in words, when it measured one.
    pub measured_delay: Option<String>,
    /// The correction the job ran with, in words.
    pub correction: String,
    /// The slip the job learned along the row, and how far it moved the record.
    pub slip: super::slip::SlipView,
    pub calibrations: Vec<CalibrationItem>,
    /// The recompute form's starting point: the correction the job runs with.
    pub recompute: RecomputeStart,
    /// The finished job's sealed record: its version and chain head.
    pub seal: Option<crate::service::seal::SealView>,
    /// The product the job spread, with its contents, in words.
    pub product: Option<String>,
    /// The nutrients it applied (with a product).
    pub nutrients: Option<super::records::NutrientsView>,
    /// The latest version of its notes.
    pub notes: Option<super::records::NotesLine>,
    pub data: String,
}

/// The correction a job runs with, as the recompute form starts from it.
pub(super) struct RecomputeStart {
    /// The job's calibration (0: none).
    pub calibration_id: i64,
    /// The coefficient given by hand, in percent, when there is no calibration.
    pub coefficient_percent: String,
}

impl RecomputeStart {
    pub(super) fn of(row: &db::jobs::JobRow) -> RecomputeStart {
        RecomputeStart {
            calibration_id: row.calibration_id.unwrap_or(0),
            // Rounded to what a person types: 0.038 is 3.8 %, not 3.8000000000000003.
            coefficient_percent: format!(
                "{}",
                (row.coefficient.unwrap_or(0.0) * 1e8).round() / 1e6
            ),
        }
    }
}
