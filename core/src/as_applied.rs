//! The as-applied record in the formats farm software takes back (docs/api.md): a zipped
//! Shapefile polygon layer in WGS84, one polygon a stay. Pure: the stays and the ground
//! each covered in, the file's bytes out.

use crate::archive::zip_files;
use crate::grid::LatLon;
use crate::job::Stay;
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

fn io_error(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// A zip of `name`.shp, .shx, .dbf and .prj: one polygon a stay, the ground it covered
/// (`corners`, counter-clockwise on the map), with its `pass`, `m`, `n`, `section` (when
/// `sectioned`), `rate`, `area_ha`, `amount_kg`, `from_m`, `to_m` and `commanded` (a
/// logical: false where the controller had another rate than the job commanded there).
pub fn shapefile_zip(
    name: &str,
    stays: &[(Stay, [LatLon; 4])],
    sectioned: bool,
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
        let mut writer = shapefile::Writer::new(
            shapefile::ShapeWriter::with_shx(&mut shp, &mut shx),
            table.build_with_dest(&mut dbf),
        );
        for (stay, corners) in stays {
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
            writer
                .write_shape_and_record(&polygon, &record)
                .map_err(io_error)?;
        }
    }
    zip_files(&[
        (format!("{name}.shp"), shp.into_inner()),
        (format!("{name}.shx"), shx.into_inner()),
        (format!("{name}.dbf"), dbf.into_inner()),
        (format!("{name}.prj"), WGS84_PRJ.as_bytes().to_vec()),
    ])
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
    /// Every stay, with the place on Earth where it ended (the middle of its swath).
    pub stays: &'a [(Stay, LatLon)],
    /// When the job ended, ms since the Unix epoch: every time-log record carries it,
    /// as stays keep no clock of their own.
    pub finished_ms: i64,
}

/// The most cells of the prescription grid the TaskData carries: its cells are made
/// coarser until there are no more.
const MAX_GRID_CELLS: f64 = 1_000_000.0;

