//! The as-applied record in the formats farm software takes back (docs/api.md): a zipped
//! Shapefile polygon layer in WGS84, one polygon a stay, and ISO 11783-10 TaskData in the
//! vocabulary of [`crate::taskdata`], which the prescription reader shares. Pure: the
//! stays and the ground each covered in, the file's bytes out.

use crate::archive::zip_files;
use crate::grid::LatLon;
use crate::job::Stay;
use crate::nutrients::Nutrients;
use crate::taskdata::{
    Quantity, TASKDATA_PATH, ddi, device, device_element, grid as grd, line_string, partfield,
    point, polygon, product, root, task, time_log, variable, zone,
};
use shapefile::dbase::{self, FieldValue, TableWriterBuilder};
use shapefile::{Point, Polygon, PolygonRing};
use std::io::Cursor;

/// The `.prj` of WGS84 longitude/latitude, as ESRI writes it.
pub const WGS84_PRJ: &str = r#"GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,298.257223563]],PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]]"#;

/// The record's attributes, in the `.dbf`'s order: name, width, decimals.
const ATTRIBUTES: [(&str, u8, u8); 8] = [
    ("pass", 6, 0),
    ("m", 6, 0),
    ("n", 6, 0),
    ("rate", 12, 3),
    ("area_ha", 14, 6),
    ("amount_kg", 14, 4),
    ("from_m", 12, 3),
    ("to_m", 12, 3),
];

/// The measured figures' attributes, after `commanded` in a layer whose stays have them
/// (dBase names have at most 10 characters): `meas_kg` is a stay's `measured_kg`,
/// `meas_rate` its `measured_rate`. `meas_rate` is wider than `rate`: a sliver of a
/// stay can measure a rate no controller is set to.
const MEASURED_ATTRIBUTES: [(&str, u8, u8); 2] = [("meas_kg", 14, 4), ("meas_rate", 18, 3)];

/// The placed extents' attributes, last in a layer whose stays have them: `pl_from_m` is
/// a stay's `placed_from_m`, `pl_to_m` its `placed_to_m` (dBase names have at most 10
/// characters).
const PLACED_ATTRIBUTES: [(&str, u8, u8); 2] = [("pl_from_m", 12, 3), ("pl_to_m", 12, 3)];

/// Whether any stay carries a placed extent: a pass met an anchor after it (a reference
/// mark, or the row's end on a field with a row length). Only then do the exports carry
/// the placed fields, so that a job on a field without anchors shows none.
pub fn has_placed<'a>(stays: impl IntoIterator<Item = &'a Stay>) -> bool {
    stays
        .into_iter()
        .any(|s| s.placed_from_m.is_some() || s.placed_to_m.is_some())
}

/// How far placing the record after the fact moved it: over the stays that carry placed
/// extents, the distance of each end from where the job had it live.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moved {
    /// The stays that carry placed extents.
    pub stays: usize,
    /// The mean `|placed - live|` over their ends (two a stay), metres.
    pub mean_m: f64,
    /// The largest, metres.
    pub max_m: f64,
}

/// How far the anchors moved the record ([`Moved`]); `None` when no stay was placed.
pub fn moved<'a>(stays: impl IntoIterator<Item = &'a Stay>) -> Option<Moved> {
    let (mut count, mut sum, mut max) = (0usize, 0.0f64, 0.0f64);
    for stay in stays {
        if stay.placed_from_m.is_none() && stay.placed_to_m.is_none() {
            continue;
        }
        let (from_m, to_m) = stay.placed_m();
        for d in [(from_m - stay.from_m).abs(), (to_m - stay.to_m).abs()] {
            if d.is_finite() {
                sum += d;
                max = max.max(d);
            }
        }
        count += 1;
    }
    (count > 0).then(|| Moved {
        stays: count,
        mean_m: sum / (2 * count) as f64,
        max_m: max,
    })
}

/// Whether any stay carries a measured figure: the job had a meter and a catch test.
/// Only then do the exports carry the measured fields, so that a job without a meter
/// shows none rather than zeros.
pub fn has_measured<'a>(stays: impl IntoIterator<Item = &'a Stay>) -> bool {
    stays
        .into_iter()
        .any(|s| s.measured_kg.is_some() || s.measured_rate.is_some())
}

/// `value` as a numeric attribute of `width` characters with `decimals` holds it; none
/// (left blank) where it is absent, not finite or too long, which the writer would cut
/// into another number.
fn fitting(value: Option<f64>, width: u8, decimals: u8) -> Option<f64> {
    value.filter(|v| {
        v.is_finite() && format!("{v:.0$}", usize::from(decimals)).len() <= usize::from(width)
    })
}

