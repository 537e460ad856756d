//! Prescriptions from ISO 11783-10 TaskData (ISOXML, docs/api.md): `TASKDATA.XML`, zipped
//! with its binary files or alone, version 3 or 4.
//!
//! The task read is the first one, or the one `task` names (`TSK1`). Its rates come from
//! its grid (`GRD`): type 1 holds a treatment-zone code a cell, type 2 a value a cell for
//! each process-data variable of the grid's zone; or, without a grid, from its treatment
//! zones' polygons (`TZN` with `PLN`). Each field cell takes the value at its centre,
//! brought onto Earth through the field's origin: for a grid, the grid cell the centre
//! falls in; for zones, the polygon that holds it (placed as GeoJSON is, two zones of
//! different rates over one centre being a problem). A centre outside the grid or every
//! zone takes the task's out-of-field zone (`OutOfFieldTreatmentZoneCode`) or its default
//! zone, else 0: that value is the prescription's `default_rate`.
//!
//! The setpoint is the first process-data variable in DDI 6 (mass per area, mg/m²,
//! read as kg/ha: 1 mg/m² = 0.01 kg/ha), DDI 1 (volume per area, mm³/m², read as l/ha,
//! the same factor) or DDI 11 (count per area, /m², read as count/ha). XML with a DTD or
//! entities is refused (roxmltree's default), as is a grid whose size disagrees with its
//! binary file. Problems name the element (`TSK[TSK1]/GRD`).
//!
//! What a file may cost (docs/security.md): the zip is read within the archive's limits
//! ([`crate::archive`]); `TASKDATA.XML` may be at most [`MAX_XML_BYTES`] (8 MiB) and
//! [`MAX_XML_NODES`] (1,000,000) nodes, both refused as too large before or while the
//! tree is built, so reading it holds at most some 130 MB whatever it is made of
//! (measured by `core/tests/placer_memory.rs`: 76 MB for a million empty elements,
//! 130 MB for 8 MiB of attributes); the treatment zones' polygons may have at most
//! [`MAX_VERTICES`] points in all, as a Shapefile's. A type 1 grid reads each code's
//! setpoint once, however many cells name it, so a grid costs its cells. The grid's
//! cells, the zones and the placement look at [`cancel::requested`] (every
//! 4,096 cells, each zone, each column) and stop with [`cancel::STOPPED`].

use super::geojson::{Overlap, Zone, ZoneId, prescription_of_zones};
use super::problems::{Problems, RateAt, rate_rule};
use super::read::{Read, ReadError, Source, UploadFormat};
use super::shapefile::MAX_VERTICES;
use crate::archive::{Entry, unzip};
use crate::cancel;
use crate::grid::{FieldGrid, LatLon, Origin};
use crate::prescription::Prescription;
use crate::taskdata::{
    TASKDATA_PATH, TASKDATA_XML, ddi, grid as grd, line_string, point, polygon, root, task as tsk,
    variable, zone as tzn,
};
use crate::units::CellIndex;
use crate::validate::BadLines;
use geo::{Coord, LineString, MultiPolygon, Polygon};
use roxmltree::{Document, Node, ParsingOptions};

/// The most bytes of `TASKDATA.XML` read, zipped or not: as much as an XML upload may be
/// (docs/api.md). A task's rates are in its grid's binary file or in zone polygons of a
/// few thousand points; 8 MiB holds some 180,000 points as farm software writes them.
pub const MAX_XML_BYTES: usize = 8 << 20;

/// The most XML nodes (elements, text between them, comments) the document may have.
/// Most of a real TaskData's nodes are its polygons' points: a `PNT` is some 45 bytes
/// and, written one a line, has a text node of white space beside it, so 8 MiB of them
/// is about 370,000 nodes. A million leaves room for denser writers while keeping the
/// tree roxmltree builds (some 70 bytes a node) near 70 MB, where 8 MiB of `<a/>` would
/// be two million nodes.
pub const MAX_XML_NODES: u32 = 1_000_000;

/// How many grid cells are read between two looks at [`cancel::requested`].
const CELLS_BETWEEN_LOOKS: usize = 4096;