/// A zip of `TASKDATA/TASKDATA.XML` (version 4) holding the job as a completed task: the
/// partfield and its boundary, the product, the prescription as a type-2 grid in DDI 6
/// (`GRD00001.bin`), and the record as a time log (`TLG00001.xml` and `.bin`): a record
/// a stay, at its end, with the actual rate (DDI 7, mg/m²), the running totals of
/// product (DDI 81, kg) and area (DDI 116, m²), and the prescription control state (DDI
/// 158: 1 where the rate was the job's command for the place, 0 where the controller
/// had another, the last it was given), its position status 6 (estimated: dead
/// reckoning from the wheel).
pub fn taskdata_zip(job: &TaskRecord) -> std::io::Result<Vec<u8>> {
    use std::fmt::Write;
    // Names and units are refused with control characters now, but a record kept from
    // before may hold one, which XML 1.0 cannot carry even escaped.
    let esc = |s: &str| {
        s.chars()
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
    };
    let outline: Vec<LatLon> = job
        .grid
        .outline()
        .iter()
        .map(|p| job.origin.to_lat_lon(*p))
        .collect();
    let mut xml = String::new();
    let area_m2 = (job.grid.area_ha() * 10_000.0).round();
    let _ = write!(
        xml,
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<ISO11783_TaskData VersionMajor=\"4\" \
         VersionMinor=\"3\" ManagementSoftwareManufacturer=\"wheelgrid\" \
         ManagementSoftwareVersion=\"{}\" DataTransferOrigin=\"2\">\n",
        env!("CARGO_PKG_VERSION")
    );
    let _ = write!(
        xml,
        "  <PFD A=\"PFD1\" C=\"{}\" D=\"{area_m2}\">\n    <PLN A=\"1\">\n      <LSG A=\"1\">\n",
        esc(job.field_name)
    );
    for p in outline.iter().chain(outline.first()) {
        let _ = writeln!(
            xml,
            "        <PNT A=\"2\" C=\"{:.9}\" D=\"{:.9}\"/>",
            p.lat, p.lon
        );
    }
    xml.push_str("      </LSG>\n    </PLN>\n  </PFD>\n");
    let _ = writeln!(
        xml,
        "  <PDT A=\"PDT1\" B=\"product ({})\"/>",
        esc(job.prescription.unit())
    );
    xml.push_str(
        "  <DVC A=\"DVC1\" B=\"wheelgrid\" D=\"A00086000B0A0000\" F=\"00000000000000\" \
         G=\"FF000000006E6C\">\n    <DET A=\"DET1\" B=\"1\" C=\"1\" D=\"implement\" E=\"0\" \
         F=\"0\"/>\n  </DVC>\n",
    );
    // The prescription as a type-2 grid over the field's box on Earth: each grid cell
    // the rate of the field cell under its centre, 0 outside the field.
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
    let mut grid_bin = Vec::with_capacity(columns * rows * 4);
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
            // kg/ha to mg/m²: x 100.
            grid_bin.extend_from_slice(&((rate * 100.0).round() as i32).to_le_bytes());
        }
    }
    let _ = write!(
        xml,
        "  <TSK A=\"TSK1\" B=\"{}\" E=\"PFD1\" G=\"4\" J=\"0\">\n    <TZN A=\"0\">\n      \
         <PDV A=\"0006\" B=\"0\" E=\"PDT1\"/>\n    </TZN>\n    <TZN A=\"1\">\n      <PDV \
         A=\"0006\" B=\"0\" E=\"PDT1\"/>\n    </TZN>\n    <GRD A=\"{lat0:.9}\" B=\"{lon0:.9}\" \
         C=\"{d_lat:.12}\" D=\"{d_lon:.12}\" E=\"{columns}\" F=\"{rows}\" G=\"GRD00001\" \
         H=\"{}\" I=\"2\" J=\"1\"/>\n    <TLG A=\"TLG00001\" C=\"1\"/>\n  </TSK>\n</ISO11783_TaskData>\n",
        esc(job.name),
        grid_bin.len()
    );
    let header = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<TIM A=\"\" D=\"4\">\n  <PTN A=\"\" \
                  B=\"\" D=\"\"/>\n  <DLV A=\"0007\" B=\"\" C=\"DET1\"/>\n  <DLV A=\"0051\" B=\"\" \
                  C=\"DET1\"/>\n  <DLV A=\"0074\" B=\"\" C=\"DET1\"/>\n  <DLV A=\"009E\" B=\"\" \
                  C=\"DET1\"/>\n</TIM>\n";
    // The ISO clock: ms since midnight and days since 1980-01-01, UTC.
    let since_1980_ms = job.finished_ms - 315_532_800_000;
    let days = since_1980_ms
        .div_euclid(86_400_000)
        .clamp(0, i64::from(u16::MAX)) as u16;
    let ms = since_1980_ms.rem_euclid(86_400_000) as u32;
    let mut log = Vec::with_capacity(job.stays.len() * 38);
    let (mut amount_kg, mut area_m2) = (0.0, 0.0);
    for (stay, at) in job.stays {
        amount_kg += stay.amount_kg;
        area_m2 += stay.area_ha * 10_000.0;
        log.extend_from_slice(&ms.to_le_bytes());
        log.extend_from_slice(&days.to_le_bytes());
        log.extend_from_slice(&((at.lat * 1e7).round() as i32).to_le_bytes());
        log.extend_from_slice(&((at.lon * 1e7).round() as i32).to_le_bytes());
        // Position status 6, estimated (dead reckoning): from the wheel, not a GNSS fix.
        log.push(6);
        log.push(4);
        let control = if stay.commanded { 1.0 } else { 0.0 };
        for (index, value) in [stay.rate * 100.0, amount_kg, area_m2, control]
            .iter()
            .enumerate()
        {
            log.push(index as u8);
            log.extend_from_slice(&(value.round() as i32).to_le_bytes());
        }
    }
    zip_files(&[
        ("TASKDATA/TASKDATA.XML".into(), xml.into_bytes()),
        ("TASKDATA/GRD00001.bin".into(), grid_bin),
        ("TASKDATA/TLG00001.xml".into(), header.as_bytes().to_vec()),
        ("TASKDATA/TLG00001.bin".into(), log),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{FieldGrid, GridSpec, Origin};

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
    }
}