fn io_error(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// A zip of `name`.shp, .shx, .dbf and .prj: one polygon a stay, the ground it covered
/// (`corners`, counter-clockwise on the map), with its `pass`, `m`, `n`, `section` (when
/// `sectioned`), `rate`, `area_ha`, `amount_kg`, `from_m`, `to_m`, `commanded` (a
/// logical: false where the controller had another rate than the job commanded there),
/// when a stay has measured figures ([`has_measured`]) `meas_kg` and `meas_rate`, and
/// when a stay was placed after the fact ([`has_placed`]) `pl_from_m` and `pl_to_m`
/// (each blank in a stay without them). `from_m` and `to_m` are where the job had the
/// stay live; `corners` should be the placed extent's ground.
///
/// With a `note` (a line saying which sealed record the file is, and its chain head),
/// the zip holds it as `<name>.txt` beside the layer.
pub fn shapefile_zip(
    name: &str,
    stays: &[(Stay, [LatLon; 4])],
    sectioned: bool,
    note: Option<&str>,
) -> std::io::Result<Vec<u8>> {
    shapefile_zip_with(name, stays, sectioned, None, note)
}

/// The numeric attributes of a stay's nutrients (dBase names have at most 10
/// characters): kg and kg a hectare of N, P2O5, K2O and S.
pub const NUTRIENT_ATTRIBUTES: [(&str, u8, u8); 8] = [
    ("n_kg", 14, 4),
    ("n_kg_ha", 12, 3),
    ("p2o5_kg", 14, 4),
    ("p2o5_kg_ha", 12, 3),
    ("k2o_kg", 14, 4),
    ("k2o_kg_ha", 12, 3),
    ("s_kg", 14, 4),
    ("s_kg_ha", 12, 3),
];

/// [`shapefile_zip`], and with `nutrients` (one a stay, in order: a job that names a
/// product) the attributes of [`NUTRIENT_ATTRIBUTES`] last, then the character attribute
/// `nutr_from` (`measured` or `commanded`); a stay whose nutrients are `None` has them
/// blank.
pub fn shapefile_zip_with(
    name: &str,
    stays: &[(Stay, [LatLon; 4])],
    sectioned: bool,
    nutrients: Option<&[Option<Nutrients>]>,
    note: Option<&str>,
) -> std::io::Result<Vec<u8>> {
    let (mut shp, mut shx, mut dbf) = (
        Cursor::new(Vec::new()),
        Cursor::new(Vec::new()),
        Cursor::new(Vec::new()),
    );
    {
        let mut table = TableWriterBuilder::new();
        let mut attributes: Vec<(&str, u8, u8)> = ATTRIBUTES.to_vec();
        if sectioned {
            attributes.insert(3, ("section", 4, 0));
        }
        for &(field, width, decimals) in &attributes {
            let field = field.try_into().map_err(io_error)?;
            table = table.add_numeric_field(field, width, decimals);
        }
        table = table.add_logical_field("commanded".try_into().map_err(io_error)?);
        let measured = has_measured(stays.iter().map(|(stay, _)| stay));
        if measured {
            for (field, width, decimals) in MEASURED_ATTRIBUTES {
                let field = field.try_into().map_err(io_error)?;
                table = table.add_numeric_field(field, width, decimals);
            }
        }
        let placed = has_placed(stays.iter().map(|(stay, _)| stay));
        if placed {
            for (field, width, decimals) in PLACED_ATTRIBUTES {
                let field = field.try_into().map_err(io_error)?;
                table = table.add_numeric_field(field, width, decimals);
            }
        }
        if nutrients.is_some() {
            for (field, width, decimals) in NUTRIENT_ATTRIBUTES {
                let field = field.try_into().map_err(io_error)?;
                table = table.add_numeric_field(field, width, decimals);
            }
            table = table.add_character_field("nutr_from".try_into().map_err(io_error)?, 9);
        }
        let mut writer = shapefile::Writer::new(
            shapefile::ShapeWriter::with_shx(&mut shp, &mut shx),
            table.build_with_dest(&mut dbf),
        );
        for (i, (stay, corners)) in stays.iter().enumerate() {
            // An outer ring runs clockwise in a Shapefile, closed on its first point.
            let mut ring: Vec<Point> = corners
                .iter()
                .rev()
                .map(|c| Point { x: c.lon, y: c.lat })
                .collect();
            ring.push(ring[0]);
            let polygon = Polygon::new(PolygonRing::Outer(ring));
            let mut record = dbase::Record::default();
            let mut put = |field: &str, value: f64| {
                record.insert(field.to_string(), FieldValue::Numeric(Some(value)));
            };
            put("pass", f64::from(stay.pass));
            put("m", f64::from(stay.m));
            put("n", f64::from(stay.n));
            if sectioned {
                put("section", stay.section.map_or(-1.0, f64::from));
            }
            put("rate", stay.rate);
            put("area_ha", stay.area_ha);
            put("amount_kg", stay.amount_kg);
            put("from_m", stay.from_m);
            put("to_m", stay.to_m);
            record.insert(
                "commanded".to_string(),
                FieldValue::Logical(Some(stay.commanded)),
            );
            if measured {
                let [
                    (kg, kg_width, kg_decimals),
                    (rate, rate_width, rate_decimals),
                ] = MEASURED_ATTRIBUTES;
                let kg_value = fitting(stay.measured_kg, kg_width, kg_decimals);
                let rate_value = fitting(stay.measured_rate, rate_width, rate_decimals);
                record.insert(kg.to_string(), FieldValue::Numeric(kg_value));
                record.insert(rate.to_string(), FieldValue::Numeric(rate_value));
            }
            if placed {
                let [(from, width, decimals), (to, _, _)] = PLACED_ATTRIBUTES;
                let from_value = fitting(stay.placed_from_m, width, decimals);
                let to_value = fitting(stay.placed_to_m, width, decimals);
                record.insert(from.to_string(), FieldValue::Numeric(from_value));
                record.insert(to.to_string(), FieldValue::Numeric(to_value));
            }
            if let Some(all) = nutrients {
                put_nutrients(&mut record, all.get(i).copied().flatten());
            }
            writer
                .write_shape_and_record(&polygon, &record)
                .map_err(io_error)?;
        }
    }
    let mut files = vec![
        (format!("{name}.shp"), shp.into_inner()),
        (format!("{name}.shx"), shx.into_inner()),
        (format!("{name}.dbf"), dbf.into_inner()),
        (format!("{name}.prj"), WGS84_PRJ.as_bytes().to_vec()),
    ];
    if let Some(note) = note {
        files.push((format!("{name}.txt"), format!("{note}\n").into_bytes()));
    }
    zip_files(&files)
}

/// A stay's nutrients as the attributes of [`NUTRIENT_ATTRIBUTES`] and `nutr_from`,
/// blank where it has none.
fn put_nutrients(record: &mut dbase::Record, n: Option<Nutrients>) {
    let figures = n.map(|n| {
        [
            n.n_kg,
            n.n_kg_ha,
            n.p2o5_kg,
            n.p2o5_kg_ha,
            n.k2o_kg,
            n.k2o_kg_ha,
            n.s_kg,
            n.s_kg_ha,
        ]
    });
    for (k, (field, width, decimals)) in NUTRIENT_ATTRIBUTES.iter().enumerate() {
        let value = fitting(figures.map(|f| f[k]), *width, *decimals);
        record.insert(field.to_string(), FieldValue::Numeric(value));
    }
    record.insert(
        "nutr_from".to_string(),
        FieldValue::Character(n.map(|n| n.from.as_str().to_string())),
    );
}

/// A finished job as ISO 11783-10 TaskData wants it.
pub struct TaskRecord<'a> {
    /// The job's name.
    pub name: &'a str,
    /// The field's name.
    pub field_name: &'a str,
    /// The field's grid.
    pub grid: &'a crate::grid::FieldGrid,
    /// Where the field is on Earth.
    pub origin: &'a crate::grid::Origin,
    /// The prescription the job ran with.
    pub prescription: &'a crate::prescription::Prescription,
    /// Every stay, with the place on Earth where it ended (the middle of its swath's far
    /// edge, where it was placed after the fact when it was).
    pub stays: &'a [(Stay, LatLon)],
    /// When the job ended, ms since the Unix epoch: every time-log record carries it,
    /// as stays keep no clock of their own.
    pub finished_ms: i64,
    /// A line saying which sealed record this is, and its chain head: written as a
    /// comment at the top of `TASKDATA.XML`, which readers pass over.
    pub note: Option<&'a str>,
}