/// A setpoint DDI the reader takes: its number, the factor to the unit, the unit.
const SETPOINTS: [(u16, f64, &str); 3] = [
    (ddi::SETPOINT_MASS_PER_AREA, 0.01, "kg/ha"),
    (ddi::SETPOINT_VOLUME_PER_AREA, 0.01, "l/ha"),
    (ddi::SETPOINT_COUNT_PER_AREA, 1e4, "count/ha"),
];

fn bad(message: impl Into<String>) -> ReadError {
    ReadError::Bad(BadLines::whole_file(message.into()))
}

fn stopped() -> ReadError {
    bad(cancel::STOPPED)
}

fn attr<'a>(node: Node<'a, '_>, name: &str) -> Option<&'a str> {
    node.attribute(name)
}

fn number_attr(node: Node, name: &str, path: &str) -> Result<f64, ReadError> {
    attr(node, name)
        .and_then(|v| v.trim().parse::<f64>().ok())
        .filter(|v| v.is_finite())
        .ok_or_else(|| bad(format!("{path}: attribute {name} must be a number")))
}

fn code_attr(node: Node, name: &str) -> Option<u8> {
    attr(node, name).and_then(|v| v.trim().parse::<u8>().ok())
}

/// `value` by the rate rule, or the one problem naming `at`.
fn checked_rate(value: f64, max_rate: f64, at: &str) -> Result<f64, ReadError> {
    rate_rule(value, max_rate)
        .map_err(|p| ReadError::Bad(BadLines(vec![RateAt::Element(at.into()).problem(p)])))
}

/// The setpoint of a treatment zone: its DDI's place among its variables, the factor,
/// the unit, and the zone's own value converted.
#[derive(Debug, Clone, Copy)]
struct Setpoint {
    index: usize,
    factor: f64,
    unit: &'static str,
    ddi: u16,
    value: f64,
}

fn setpoint_of(zone: Node, path: &str) -> Result<Option<Setpoint>, ReadError> {
    let variables = zone.children().filter(|c| c.has_tag_name(variable::TAG));
    for (index, pdv) in variables.enumerate() {
        let ddi = attr(pdv, variable::DDI).and_then(ddi::parse);
        if let Some((ddi, factor, unit)) = SETPOINTS.iter().copied().find(|s| Some(s.0) == ddi) {
            let at = format!("{path}/{}[{index}]", variable::TAG);
            let value = number_attr(pdv, variable::VALUE, &at)? * factor;
            return Ok(Some(Setpoint {
                index,
                factor,
                unit,
                ddi,
                value,
            }));
        }
    }
    Ok(None)
}

/// A zone's polygons (`PLN` of `LSG` rings of `PNT`s: C north, D east) in the local frame,
/// `path` naming the zone. `vertices` counts the points of the task's zones so far: past
/// [`MAX_VERTICES`] the task is refused, naming the polygon where the count passed it.
fn zone_polygons(
    zone: Node,
    origin: &Origin,
    path: &str,
    vertices: &mut usize,
) -> Result<MultiPolygon<f64>, ReadError> {
    let mut polygons = Vec::new();
    let plns = zone.children().filter(|c| c.has_tag_name(polygon::TAG));
    for (p, pln) in plns.enumerate() {
        let mut rings = Vec::new();
        for lsg in pln.children().filter(|c| c.has_tag_name(line_string::TAG)) {
            let points = lsg.children().filter(|c| c.has_tag_name(point::TAG));
            *vertices += points.clone().count();
            if *vertices > MAX_VERTICES {
                return Err(bad(format!(
                    "{path}/{}[{p}]: the task's treatment-zone polygons have more than \
                     {MAX_VERTICES} points",
                    polygon::TAG
                )));
            }
            let ring: Vec<Coord<f64>> = points
                .filter_map(|p| {
                    let lat = attr(p, point::NORTH)?.trim().parse::<f64>().ok()?;
                    let lon = attr(p, point::EAST)?.trim().parse::<f64>().ok()?;
                    let q = origin.to_local(LatLon { lat, lon });
                    Some(Coord { x: q.x, y: q.y })
                })
                .collect();
            if ring.len() >= 3 {
                rings.push(LineString(ring));
            }
        }
        let mut rings = rings.into_iter();
        if let Some(exterior) = rings.next() {
            // Every ring by the even-odd rule, as the scanline pairs crossings.
            polygons.push(Polygon::new(exterior, rings.collect()));
        }
    }
    Ok(MultiPolygon(polygons))
}

/// Reads a TaskData prescription for `grid`, placed on Earth by `origin`: a zip holding
/// `TASKDATA.XML` (in `TASKDATA/` or at the root) and its binary files when `zipped`,
/// else the XML alone; every rate at most `max_rate`.
pub fn parse_taskdata(
    grid: &FieldGrid,
    origin: &Origin,
    bytes: &[u8],
    zipped: bool,
    task: Option<&str>,
    max_rate: f64,
) -> Result<Read, ReadError> {
    let entries = if zipped {
        unzip(bytes)?
    } else {
        vec![Entry {
            path: TASKDATA_XML.into(),
            bytes: bytes.to_vec(),
        }]
    };
    let xml = document_entry(&entries)?;
    let doc = document(&xml.bytes)?;
    let task = Task::chosen(doc.root_element(), task)?;
    let read = match task.node.children().find(|c| c.has_tag_name(grd::TAG)) {
        Some(node) => {
            let folder = xml.path.rsplit_once('/').map_or("", |(f, _)| f);
            let layout = GridLayout::of(&task, node, &entries, folder)?;
            layout.read(&task, grid, origin, max_rate)?
        }
        None => task.read_zones(grid, origin, max_rate)?,
    };
    let (prescription, setpoint, layer) = read;
    Ok(Read {
        format: UploadFormat::IsoXml,
        prescription,
        source: Some(Source {
            format: UploadFormat::IsoXml.as_stored().into(),
            layer,
            attribute: format!("DDI {}", setpoint.ddi),
            coordinates: "WGS84 longitude/latitude".into(),
            unit: setpoint.unit.into(),
            overlapping_cells: 0,
        }),
    })
}

/// The zip's `TASKDATA/TASKDATA.XML`, else its `TASKDATA.XML`, at most [`MAX_XML_BYTES`].
fn document_entry(entries: &[Entry]) -> Result<&Entry, ReadError> {
    let named = |name: &str| entries.iter().find(|e| e.path.eq_ignore_ascii_case(name));
    let entry = named(TASKDATA_PATH)
        .or_else(|| named(TASKDATA_XML))
        .ok_or_else(|| bad(format!("the zip holds no {TASKDATA_PATH}")))?;
    if entry.bytes.len() > MAX_XML_BYTES {
        return Err(ReadError::TooLarge(format!(
            "TASKDATA.XML is {} bytes; at most {} MiB of it is read",
            entry.bytes.len(),
            MAX_XML_BYTES >> 20
        )));
    }
    Ok(entry)
}

/// The document's tree, of at most [`MAX_XML_NODES`] nodes, with no DTD, its root a
/// TaskData of version 3 or 4.
fn document(bytes: &[u8]) -> Result<Document<'_>, ReadError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        bad(format!(
            "TASKDATA.XML is not UTF-8 (at byte {})",
            e.valid_up_to()
        ))
    })?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let options = ParsingOptions {
        nodes_limit: MAX_XML_NODES,
        ..ParsingOptions::default()
    };
    let doc = Document::parse_with_options(text, options).map_err(|e| match e {
        roxmltree::Error::NodesLimitReached => ReadError::TooLarge(format!(
            "TASKDATA.XML has more than {MAX_XML_NODES} XML nodes (elements, the text between \
             them, comments); a TaskData this large is not read"
        )),
        e => bad(format!("TASKDATA.XML: {e} (a DTD or entities are refused)")),
    })?;
    let top = doc.root_element();
    if !top.has_tag_name(root::TAG) {
        return Err(bad(format!(
            "TASKDATA.XML: the root element is {}, not {}",
            top.tag_name().name(),
            root::TAG
        )));
    }
    match attr(top, root::VERSION_MAJOR).map(str::trim) {
        Some("3" | "4") => Ok(doc),
        other => Err(bad(format!(
            "{}: {} {} is not read (3 or 4 is)",
            root::TAG,
            root::VERSION_MAJOR,
            other.unwrap_or("missing")
        ))),
    }
}

/// The task read, and its treatment zones by code.
struct Task<'a, 'input> {
    node: Node<'a, 'input>,
    id: String,
    /// How problems name it: `TSK[TSK1]`.
    path: String,
    /// Its zones with a code, in order.
    zones: Vec<(u8, Node<'a, 'input>)>,
    /// The first zone of each code, found once: a grid names a zone a cell.
    by_code: [Option<Node<'a, 'input>>; 256],
    /// The code of the zone of centres outside the grid or every zone.
    outside_code: Option<u8>,
}