/// The most cells of the prescription grid the TaskData carries: its cells are made
/// coarser until there are no more.
const MAX_GRID_CELLS: f64 = 1_000_000.0;

/// The ids the written TaskData gives its one partfield, product, device, device element,
/// task, grid file and time log.
const PARTFIELD_ID: &str = "PFD1";
const PRODUCT_ID: &str = "PDT1";
const DEVICE_ID: &str = "DVC1";
const ELEMENT_ID: &str = "DET1";
const TASK_ID: &str = "TSK1";
const GRID_FILE: &str = "GRD00001";
const TIME_LOG_FILE: &str = "TLG00001";

/// A zip of `TASKDATA/TASKDATA.XML` (version 4) holding the job as a completed task: the
/// partfield and its boundary, the product, the prescription as a type-2 grid in the
/// setpoint DDI of its unit's [`Quantity`] (`GRD00001.bin`: DDI 6, mg/m², for a mass;
/// DDI 1, 0.01 mm³/m², for litres), and the record as a time log (`TLG00001.xml` and
/// `.bin`): a record a stay, at its end, with the rate the controller was set to (the
/// setpoint DDI), the running totals of product (DDI 81, kg, or DDI 80, litres) and
/// area (DDI 116, m²), the prescription control state (DDI 158: 1 where the rate was
/// the job's command for the place, 0 where the controller had another, the last it
/// was given), and, where the stay has a measured rate, that rate in the actual DDI
/// (7, mg/m², or 2, 0.01 mm³/m²): a job without a meter logs no actual rate, as it
/// measured none. Its position status is 6 (estimated: dead reckoning from the wheel).
pub fn taskdata_zip(job: &TaskRecord) -> std::io::Result<Vec<u8>> {
    let outline: Vec<LatLon> = job
        .grid
        .outline()
        .iter()
        .map(|p| job.origin.to_lat_lon(*p))
        .collect();
    let quantity = Quantity::of_unit(job.prescription.unit());
    let grid = PrescriptionGrid::of(job, quantity, &outline);
    let logged = Logged {
        quantity,
        measured: has_measured(job.stays.iter().map(|(s, _)| s)),
    };
    let mut xml = Xml::new();
    if let Some(note) = job.note {
        xml.comment(note);
    }
    xml.open(
        root::TAG,
        &[
            (root::VERSION_MAJOR, "4".into()),
            (root::VERSION_MINOR, "3".into()),
            (root::MANUFACTURER, "wheelgrid".into()),
            (root::SOFTWARE_VERSION, env!("CARGO_PKG_VERSION").into()),
            (root::TRANSFER_ORIGIN, "2".into()),
        ],
    );
    partfield(&mut xml, job, &outline);
    xml.empty(
        product::TAG,
        &[
            (product::ID, PRODUCT_ID.into()),
            (
                product::DESIGNATOR,
                format!("product ({})", job.prescription.unit()),
            ),
        ],
    );
    device(&mut xml);
    task(&mut xml, job, quantity, &grid);
    xml.close(root::TAG);
    zip_files(&[
        (TASKDATA_PATH.into(), xml.into_bytes()),
        (format!("TASKDATA/{GRID_FILE}.bin"), grid.bin),
        (
            format!("TASKDATA/{TIME_LOG_FILE}.xml"),
            time_log_header(&logged),
        ),
        (
            format!("TASKDATA/{TIME_LOG_FILE}.bin"),
            time_log(job, &logged),
        ),
    ])
}

/// The partfield and its boundary, `outline` on Earth.
fn partfield(xml: &mut Xml, job: &TaskRecord, outline: &[LatLon]) {
    let area_m2 = (job.grid.area_ha() * 10_000.0).round();
    xml.open(
        partfield::TAG,
        &[
            (partfield::ID, PARTFIELD_ID.into()),
            (partfield::DESIGNATOR, job.field_name.into()),
            (partfield::AREA, area_m2.to_string()),
        ],
    );
    xml.open(polygon::TAG, &[(polygon::TYPE, "1".into())]);
    xml.open(line_string::TAG, &[(line_string::TYPE, "1".into())]);
    for p in outline.iter().chain(outline.first()) {
        xml.empty(
            point::TAG,
            &[
                (point::TYPE, "2".into()),
                (point::NORTH, format!("{:.9}", p.lat)),
                (point::EAST, format!("{:.9}", p.lon)),
            ],
        );
    }
    xml.close(line_string::TAG);
    xml.close(polygon::TAG);
    xml.close(partfield::TAG);
}

/// The one device, wheelgrid's implement, with its one element.
fn device(xml: &mut Xml) {
    xml.open(
        device::TAG,
        &[
            (device::ID, DEVICE_ID.into()),
            (device::DESIGNATOR, "wheelgrid".into()),
            (device::CLIENT_NAME, "A00086000B0A0000".into()),
            (device::STRUCTURE_LABEL, "00000000000000".into()),
            (device::LOCALIZATION_LABEL, "FF000000006E6C".into()),
        ],
    );
    xml.empty(
        device_element::TAG,
        &[
            (device_element::ID, ELEMENT_ID.into()),
            (device_element::OBJECT_ID, "1".into()),
            (device_element::TYPE, "1".into()),
            (device_element::DESIGNATOR, "implement".into()),
            (device_element::NUMBER, "0".into()),
            (device_element::PARENT, "0".into()),
        ],
    );
    xml.close(device::TAG);
}

/// The completed task: its zones (0 out of the field, 1 the grid's), its grid and its
/// time log.
fn task(xml: &mut Xml, job: &TaskRecord, quantity: Quantity, grid: &PrescriptionGrid) {
    xml.open(
        task::TAG,
        &[
            (task::ID, TASK_ID.into()),
            (task::DESIGNATOR, job.name.into()),
            (task::PARTFIELD, PARTFIELD_ID.into()),
            (task::STATUS, "4".into()),
            (task::OUT_OF_FIELD_ZONE, "0".into()),
        ],
    );
    for code in ["0", "1"] {
        xml.open(zone::TAG, &[(zone::CODE, code.into())]);
        xml.empty(
            variable::TAG,
            &[
                (variable::DDI, ddi::hex(quantity.setpoint_ddi())),
                (variable::VALUE, "0".into()),
                (variable::PRESENTATION, PRODUCT_ID.into()),
            ],
        );
        xml.close(zone::TAG);
    }
    xml.empty(
        grd::TAG,
        &[
            (grd::MIN_NORTH, format!("{:.9}", grid.lat0)),
            (grd::MIN_EAST, format!("{:.9}", grid.lon0)),
            (grd::CELL_NORTH, format!("{:.12}", grid.d_lat)),
            (grd::CELL_EAST, format!("{:.12}", grid.d_lon)),
            (grd::COLUMNS, grid.columns.to_string()),
            (grd::ROWS, grid.rows.to_string()),
            (grd::FILE, GRID_FILE.into()),
            (grd::FILE_LENGTH, grid.bin.len().to_string()),
            (grd::TYPE, "2".into()),
            (grd::ZONE, "1".into()),
        ],
    );
    xml.empty(
        time_log::TAG,
        &[
            (time_log::FILE, TIME_LOG_FILE.into()),
            (time_log::TYPE, "1".into()),
        ],
    );
    xml.close(task::TAG);
}

/// The prescription as a type-2 grid over the field's box on Earth: each grid cell the
/// rate of the field cell under its centre in its quantity's setpoint DDI, 0 outside
/// the field.
struct PrescriptionGrid {
    lat0: f64,
    lon0: f64,
    d_lat: f64,
    d_lon: f64,
    columns: usize,
    rows: usize,
    bin: Vec<u8>,
}