impl<'a, 'input> Task<'a, 'input> {
    /// The task `id` names, or the first.
    fn chosen(top: Node<'a, 'input>, id: Option<&str>) -> Result<Self, ReadError> {
        let tasks: Vec<Node> = top
            .children()
            .filter(|c| c.has_tag_name(tsk::TAG))
            .collect();
        let node = match id {
            Some(id) => tasks
                .iter()
                .find(|t| attr(**t, tsk::ID) == Some(id))
                .copied()
                .ok_or_else(|| {
                    let ids: Vec<&str> = tasks.iter().filter_map(|t| attr(*t, tsk::ID)).collect();
                    let has = if ids.is_empty() {
                        "none".into()
                    } else {
                        ids.join(", ")
                    };
                    bad(format!("?task={id} names no task; the file has {has}"))
                })?,
            None => *tasks
                .first()
                .ok_or_else(|| bad("TASKDATA.XML holds no task (TSK)"))?,
        };
        let id = attr(node, tsk::ID).unwrap_or("?").to_string();
        let zones: Vec<(u8, Node)> = node
            .children()
            .filter(|c| c.has_tag_name(tzn::TAG))
            .filter_map(|z| Some((code_attr(z, tzn::CODE)?, z)))
            .collect();
        let mut by_code = [None; 256];
        for &(code, z) in zones.iter().rev() {
            by_code[usize::from(code)] = Some(z);
        }
        let outside_code = [tsk::OUT_OF_FIELD_ZONE, tsk::DEFAULT_ZONE]
            .iter()
            .find_map(|a| code_attr(node, a));
        Ok(Task {
            node,
            path: format!("{}[{id}]", tsk::TAG),
            id,
            zones,
            by_code,
            outside_code,
        })
    }

    fn zone(&self, code: u8) -> Option<Node<'a, 'input>> {
        self.by_code[usize::from(code)]
    }

    fn zone_path(&self, code: u8) -> String {
        format!("{}/{}[{code}]", self.path, tzn::TAG)
    }

    /// The setpoint of zone `code`, which must have one.
    fn setpoint_of_zone(&self, zone: Node, code: u8) -> Result<Setpoint, ReadError> {
        setpoint_of(zone, &self.zone_path(code))?.ok_or_else(|| {
            bad(format!(
                "{}: no process-data variable in DDI 6, 1 or 11",
                self.zone_path(code)
            ))
        })
    }

    /// The setpoint of the out-of-field (or default) zone, when it has one.
    fn outside_setpoint(&self) -> Result<Option<Setpoint>, ReadError> {
        match self
            .outside_code
            .and_then(|code| Some((code, self.zone(code)?)))
        {
            Some((code, zone)) => setpoint_of(zone, &self.zone_path(code)),
            None => Ok(None),
        }
    }

    /// The prescription's default rate: the out-of-field zone's, else 0.
    fn default_rate(&self, outside: Option<Setpoint>, max_rate: f64) -> Result<f64, ReadError> {
        let at = format!("{} out-of-field zone", self.path);
        checked_rate(outside.map_or(0.0, |s| s.value), max_rate, &at)
    }

    /// The prescription of the task's treatment-zone polygons, placed as GeoJSON is.
    fn read_zones(
        &self,
        grid: &FieldGrid,
        origin: &Origin,
        max_rate: f64,
    ) -> Result<(Prescription, Setpoint, String), ReadError> {
        let mut placed = Vec::new();
        let mut setpoint = None;
        let mut vertices = 0;
        for &(code, zone) in &self.zones {
            if cancel::requested() {
                return Err(stopped());
            }
            if Some(code) == self.outside_code {
                continue;
            }
            let path = self.zone_path(code);
            let shape = zone_polygons(zone, origin, &path, &mut vertices)?;
            if shape.0.is_empty() {
                continue;
            }
            let s = self.setpoint_of_zone(zone, code)?;
            let rate = checked_rate(s.value, max_rate, &path)?;
            setpoint.get_or_insert(s);
            placed.push(Zone {
                id: ZoneId::TreatmentZone(path),
                shape,
                rate,
            });
        }
        let setpoint = setpoint.ok_or_else(|| {
            bad(format!(
                "{} has neither a grid (GRD) nor treatment zones with polygons",
                self.path
            ))
        })?;
        let default_rate = self.default_rate(self.outside_setpoint()?, max_rate)?;
        let (p, _) = prescription_of_zones(
            grid,
            &placed,
            Overlap::MustAgree,
            setpoint.unit,
            default_rate,
            max_rate,
        )?;
        Ok((p, setpoint, format!("{} treatment zones", self.id)))
    }
}