impl PrescriptionGrid {
    fn of(job: &TaskRecord, quantity: Quantity, outline: &[LatLon]) -> Self {
        let (lat0, lat1) = outline
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.lat), b.max(p.lat))
            });
        let (lon0, lon1) = outline
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                (a.min(p.lon), b.max(p.lon))
            });
        let metres_per_deg_lat = 111_320.0;
        let metres_per_deg_lon = 111_320.0 * job.origin.lat.to_radians().cos().max(1e-6);
        let mut cell_m = job.grid.cell_length_m().min(job.grid.column_width_m()) / 2.0;
        let size = |cell_m: f64| {
            (
                (((lon1 - lon0) * metres_per_deg_lon) / cell_m)
                    .ceil()
                    .max(1.0),
                (((lat1 - lat0) * metres_per_deg_lat) / cell_m)
                    .ceil()
                    .max(1.0),
            )
        };
        while size(cell_m).0 * size(cell_m).1 > MAX_GRID_CELLS {
            cell_m *= 2.0;
        }
        let (columns, rows) = size(cell_m);
        let (columns, rows) = (columns as usize, rows as usize);
        let (d_lat, d_lon) = (cell_m / metres_per_deg_lat, cell_m / metres_per_deg_lon);
        let mut bin = Vec::with_capacity(columns * rows * 4);
        for row in 0..rows {
            for column in 0..columns {
                let centre = LatLon {
                    lat: lat0 + (row as f64 + 0.5) * d_lat,
                    lon: lon0 + (column as f64 + 0.5) * d_lon,
                };
                let rate = job
                    .grid
                    .cell_under(job.origin.to_local(centre))
                    .and_then(|cell| job.prescription.rate(cell))
                    .unwrap_or(0.0);
                let value =
                    job.prescription.rate_unit().metric_rate(rate) * quantity.per_unit_per_ha();
                bin.extend_from_slice(&(value.round() as i32).to_le_bytes());
            }
        }
        PrescriptionGrid {
            lat0,
            lon0,
            d_lat,
            d_lon,
            columns,
            rows,
            bin,
        }
    }
}

/// What each time-log record holds, in the order of the header's values: the setpoint
/// rate, the running totals of product and area and the prescription control state,
/// and the measured rate last, in a job with measured figures (a stay without one
/// leaves it out of its record: a record lists the values it has).
struct Logged {
    quantity: Quantity,
    measured: bool,
}

impl Logged {
    /// The DDIs, in the header's order.
    fn ddis(&self) -> Vec<u16> {
        let q = self.quantity;
        let mut ddis = vec![
            q.setpoint_ddi(),
            q.total_ddi(),
            ddi::TOTAL_AREA,
            ddi::PRESCRIPTION_CONTROL_STATE,
        ];
        if self.measured {
            ddis.push(q.actual_ddi());
        }
        ddis
    }
}

/// The time log's header: each record's time, position and [`Logged`] values.
fn time_log_header(logged: &Logged) -> Vec<u8> {
    let mut xml = Xml::new();
    xml.open(
        time_log::TIME,
        &[
            (time_log::TIME_START, String::new()),
            (time_log::TIME_TYPE, "4".into()),
        ],
    );
    let [north, east, status] = time_log::POSITION_FIELDS;
    xml.empty(
        time_log::POSITION,
        &[
            (north, String::new()),
            (east, String::new()),
            (status, String::new()),
        ],
    );
    for logged in logged.ddis() {
        xml.empty(
            time_log::VALUE,
            &[
                (time_log::VALUE_DDI, ddi::hex(logged)),
                (time_log::VALUE_VALUE, String::new()),
                (time_log::VALUE_ELEMENT, ELEMENT_ID.into()),
            ],
        );
    }
    xml.close(time_log::TIME);
    xml.into_bytes()
}

/// A value as a time-log record holds it, a whole number of its DDI's resolution; none
/// where it does not fit, which no reader could tell from a true figure if clamped.
fn whole(value: f64) -> Option<i32> {
    let value = value.round();
    (value.is_finite() && value >= f64::from(i32::MIN) && value <= f64::from(i32::MAX))
        .then_some(value as i32)
}

/// The time log's records: one a stay, at its end, as the header lists them.
fn time_log(job: &TaskRecord, logged: &Logged) -> Vec<u8> {
    // The ISO clock: ms since midnight and days since 1980-01-01, UTC.
    let since_1980_ms = job.finished_ms - 315_532_800_000;
    let days = since_1980_ms
        .div_euclid(86_400_000)
        .clamp(0, i64::from(u16::MAX)) as u16;
    let ms = since_1980_ms.rem_euclid(86_400_000) as u32;
    // The DDIs are metric: a rate in lb/ac is written as the mg/m² it is.
    let unit = job.prescription.rate_unit();
    let scale = logged.quantity.per_unit_per_ha() * unit.metric_rate(1.0);
    let mut log = Vec::with_capacity(job.stays.len() * 43);
    let (mut amount_kg, mut area_m2) = (0.0, 0.0);
    for (stay, at) in job.stays {
        amount_kg += unit.metric_amount(stay.amount_kg);
        area_m2 += stay.area_ha * 10_000.0;
        log.extend_from_slice(&ms.to_le_bytes());
        log.extend_from_slice(&days.to_le_bytes());
        log.extend_from_slice(&((at.lat * 1e7).round() as i32).to_le_bytes());
        log.extend_from_slice(&((at.lon * 1e7).round() as i32).to_le_bytes());
        // Position status 6, estimated (dead reckoning): from the wheel, not a GNSS fix.
        log.push(6);
        let control = if stay.commanded { 1.0 } else { 0.0 };
        // The figures a stay always has keep the clamped whole number they always had;
        // the measured rate is there only when it is a true one.
        let mut values: Vec<i32> = [stay.rate * scale, amount_kg, area_m2, control]
            .iter()
            .map(|v| v.round() as i32)
            .collect();
        if logged.measured
            && let Some(measured) = stay.measured_rate.and_then(|r| whole(r * scale))
        {
            values.push(measured);
        }
        log.push(values.len() as u8);
        for (index, value) in values.iter().enumerate() {
            log.push(index as u8);
            log.extend_from_slice(&value.to_le_bytes());
        }
    }
    log
}

/// An XML document written element by element, indented two spaces a level, every
/// attribute value escaped.
struct Xml {
    text: String,
    depth: usize,
}

impl Xml {
    fn new() -> Self {
        Xml {
            text: "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n".into(),
            depth: 0,
        }
    }

    fn start(&mut self, tag: &str, attributes: &[(&str, String)]) {
        self.text.push_str(&"  ".repeat(self.depth));
        self.text.push('<');
        self.text.push_str(tag);
        for (name, value) in attributes {
            self.text.push(' ');
            self.text.push_str(name);
            self.text.push_str("=\"");
            self.text.push_str(&escaped(value));
            self.text.push('"');
        }
    }

    /// `<tag ...>`, its children to follow.
    fn open(&mut self, tag: &str, attributes: &[(&str, String)]) {
        self.start(tag, attributes);
        self.text.push_str(">\n");
        self.depth += 1;
    }

    /// `<tag .../>`.
    fn empty(&mut self, tag: &str, attributes: &[(&str, String)]) {
        self.start(tag, attributes);
        self.text.push_str("/>\n");
    }

    /// `<!-- text -->`, with any `--` (which a comment cannot hold) spaced apart.
    fn comment(&mut self, text: &str) {
        self.text.push_str("<!-- ");
        self.text.push_str(&escaped(text).replace("--", "- -"));
        self.text.push_str(" -->\n");
    }

    /// `</tag>`.
    fn close(&mut self, tag: &str) {
        self.depth = self.depth.saturating_sub(1);
        self.text.push_str(&"  ".repeat(self.depth));
        self.text.push_str("</");
        self.text.push_str(tag);
        self.text.push_str(">\n");
    }

    fn into_bytes(self) -> Vec<u8> {
        self.text.into_bytes()
    }
}