/// A task's grid (`GRD`) and its binary file, checked against each other.
struct GridLayout<'e> {
    /// How problems name it: `TSK[TSK1]/GRD`.
    at: String,
    /// `1` or `2`.
    kind: &'static str,
    min_lat: f64,
    min_lon: f64,
    d_lat: f64,
    d_lon: f64,
    columns: usize,
    rows: usize,
    /// Bytes a cell: 1 for type 1, 4 a variable for type 2.
    width: usize,
    /// For type 2, the setpoint of the zone whose variables the cells hold.
    zone_setpoint: Option<Setpoint>,
    bin: &'e [u8],
}

impl<'e> GridLayout<'e> {
    fn of(task: &Task, node: Node, entries: &'e [Entry], folder: &str) -> Result<Self, ReadError> {
        let at = format!("{}/{}", task.path, grd::TAG);
        let number = |name| number_attr(node, name, &at);
        let (min_lat, min_lon) = (number(grd::MIN_NORTH)?, number(grd::MIN_EAST)?);
        let (d_lat, d_lon) = (number(grd::CELL_NORTH)?, number(grd::CELL_EAST)?);
        let (columns, rows) = (number(grd::COLUMNS)?, number(grd::ROWS)?);
        if !(d_lat > 0.0 && d_lon > 0.0 && columns >= 1.0 && rows >= 1.0 && columns * rows <= 64e6)
        {
            return Err(bad(format!(
                "{at}: cell sizes must be positive and the grid 1 to 64,000,000 cells"
            )));
        }
        let (columns, rows) = (columns as usize, rows as usize);
        let file = attr(node, grd::FILE).unwrap_or("").trim();
        let name = if folder.is_empty() {
            format!("{file}.bin")
        } else {
            format!("{folder}/{file}.bin")
        };
        let bin = entries
            .iter()
            .find(|e| e.path.eq_ignore_ascii_case(&name))
            .ok_or_else(|| bad(format!("{at}: its file {name} is not in the zip")))?;
        let (kind, width, zone_setpoint) = match attr(node, grd::TYPE).map(str::trim) {
            None | Some("1") => ("1", 1, None),
            Some("2") => {
                let (variables, setpoint) = Self::zone_of_type_2(task, node, &at)?;
                ("2", 4 * variables, Some(setpoint))
            }
            Some(other) => {
                return Err(bad(format!(
                    "{at}: grid type {other} is not read (1 or 2 is)"
                )));
            }
        };
        let expected = columns * rows * width;
        if bin.bytes.len() != expected {
            return Err(bad(format!(
                "{at}: a {columns} x {rows} grid of type {kind} needs {expected} bytes, its file {name} has {}",
                bin.bytes.len()
            )));
        }
        Ok(GridLayout {
            at,
            kind,
            min_lat,
            min_lon,
            d_lat,
            d_lon,
            columns,
            rows,
            width,
            zone_setpoint,
            bin: &bin.bytes,
        })
    }

    /// How many variables the zone of a type 2 grid has, and its setpoint.
    fn zone_of_type_2(task: &Task, node: Node, at: &str) -> Result<(usize, Setpoint), ReadError> {
        let code = code_attr(node, grd::ZONE).ok_or_else(|| {
            bad(format!(
                "{at}: a type 2 grid needs its treatment zone code J"
            ))
        })?;
        let zone = task.zone(code).ok_or_else(|| {
            bad(format!(
                "{at}: J names treatment zone {code}, which the task does not have"
            ))
        })?;
        let count = zone
            .children()
            .filter(|c| c.has_tag_name(variable::TAG))
            .count();
        Ok((count, task.setpoint_of_zone(zone, code)?))
    }

    /// The grid cell, as row and column, that the field's `cell`'s centre falls in.
    fn cell_under(
        &self,
        grid: &FieldGrid,
        origin: &Origin,
        cell: CellIndex,
    ) -> Option<(usize, usize)> {
        let centre = origin.to_lat_lon(grid.cell_centre(cell));
        let row = ((centre.lat - self.min_lat) / self.d_lat).floor();
        let column = ((centre.lon - self.min_lon) / self.d_lon).floor();
        let inside = row >= 0.0
            && column >= 0.0
            && (row as usize) < self.rows
            && (column as usize) < self.columns;
        inside.then_some((row as usize, column as usize))
    }

    /// The prescription the grid gives the field: each cell the value of the grid cell
    /// its centre falls in, the others the out-of-field zone's.
    fn read(
        &self,
        task: &Task,
        grid: &FieldGrid,
        origin: &Origin,
        max_rate: f64,
    ) -> Result<(Prescription, Setpoint, String), ReadError> {
        let mut problems = Problems::default();
        let mut setpoint = self.zone_setpoint;
        // Each code's setpoint, read from its zone the first time a cell names it.
        let mut setpoints: [Option<Option<Setpoint>>; 256] = [None; 256];
        let mut cells = Vec::new();
        for (k, cell) in grid.cells().enumerate() {
            if k % CELLS_BETWEEN_LOOKS == 0 && cancel::requested() {
                return Err(stopped());
            }
            let Some((row, column)) = self.cell_under(grid, origin, cell) else {
                continue;
            };
            let offset = (row * self.columns + column) * self.width;
            let value = match self.zone_setpoint {
                Some(s) => {
                    let at = offset + 4 * s.index;
                    let raw = i32::from_le_bytes([
                        self.bin[at],
                        self.bin[at + 1],
                        self.bin[at + 2],
                        self.bin[at + 3],
                    ]);
                    f64::from(raw) * s.factor
                }
                None => {
                    let code = self.bin[offset];
                    let found = match setpoints[usize::from(code)] {
                        Some(found) => found,
                        None => {
                            let zone = task.zone(code);
                            let found = zone
                                .map(|z| setpoint_of(z, &task.zone_path(code)))
                                .transpose()?
                                .flatten();
                            setpoints[usize::from(code)] = Some(found);
                            found
                        }
                    };
                    let Some(s) = found else {
                        let message = format!(
                            "{}: row {row} column {column} names treatment zone {code}, which has no setpoint the task can use",
                            self.at
                        );
                        problems.add(None, None, message);
                        continue;
                    };
                    setpoint.get_or_insert(s);
                    s.value
                }
            };
            match rate_rule(value, max_rate) {
                Ok(rate) => cells.push((cell, rate)),
                Err(p) => {
                    let at = format!("{} row {row} column {column}", self.at);
                    problems.push(RateAt::Element(at).problem(p));
                }
            }
            if problems.is_full() {
                break;
            }
        }
        if !problems.is_empty() {
            return Err(ReadError::Bad(problems.into_bad_lines()));
        }
        let outside = task.outside_setpoint()?;
        let setpoint = setpoint.or(outside).ok_or_else(|| {
            bad(format!(
                "{}: no treatment zone has a setpoint in DDI 6, 1 or 11",
                task.path
            ))
        })?;
        let default_rate = task.default_rate(outside, max_rate)?;
        let p = Prescription::from_cells(grid, setpoint.unit, default_rate, cells, max_rate)?;
        Ok((p, setpoint, format!("{} grid type {}", task.id, self.kind)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::archive::zip_files;
    use crate::cancel::Cancel;
    use crate::grid::{GridSpec, LocalPoint};
    use crate::limits::DEFAULT_MAX_RATE;

    fn field() -> (FieldGrid, Origin) {
        let grid = FieldGrid::new(GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 20.0,
            lean_deg: 0.0,
            cells_along: 7,
            cells_across: 10,
        })
        .expect("grid");
        let origin = Origin {
            lat: 43.83,
            lon: 125.35,
            bearing_deg: 12.5,
        };
        (grid, origin)
    }

    fn read(xml: &str, files: &[(&str, Vec<u8>)]) -> Result<Read, ReadError> {
        read_under(xml, files, DEFAULT_MAX_RATE)
    }

    fn read_under(xml: &str, files: &[(&str, Vec<u8>)], max_rate: f64) -> Result<Read, ReadError> {
        let (grid, origin) = field();
        let mut all = vec![("TASKDATA/TASKDATA.XML".to_string(), xml.as_bytes().to_vec())];
        all.extend(files.iter().map(|(p, b)| (p.to_string(), b.clone())));
        let zip = zip_files(&all).expect("zip");
        parse_taskdata(&grid, &origin, &zip, true, None, max_rate)
    }

    #[test]
    fn a_type_1_grid_gives_each_cell_its_zones_rate() {
        let (grid, origin) = field();
        // Two grid columns a degree wide, split at the field's middle longitude: zone 1
        // west of it at 12,000 mg/m² (120 kg/ha), zone 2 east at 18,000.
        let middle = origin.to_lat_lon(LocalPoint { x: 100.0, y: 140.0 }).lon;
        let xml = format!(
            r#"<ISO11783_TaskData VersionMajor="3"><TSK A="TSK1" J="0">
            <TZN A="0"><PDV A="0006" B="500"/></TZN>
            <TZN A="1"><PDV A="0006" B="12000"/></TZN>
            <TZN A="2"><PDV A="0006" B="18000"/></TZN>
            <GRD A="43.0" B="{}" C="1.0" D="1.0" E="2" F="1" G="GRD00001" I="1"/></TSK></ISO11783_TaskData>"#,
            middle - 1.0
        );
        let read = read(&xml, &[("TASKDATA/GRD00001.bin", vec![1, 2])]).expect("read");
        assert_eq!(read.source.as_ref().expect("a source").attribute, "DDI 6");
        assert_eq!(
            read.prescription.default_rate(),
            5.0,
            "the out-of-field zone"
        );
        for cell in grid.cells() {
            let lon = origin.to_lat_lon(grid.cell_centre(cell)).lon;
            let expected = if lon < middle { 120.0 } else { 180.0 };
            assert_eq!(read.prescription.rate(cell), Some(expected), "{cell:?}");
        }
    }

    #[test]
    fn treatment_zone_polygons_in_ddi_1_and_11_are_read_in_their_units() {
        let (grid, _) = field();
        let square = |value: &str, ddi: &str| {
            format!(
                r#"<ISO11783_TaskData VersionMajor="4"><TSK A="TSK1" J="0">
                <TZN A="0"><PDV A="{ddi}" B="0"/></TZN>
                <TZN A="1"><PDV A="{ddi}" B="{value}"/><PLN A="2"><LSG A="1">
                <PNT A="2" C="43.82" D="125.34"/><PNT A="2" C="43.82" D="125.36"/>
                <PNT A="2" C="43.84" D="125.36"/><PNT A="2" C="43.84" D="125.34"/>
                <PNT A="2" C="43.82" D="125.34"/></LSG></PLN></TZN></TSK></ISO11783_TaskData>"#
            )
        };
        let litres = read(&square("20000", "0001"), &[]).expect("read");
        assert_eq!(litres.prescription.unit(), "l/ha");
        assert!(
            grid.cells()
                .all(|c| litres.prescription.rate(c) == Some(200.0))
        );
        // 50,000 seeds a hectare is above the default ceiling (a server sets its own).
        let seeds = read_under(&square("5", "000B"), &[], f64::INFINITY).expect("read");
        assert_eq!(seeds.prescription.unit(), "count/ha");
        assert!(
            grid.cells()
                .all(|c| seeds.prescription.rate(c) == Some(50_000.0))
        );
    }

    /// Zone 1, over the whole field at 120 kg/ha, `copies` times.
    fn zones_over_the_field(copies: usize) -> String {
        let zone = r#"<TZN A="1"><PDV A="0006" B="12000"/><PLN A="2"><LSG A="1">
            <PNT A="2" C="43.82" D="125.34"/><PNT A="2" C="43.82" D="125.36"/>
            <PNT A="2" C="43.84" D="125.36"/><PNT A="2" C="43.84" D="125.34"/>
            <PNT A="2" C="43.82" D="125.34"/></LSG></PLN></TZN>"#;
        format!(
            r#"<ISO11783_TaskData VersionMajor="4"><TSK A="TSK1">{}</TSK></ISO11783_TaskData>"#,
            zone.repeat(copies)
        )
    }

    #[test]
    fn a_raised_flag_stops_a_grid_and_zones_and_a_lowered_one_reads_them() {
        let (grid, origin) = field();
        let grid_xml = r#"<ISO11783_TaskData VersionMajor="4"><TSK A="TSK1">
            <TZN A="1"><PDV A="0006" B="12000"/></TZN>
            <GRD A="43.0" B="125.0" C="1.0" D="1.0" E="2" F="2" G="GRD00001" I="1"/></TSK></ISO11783_TaskData>"#;
        let grid_zip = zip_files(&[
            ("TASKDATA/TASKDATA.XML".into(), grid_xml.as_bytes().to_vec()),
            ("TASKDATA/GRD00001.bin".into(), vec![1; 4]),
        ])
        .expect("zip");
        let zones_xml = zones_over_the_field(200);
        let read = |cancel: &Cancel, bytes: &[u8], zipped: bool| {
            cancel.run(|| parse_taskdata(&grid, &origin, bytes, zipped, None, DEFAULT_MAX_RATE))
        };
        let raised = Cancel::new();
        raised.cancel();
        for (what, bytes, zipped) in [
            ("grid", grid_zip.as_slice(), true),
            ("zones", zones_xml.as_bytes(), false),
        ] {
            let err = read(&raised, bytes, zipped).expect_err(what);
            assert_eq!(err, stopped(), "{what}");
            let read = read(&Cancel::new(), bytes, zipped).expect(what);
            assert!(
                grid.cells()
                    .all(|c| read.prescription.rate(c) == Some(120.0)),
                "{what}"
            );
        }
    }

    #[test]
    fn an_xml_too_large_or_of_too_many_nodes_is_refused_before_it_is_read() {
        let (grid, origin) = field();
        let read = |xml: &[u8]| parse_taskdata(&grid, &origin, xml, false, None, DEFAULT_MAX_RATE);
        let mut big = zones_over_the_field(1).into_bytes();
        big.resize(MAX_XML_BYTES + 1, b' ');
        let Err(ReadError::TooLarge(m)) = read(&big) else {
            panic!("refused");
        };
        assert!(m.contains("at most 8 MiB"), "{m}");
        let many = format!(
            r#"<ISO11783_TaskData VersionMajor="4">{}</ISO11783_TaskData>"#,
            "<a/>".repeat(MAX_XML_NODES as usize)
        );
        let Err(ReadError::TooLarge(m)) = read(many.as_bytes()) else {
            panic!("refused");
        };
        assert!(m.contains("more than 1000000 XML nodes"), "{m}");
    }

    #[test]
    fn zone_polygons_past_the_vertex_limit_are_refused_naming_the_polygon() {
        let (_, origin) = field();
        let xml = zones_over_the_field(1);
        let doc = Document::parse(&xml).expect("xml");
        let tzn = doc
            .descendants()
            .find(|n| n.has_tag_name("TZN"))
            .expect("zone");
        let mut vertices = MAX_VERTICES - 5;
        let shape = zone_polygons(tzn, &origin, "TSK[TSK1]/TZN[1]", &mut vertices).expect("five");
        assert_eq!((shape.0.len(), vertices), (1, MAX_VERTICES));
        let mut vertices = MAX_VERTICES - 4;
        let Err(ReadError::Bad(err)) =
            zone_polygons(tzn, &origin, "TSK[TSK1]/TZN[1]", &mut vertices)
        else {
            panic!("refused");
        };
        assert!(
            err.to_string().contains(
                "TSK[TSK1]/TZN[1]/PLN[0]: the task's treatment-zone polygons have more than 1000000 points"
            ),
            "{err}"
        );
    }

    #[test]
    fn a_rate_above_the_ceiling_names_its_grid_cell() {
        let xml = r#"<ISO11783_TaskData VersionMajor="4"><TSK A="TSK1"><TZN A="1"><PDV A="0006" B="0"/></TZN>
            <GRD A="43.0" B="125.0" C="1.0" D="1.0" E="1" F="1" G="GRD00001" I="2" J="1"/></TSK></ISO11783_TaskData>"#;
        let too_much = (1_000_000i32).to_le_bytes().to_vec();
        let Err(ReadError::Bad(e)) = read(xml, &[("TASKDATA/GRD00001.bin", too_much)]) else {
            panic!("refused");
        };
        assert!(
            e.to_string()
                .contains("TSK[TSK1]/GRD row 0 column 0: must be at most 5000 per ha, found 10000"),
            "{e}"
        );
    }
}