/// `value` as an attribute holds it. Names and units are refused with control
/// characters now, but a record kept from before may hold one, which XML 1.0 cannot
/// carry even escaped.
fn escaped(value: &str) -> String {
    value
        .chars()
        .map(|c| match c {
            '\t' | '\n' | '\r' => c,
            c if c.is_control() => '\u{FFFD}',
            c => c,
        })
        .collect::<String>()
        .replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{FieldGrid, GridSpec, Origin};

    /// A stay of pass 0 in cell (`m`, 1): 40 m of a 3.6 m swath at `rate`, with the
    /// meter's figures given.
    fn stay(m: u32, rate: f64, measured: (Option<f64>, Option<f64>)) -> Stay {
        let area_ha = 40.0 * 3.6 / 10_000.0;
        Stay {
            pass: 0,
            m,
            n: 1,
            from_m: f64::from(m - 1) * 40.0,
            to_m: f64::from(m) * 40.0,
            area_ha,
            rate,
            amount_kg: rate * area_ha,
            section: None,
            commanded: true,
            measured_kg: measured.0,
            measured_rate: measured.1,
            placed_from_m: None,
            placed_to_m: None,
        }
    }

    fn square() -> [LatLon; 4] {
        [(0.0, 0.0), (0.0, 1e-4), (1e-4, 1e-4), (1e-4, 0.0)].map(|(lat, lon)| LatLon {
            lat: 52.0 + lat,
            lon: 5.0 + lon,
        })
    }

    /// The `.dbf` of a written layer: its attribute names and records.
    fn dbf_of(stays: &[Stay]) -> (Vec<String>, Vec<dbase::Record>) {
        let placed: Vec<_> = stays.iter().map(|s| (*s, square())).collect();
        let zip = shapefile_zip("layer", &placed, false, None).expect("zip");
        let entries = crate::archive::unzip(&zip).expect("unzips");
        let dbf = entries
            .iter()
            .find(|e| e.path == "layer.dbf")
            .expect("a .dbf");
        let mut reader = dbase::Reader::new(Cursor::new(dbf.bytes.as_slice())).expect("reads");
        let names = reader
            .fields()
            .iter()
            .map(|f| f.name().to_string())
            .collect();
        (names, reader.read().expect("records"))
    }

    fn numeric(record: &dbase::Record, name: &str) -> Option<f64> {
        match record.get(name) {
            Some(FieldValue::Numeric(value)) => *value,
            other => panic!("{name} is {other:?}"),
        }
    }

    #[test]
    fn a_layer_whose_stays_were_measured_carries_meas_kg_and_meas_rate() {
        let (names, records) = dbf_of(&[
            stay(1, 150.0, (Some(2.0304), Some(141.0))),
            // A section without a meter beside one with: blank, not 0.
            stay(2, 160.0, (None, None)),
            // A sliver's rate too long for the attribute is left blank, not cut.
            stay(3, 170.0, (Some(0.5), Some(1e20))),
        ]);
        assert_eq!(
            names,
            [
                "pass",
                "m",
                "n",
                "rate",
                "area_ha",
                "amount_kg",
                "from_m",
                "to_m",
                "commanded",
                "meas_kg",
                "meas_rate"
            ]
        );
        let read: Vec<_> = records
            .iter()
            .map(|r| (numeric(r, "meas_kg"), numeric(r, "meas_rate")))
            .collect();
        assert_eq!(
            read,
            [(Some(2.0304), Some(141.0)), (None, None), (Some(0.5), None)]
        );
        assert_eq!(numeric(&records[1], "rate"), Some(160.0));
    }

    #[test]
    fn a_layer_without_measured_figures_has_no_measured_attribute() {
        let (names, records) =
            dbf_of(&[stay(1, 150.0, (None, None)), stay(2, 160.0, (None, None))]);
        assert_eq!(records.len(), 2);
        assert!(!names.iter().any(|n| n.starts_with("meas")), "{names:?}");
        assert!(!has_measured(&[stay(1, 150.0, (None, None))]));
        assert!(has_measured(&[stay(1, 150.0, (Some(0.0), None))]));
    }

    #[test]
    fn a_layer_whose_stays_were_placed_carries_their_placed_extents_last() {
        let mut placed = stay(1, 150.0, (None, None));
        (placed.placed_from_m, placed.placed_to_m) = (Some(1.25), Some(41.5));
        let (names, records) = dbf_of(&[placed, stay(2, 160.0, (None, None))]);
        assert_eq!(
            names[names.len() - 3..],
            ["commanded", "pl_from_m", "pl_to_m"]
        );
        let read: Vec<_> = records
            .iter()
            .map(|r| (numeric(r, "pl_from_m"), numeric(r, "pl_to_m")))
            .collect();
        // A stay no anchor placed is blank, not its live extent under another name.
        assert_eq!(read, [(Some(1.25), Some(41.5)), (None, None)]);
        assert_eq!(numeric(&records[0], "from_m"), Some(0.0));
        let (names, _) = dbf_of(&[stay(1, 150.0, (None, None))]);
        assert!(!names.iter().any(|n| n.starts_with("pl_")), "{names:?}");
    }

    #[test]
    fn moved_is_over_the_placed_stays_ends_only() {
        let live = stay(1, 150.0, (None, None));
        assert_eq!(moved(&[live]), None);
        let mut a = stay(1, 150.0, (None, None));
        (a.placed_from_m, a.placed_to_m) = (Some(0.0), Some(41.0));
        let mut b = stay(2, 150.0, (None, None));
        (b.placed_from_m, b.placed_to_m) = (Some(41.0), Some(83.0));
        assert_eq!(
            moved(&[a, live, b]),
            Some(Moved {
                stays: 2,
                mean_m: (0.0 + 1.0 + 1.0 + 3.0) / 4.0,
                max_m: 3.0,
            })
        );
    }

    /// What a TaskData zip holds, as the tests look at it.
    struct Written {
        /// The time log header's DDIs, in order.
        ddis: Vec<u16>,
        /// Each record's values, by DDI.
        records: Vec<Vec<(u16, i32)>>,
        /// `TASKDATA.XML`.
        xml: String,
        /// The prescription grid's highest cell.
        highest: i32,
    }

    /// The TaskData of a finished job of `stays` on a 2 x 2 field, its prescription
    /// uniform in `unit`.
    fn time_log_of(unit: &str, stays: &[Stay]) -> Written {
        let grid = FieldGrid::new(GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 3.6,
            lean_deg: 0.0,
            cells_along: 2,
            cells_across: 2,
        })
        .expect("grid");
        let prescription =
            crate::prescription::Prescription::uniform(&grid, unit, 150.0, 1e4).expect("ok");
        let ends: Vec<_> = stays.iter().map(|s| (*s, square()[0])).collect();
        let zip = taskdata_zip(&TaskRecord {
            name: "spring",
            field_name: "North 12",
            grid: &grid,
            origin: &Origin {
                lat: 52.0,
                lon: 5.0,
                bearing_deg: 0.0,
            },
            prescription: &prescription,
            stays: &ends,
            finished_ms: 1_700_000_000_000,
            note: None,
        })
        .expect("zip");
        let entries = crate::archive::unzip(&zip).expect("unzips");
        let file = |path: &str| {
            entries
                .iter()
                .find(|e| e.path == path)
                .unwrap_or_else(|| panic!("{path}"))
                .bytes
                .clone()
        };
        let header = String::from_utf8(file("TASKDATA/TLG00001.xml")).expect("UTF-8");
        let document = roxmltree::Document::parse(&header).expect("XML");
        let ddis: Vec<u16> = document
            .descendants()
            .filter(|n| n.has_tag_name(time_log::VALUE))
            .map(|n| ddi::parse(n.attribute(time_log::VALUE_DDI).expect("A")).expect("a DDI"))
            .collect();
        let bin = file("TASKDATA/TLG00001.bin");
        let mut records = Vec::new();
        let mut at = 0;
        while at < bin.len() {
            // Time (4 + 2), north and east (4 + 4), status (1), then the values.
            at += 15;
            let count = usize::from(bin[at]);
            at += 1;
            let mut values = Vec::new();
            for _ in 0..count {
                let index = usize::from(bin[at]);
                let value = i32::from_le_bytes(bin[at + 1..at + 5].try_into().expect("4 bytes"));
                values.push((ddis[index], value));
                at += 5;
            }
            records.push(values);
        }
        let xml = String::from_utf8(file(TASKDATA_PATH)).expect("UTF-8");
        let highest = file("TASKDATA/GRD00001.bin")
            .chunks(4)
            .map(|c| i32::from_le_bytes(c.try_into().expect("4 bytes")))
            .max()
            .expect("cells");
        Written {
            ddis,
            records,
            xml,
            highest,
        }
    }

    #[test]
    fn the_time_log_carries_the_measured_rate_as_actual_and_the_commanded_as_setpoint() {
        let stays = [
            stay(1, 150.0, (Some(2.0304), Some(141.0))),
            stay(2, 160.0, (None, None)),
            stay(1, 150.0, (Some(9.0), Some(1e9))),
        ];
        let Written {
            ddis,
            records,
            xml,
            highest,
        } = time_log_of("kg/ha", &stays);
        assert_eq!(ddis, [6, 81, 116, 158, 7]);
        // kg/ha in mg/m²: x 100. The second stay measured nothing and the third's rate
        // does not fit the record: neither has an actual rate.
        assert_eq!(
            records[0],
            [(6, 15_000), (81, 2), (116, 144), (158, 1), (7, 14_100)]
        );
        assert_eq!(records[1], [(6, 16_000), (81, 4), (116, 288), (158, 1)]);
        assert_eq!(records[2], [(6, 15_000), (81, 7), (116, 432), (158, 1)]);
        assert!(xml.contains(r#"<PDV A="0006""#), "{xml}");
        assert_eq!(highest, 15_000, "the prescription's 150 kg/ha in mg/m²");
    }

    #[test]
    fn a_job_without_measured_figures_logs_no_actual_rate() {
        let stays = [stay(1, 150.0, (None, None)), stay(2, 160.0, (None, None))];
        let Written { ddis, records, .. } = time_log_of("kg/ha", &stays);
        assert_eq!(ddis, [6, 81, 116, 158]);
        assert!(records.iter().all(|r| r.len() == 4), "{records:?}");
    }

    #[test]
    fn litres_are_logged_in_the_volume_ddis_at_their_resolution() {
        // 1 l/ha = 100 mm³/m², which DDIs 1 and 2 count in hundredths: 10,000.
        let stays = [stay(1, 150.0, (Some(2.0), Some(138.9)))];
        let Written {
            ddis,
            records,
            xml,
            highest,
        } = time_log_of("L/ha", &stays);
        assert_eq!(ddis, [1, 80, 116, 158, 2]);
        assert_eq!(
            records[0],
            [
                (1, 1_500_000),
                (80, 2),
                (116, 144),
                (158, 1),
                (2, 1_389_000)
            ]
        );
        assert!(xml.contains(r#"<PDV A="0001""#), "{xml}");
        assert_eq!(highest, 1_500_000, "the prescription's 150 l/ha");
    }

    #[test]
    fn a_control_character_kept_from_before_still_makes_well_formed_taskdata() {
        let grid = FieldGrid::new(GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 20.0,
            lean_deg: 0.0,
            cells_along: 2,
            cells_across: 2,
        })
        .expect("grid");
        let prescription = crate::prescription::Prescription::uniform(&grid, "kg/ha", 150.0, 1e3)
            .expect("prescription");
        let zip = taskdata_zip(&TaskRecord {
            name: "spring\u{7} <top-dress>",
            field_name: "North\u{1b}[31m 12",
            grid: &grid,
            origin: &Origin {
                lat: 52.0,
                lon: 5.0,
                bearing_deg: 0.0,
            },
            prescription: &prescription,
            stays: &[],
            finished_ms: 1_700_000_000_000,
            note: Some("wheelgrid sealed record: job 1, version 1, chain head 00ff -- end"),
        })
        .expect("zip");
        let entries = crate::archive::unzip(&zip).expect("unzips");
        let xml = entries
            .iter()
            .find(|e| e.path == "TASKDATA/TASKDATA.XML")
            .expect("TASKDATA.XML");
        let text = std::str::from_utf8(&xml.bytes).expect("UTF-8");
        let document = roxmltree::Document::parse(text).expect("well-formed XML");
        let task = document
            .descendants()
            .find(|n| n.has_tag_name("TSK"))
            .expect("a task");
        assert_eq!(task.attribute("B"), Some("spring\u{FFFD} <top-dress>"));
        // The note is a comment before the root, its `--` spaced apart.
        assert!(text.contains(
            "<!-- wheelgrid sealed record: job 1, version 1, chain head 00ff - - end -->\n<ISO11783_TaskData"
        ));
    }
}
