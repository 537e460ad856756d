//! Prescriptions from GeoJSON: polygons with a numeric `rate`, for a field placed on Earth.
//!
//! Each cell of the field takes the rate of the polygon that holds its centre
//! (docs/api.md). The polygons are brought into the field's local frame through its
//! [`Origin`] (the exact inverse of placing cells on Earth), so every test is planar.
//!
//! Placement is a scanline over the grid's columns rather than a test of every centre
//! against every polygon, which would cost cells times vertices (a 12,000-vertex polygon
//! over a million cells took tens of seconds). The centres of column `n` lie on the line
//! `x = (n - 0.5) w`, at `y = x tan(alpha) + (m - 0.5) l1`. The polygon's edges, holes
//! included, are sorted by the first column they reach, and the columns are swept in
//! order with a list of the edges active there: an edge joins at its first column and
//! leaves after its last. Each active edge gives the column its crossing, by the
//! half-open rule `(x0 <= x) != (x1 <= x)` so that a vertex on a line is counted once (or
//! twice, where the ring only touches the line, which leaves the parity as it was). The
//! column's crossings, sorted and paired even-odd, are the `y` intervals inside the
//! polygon; the cells whose centres fall in an interval are filled, and the column's
//! crossings are dropped before the next.
//!
//! What that costs (docs/security.md): memory, on top of the placement's arrays of a few
//! bytes a cell, is the polygon's edges (40 bytes each) and one column's crossings and
//! intervals, never a crossing of every column at once (holding those made a 20,000-vertex
//! zig-zag ring over 1,000 columns take 790 MB; it now takes 8 MB, measured by
//! `core/tests/placer_memory.rs`). Time is the cells filled plus, per edge, the columns
//! it spans: never cells times vertices, but a zig-zag ring whose every edge spans the
//! field costs edges times columns. Both that and many polygons over the same cells are
//! what [`cancel::requested`] is for: it is read before each feature and each polygon,
//! and before each column, and the work stops with [`cancel::STOPPED`].
//!
//! Decisions the contract leaves open:
//!
//! - The upload is a `FeatureCollection` (or a single `Feature`); every feature must have a
//!   `Polygon` or `MultiPolygon` geometry and a finite, non-negative number `rate` in its
//!   properties, at most the ceiling `max_rate` (see [`crate::prescription`]). Problems
//!   name the feature as `features[i]`.
//! - A centre on a polygon's edge counts as inside it (a grid drawn along the field's own
//!   lines puts centres on no edge, but an export may). "On" means within
//!   [`EDGE_TOLERANCE_M`] (1e-9 m) of the edge, a nanometre, far below anything a
//!   coordinate in degrees can tell apart, but above the rounding of bringing a point into
//!   the local frame. The scanline treats this explicitly: for each edge it also adds, on
//!   every column line within the tolerance of it, the `y` interval of points within the
//!   tolerance (the line crossing the edge's 1e-9 m neighbourhood), and a centre in such
//!   an interval is inside whatever the parity says. That is what counts the centres on
//!   an edge lying along a column line, which the half-open rule gives no crossing.
//! - Each part of a `MultiPolygon` counts on its own: a centre in any part is in the
//!   feature.
//! - A centre inside two features of different rates is a problem naming both: choosing
//!   one would be a guess. Overlaps of equal rate are fine.
//! - A cell no polygon holds takes the default rate.

use crate::cancel;
use crate::grid::{FieldGrid, LatLon, LocalPoint, Origin};
use crate::prescription::problems::{RateAt, rate_rule};
use crate::prescription::{MAX_PROBLEMS, Prescription};
use crate::units::CellIndex;
use crate::validate::{BadLines, LineProblem};
use geo::{Coord, LineString, MultiPolygon, Polygon};

/// The most features an upload may hold.
pub const MAX_FEATURES: usize = 20_000;

/// How close to a polygon's edge, metres, a cell centre counts as on it, and so inside.
pub const EDGE_TOLERANCE_M: f64 = 1e-9;

/// One zone brought into the local frame: what the upload calls it, its polygons and
/// its rate.
pub(crate) struct Zone {
    pub id: ZoneId,
    pub shape: MultiPolygon<f64>,
    pub rate: f64,
}

/// What an upload calls a zone, as a problem names it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum ZoneId {
    /// A GeoJSON feature, by its place from 0: `features[3]`.
    Feature(usize),
    /// A Shapefile record, by its number from 1: `record 3`.
    Record(usize),
    /// A TaskData treatment zone, by its path: `TSK[TSK1]/TZN[2]`.
    TreatmentZone(String),
}

impl std::fmt::Display for ZoneId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ZoneId::Feature(i) => write!(f, "features[{i}]"),
            ZoneId::Record(record) => write!(f, "record {record}"),
            ZoneId::TreatmentZone(path) => f.write_str(path),
        }
    }
}

/// What to do with a cell centre two zones of different rates hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Overlap {
    /// It is a problem naming both (GeoJSON: choosing would be a guess).
    MustAgree,
    /// The later zone wins, and the cell is counted (Shapefile, docs/api.md).
    LaterWins,
}

/// Where each zone landed: every cell's rate and zone (its place in the list), and how
/// many cells more than one zone held.
pub(crate) struct Placed {
    pub rates: Vec<Option<(usize, f64)>>,
    pub overlapped: usize,
}

fn problem(field: String, message: impl Into<String>) -> LineProblem {
    LineProblem {
        line: None,
        field: Some(field),
        message: message.into(),
        choices: Vec::new(),
    }
}

/// Reads a GeoJSON prescription for `grid`, placed on Earth by `origin`, every rate (the
/// default rate included) at most `max_rate` (`f64::INFINITY` for no ceiling).
pub fn parse_geojson(
    grid: &FieldGrid,
    origin: &Origin,
    text: &[u8],
    unit: &str,
    default_rate: f64,
    max_rate: f64,
) -> Result<Prescription, BadLines> {
    let features = features_of(text)?;
    let mut problems = Vec::new();
    let mut zones: Vec<Zone> = Vec::new();
    for (i, feature) in features.iter().enumerate() {
        if cancel::requested() {
            return Err(BadLines::whole_file(cancel::STOPPED));
        }
        let rate = feature_rate(i, feature, max_rate).map_err(|p| problems.push(p));
        match (feature_shape(origin, feature), rate) {
            (Ok(shape), Ok(rate)) => zones.push(Zone {
                id: ZoneId::Feature(i),
                shape,
                rate,
            }),
            (Err(message), _) => problems.push(problem(format!("features[{i}].geometry"), message)),
            (Ok(_), Err(())) => {}
        }
    }
    if !problems.is_empty() {
        return Err(BadLines(problems));
    }
    prescription_of_zones(
        grid,
        &zones,
        Overlap::MustAgree,
        unit,
        default_rate,
        max_rate,
    )
    .map(|(p, _)| p)
}

/// The features of a GeoJSON upload: a `FeatureCollection` of at least one and at most
/// [`MAX_FEATURES`], or a single `Feature`.
fn features_of(text: &[u8]) -> Result<Vec<geojson::Feature>, BadLines> {
    let text = std::str::from_utf8(text).map_err(|e| {
        BadLines::whole_file(format!(
            "not UTF-8 text: the byte at offset {} is not UTF-8",
            e.valid_up_to()
        ))
    })?;
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
        let looks_csv = text
            .trim_start()
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphanumeric());
        let hint = if looks_csv {
            " (this looks like CSV; send it as text/csv)"
        } else {
            ""
        };
        BadLines(vec![LineProblem {
            line: Some(e.line() as u64),
            field: None,
            message: format!("not JSON: {e}{hint}"),
            choices: Vec::new(),
        }])
    })?;
    let geojson = geojson::GeoJson::from_json_value(value)
        .map_err(|e| BadLines::whole_file(format!("not GeoJSON: {e}")))?;
    let features = match geojson {
        geojson::GeoJson::FeatureCollection(fc) => fc.features,
        geojson::GeoJson::Feature(f) => vec![f],
        geojson::GeoJson::Geometry(_) => {
            return Err(BadLines::whole_file(
                "a bare geometry has no rate: send a FeatureCollection of polygons with a numeric \"rate\" property",
            ));
        }
    };
    if features.is_empty() {
        return Err(BadLines::whole_file(
            "the FeatureCollection has no features",
        ));
    }
    if features.len() > MAX_FEATURES {
        return Err(BadLines::whole_file(format!(
            "at most {MAX_FEATURES} features, got {}",
            features.len()
        )));
    }
    Ok(features)
}

/// The rate of feature `i`, by the rate rule, or what is wrong with it.
fn feature_rate(i: usize, feature: &geojson::Feature, max_rate: f64) -> Result<f64, LineProblem> {
    let field = || format!("features[{i}].properties.rate");
    match feature.properties.as_ref().and_then(|p| p.get("rate")) {
        Some(serde_json::Value::Number(n)) => rate_rule(n.as_f64().unwrap_or(f64::NAN), max_rate)
            .map_err(|rate_problem| RateAt::Feature(i).problem(rate_problem)),
        Some(other) => Err(problem(field(), format!("must be a number, got {other}"))),
        None => Err(problem(
            field(),
            "missing: every feature needs a numeric rate",
        )),
    }
}

/// A feature's polygons in the local frame, or what is wrong with its geometry.
fn feature_shape(origin: &Origin, feature: &geojson::Feature) -> Result<MultiPolygon<f64>, String> {
    match feature.geometry.as_ref().map(|g| &g.value) {
        Some(geojson::Value::Polygon(rings)) => {
            polygon(origin, rings).map(|p| MultiPolygon(vec![p]))
        }
        Some(geojson::Value::MultiPolygon(polygons)) => polygons
            .iter()
            .map(|rings| polygon(origin, rings))
            .collect::<Result<Vec<_>, _>>()
            .map(MultiPolygon),
        Some(other) => Err(format!(
            "must be a Polygon or MultiPolygon, got a {}",
            other.type_name()
        )),
        None => Err("missing: every feature needs a polygon".to_string()),
    }
}

/// The prescription `zones` give `grid` (each cell the rate of the zone holding its
/// centre, by the scanline; the others `default_rate`), and how many cells more than
/// one zone held.
pub(crate) fn prescription_of_zones(
    grid: &FieldGrid,
    zones: &[Zone],
    overlap: Overlap,
    unit: &str,
    default_rate: f64,
    max_rate: f64,
) -> Result<(Prescription, usize), BadLines> {
    let mut scan = Scanline::default();
    let placed = place(grid, zones, overlap, |polygon, hold| {
        scan.cells_held(grid, polygon, hold)
    })
    .map_err(BadLines)?;
    let cells = grid
        .cells()
        .zip(placed.rates)
        .filter_map(|(cell, r)| r.map(|(_, rate)| (cell, rate)));
    let prescription = Prescription::from_cells(grid, unit, default_rate, cells, max_rate)?;
    Ok((prescription, placed.overlapped))
}

/// The rate of every cell, in [`FieldGrid::cell_offset`] order, with the zone it came
/// from (its place in `zones`): `None` where no polygon holds the centre. `cells_of(polygon, hold)` calls `hold`
/// once for each cell whose centre `polygon` holds, or stops.
///
/// Zones are taken in order; a cell already given a different rate by an earlier
/// zone is, under [`Overlap::MustAgree`], a problem naming both (at most
/// [`MAX_PROBLEMS`] are listed), and under [`Overlap::LaterWins`] the later rate. When
/// [`cancel::requested`] says so, before a polygon or inside one, the only problem is
/// [`cancel::STOPPED`].
pub(crate) fn place(
    grid: &FieldGrid,
    zones: &[Zone],
    overlap: Overlap,
    mut cells_of: impl FnMut(&Polygon<f64>, &mut dyn FnMut(CellIndex)) -> Result<(), Stopped>,
) -> Result<Placed, Vec<LineProblem>> {
    let stopped = || BadLines::whole_file(cancel::STOPPED).0;
    let mut rates: Vec<Option<(usize, f64)>> = vec![None; grid.cell_count()];
    let mut overlapped = 0;
    let mut held_twice = match overlap {
        Overlap::LaterWins => vec![false; grid.cell_count()],
        Overlap::MustAgree => Vec::new(),
    };
    // The last zone that held each cell, plus 1, so that a cell in two parts of one
    // MultiPolygon is counted, and reported, once.
    let mut last_zone: Vec<u32> = vec![0; grid.cell_count()];
    let mut problems = Vec::new();
    for (i, zone) in zones.iter().enumerate() {
        let stamp = u32::try_from(i + 1).unwrap_or(u32::MAX);
        for polygon in &zone.shape {
            if cancel::requested() {
                return Err(stopped());
            }
            let placed = cells_of(polygon, &mut |cell| {
                let Some(offset) = grid.cell_offset(cell) else {
                    return;
                };
                if last_zone[offset] == stamp {
                    return;
                }
                last_zone[offset] = stamp;
                match rates[offset] {
                    Some(_) if overlap == Overlap::LaterWins => {
                        if !held_twice[offset] {
                            held_twice[offset] = true;
                            overlapped += 1;
                        }
                        rates[offset] = Some((i, zone.rate));
                    }
                    Some((j, other)) if other != zone.rate => {
                        if problems.len() < MAX_PROBLEMS {
                            let (earlier, later) = (&zones[j].id, &zone.id);
                            problems.push(problem(
                                later.to_string(),
                                format!(
                                    "the centre of cell ({}, {}) lies in {earlier} (rate {other}) \
                                     and {later} (rate {}); overlapping polygons must agree",
                                    cell.m, cell.n, zone.rate
                                ),
                            ));
                        }
                    }
                    Some(_) => {}
                    None => rates[offset] = Some((i, zone.rate)),
                }
            });
            if placed == Err(Stopped) {
                return Err(stopped());
            }
        }
    }
    if problems.is_empty() {
        Ok(Placed { rates, overlapped })
    } else {
        Err(problems)
    }
}

/// Why a placement ended early: [`cancel::requested`] said so.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Stopped;

/// One ring edge of the polygon being placed, with the first and last column of the
/// field whose centre line it can cross or come within [`EDGE_TOLERANCE_M`] of.
#[derive(Debug, Clone, Copy)]
struct Edge {
    a: Coord<f64>,
    b: Coord<f64>,
    first: u32,
    last: u32,
}

/// The scanline's working space, kept between polygons so that an upload of many small
/// polygons does not allocate for each. It holds one polygon's edges and one column's
/// crossings, never a crossing of every column at once (see the module documentation).
#[derive(Debug, Default)]
pub(crate) struct Scanline {
    /// The polygon's edges that reach a column of the field, by their first column.
    edges: Vec<Edge>,
    /// The edges that reach the column being filled, as places in `edges`.
    active: Vec<usize>,
    /// The column's crossings of a ring edge, as `y`.
    crossings: Vec<f64>,
    /// The column's `y` intervals inside the polygon or within [`EDGE_TOLERANCE_M`] of
    /// an edge, merged before its cells are filled.
    spans: Vec<(f64, f64)>,
}

impl Scanline {
    /// Calls `hold` once for every cell of `grid` whose centre `polygon` holds (see the
    /// module documentation), column by column and up each column; or stops, between
    /// two columns, when [`cancel::requested`] says so.
    pub(crate) fn cells_held(
        &mut self,
        grid: &FieldGrid,
        polygon: &Polygon<f64>,
        hold: &mut dyn FnMut(CellIndex),
    ) -> Result<(), Stopped> {
        self.edges.clear();
        self.active.clear();
        let rings = std::iter::once(polygon.exterior()).chain(polygon.interiors());
        for edge in rings.flat_map(|ring| ring.lines()) {
            let (a, b) = (edge.start, edge.end);
            if let Some((first, last)) = columns_between(grid, a.x.min(b.x), a.x.max(b.x)) {
                self.edges.push(Edge { a, b, first, last });
            }
        }
        self.edges.sort_unstable_by_key(|e| e.first);
        let Some(first) = self.edges.first().map(|e| e.first) else {
            return Ok(());
        };
        let last = self.edges.iter().map(|e| e.last).max().unwrap_or(first);
        let mut next = 0;
        for n in first..=last {
            if cancel::requested() {
                return Err(Stopped);
            }
            // The edges that start at this column join; those that ended before it leave.
            while let Some(edge) = self.edges.get(next).filter(|e| e.first <= n) {
                debug_assert!(edge.first == n);
                self.active.push(next);
                next += 1;
            }
            let edges = &self.edges;
            self.active.retain(|&i| edges[i].last >= n);

            let x = grid.column_centre_x(n);
            self.crossings.clear();
            self.spans.clear();
            for &i in &self.active {
                let Edge { a, b, .. } = edges[i];
                // The half-open rule: a vertex on the line belongs to the edge that
                // leaves it to the right, so it is counted once where the ring crosses
                // the line and twice or not at all where the ring only touches it.
                if (a.x <= x) != (b.x <= x) {
                    self.crossings
                        .push(a.y + (x - a.x) * (b.y - a.y) / (b.x - a.x));
                }
                if let Some(interval) = near_edge(a, b, x) {
                    self.spans.push(interval);
                }
            }
            self.crossings.sort_unstable_by(f64::total_cmp);
            // A closed ring crosses a line an even number of times; a last crossing
            // without a partner could only come of a ring that is not closed.
            self.spans.extend(
                self.crossings
                    .chunks_exact(2)
                    .map(|pair| (pair[0], pair[1])),
            );
            self.spans.sort_unstable_by(|p, q| p.0.total_cmp(&q.0));
            let mut open: Option<(f64, f64)> = None;
            for &(y0, y1) in &self.spans {
                match open {
                    Some((start, end)) if y0 <= end => open = Some((start, end.max(y1))),
                    _ => {
                        if let Some((start, end)) = open {
                            fill(grid, n, start, end, hold);
                        }
                        open = Some((y0, y1));
                    }
                }
            }
            if let Some((start, end)) = open {
                fill(grid, n, start, end, hold);
            }
        }
        Ok(())
    }
}

/// The grid's columns whose centre lines lie within [`EDGE_TOLERANCE_M`] of `min_x..=max_x`,
/// as a first and last column; `None` when there is none.
fn columns_between(grid: &FieldGrid, min_x: f64, max_x: f64) -> Option<(u32, u32)> {
    let across = grid.cells_across();
    let w = grid.column_width_m();
    let (min_x, max_x) = (min_x - EDGE_TOLERANCE_M, max_x + EDGE_TOLERANCE_M);
    // `x = (n - 0.5) w`, so `n = x / w + 0.5`; the estimate is clamped into the field
    // before it becomes an integer and then corrected against the very centres used.
    let estimate = |x: f64| (x / w + 0.5).clamp(0.0, f64::from(across) + 1.0) as u32;
    let mut first = estimate(min_x).clamp(1, across);
    while first > 1 && grid.column_centre_x(first - 1) >= min_x {
        first -= 1;
    }
    while first <= across && grid.column_centre_x(first) < min_x {
        first += 1;
    }
    let mut last = estimate(max_x).clamp(1, across);
    while last < across && grid.column_centre_x(last + 1) <= max_x {
        last += 1;
    }
    while last >= 1 && grid.column_centre_x(last) > max_x {
        last -= 1;
    }
    (first <= last).then_some((first, last))
}

/// The `y` interval of the line `x = x` within [`EDGE_TOLERANCE_M`] of the edge from `a`
/// to `b`, if the line comes that close: the line's crossing with the edge's 1e-9 m
/// neighbourhood, which is convex, so one interval.
fn near_edge(a: Coord<f64>, b: Coord<f64>, x: f64) -> Option<(f64, f64)> {
    let tolerance = EDGE_TOLERANCE_M;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut take = |y0: f64, y1: f64| {
        if y0 <= y1 {
            lo = lo.min(y0);
            hi = hi.max(y1);
        }
    };
    // The discs around the ends.
    for end in [a, b] {
        let dx = (x - end.x).abs();
        if dx <= tolerance {
            let h = (tolerance * tolerance - dx * dx).sqrt();
            take(end.y - h, end.y + h);
        }
    }
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    if dx.abs() < tolerance {
        // An edge along (or within a nanometre of) the line: the points beside it, within
        // the tolerance across. Treating an edge this steep as vertical widens its
        // neighbourhood by less than the tolerance itself.
        if a.x.min(b.x) - tolerance <= x && x <= a.x.max(b.x) + tolerance {
            take(a.y.min(b.y), a.y.max(b.y));
        }
    } else {
        // The band along the edge: within the tolerance of its line, and between the
        // perpendiculars through its ends.
        let length_sq = dx * dx + dy * dy;
        let y_line = a.y + dy * (x - a.x) / dx;
        let half = tolerance * length_sq.sqrt() / dx.abs();
        let (mut y0, mut y1) = (y_line - half, y_line + half);
        if dy != 0.0 {
            // Where the projection onto the edge is at its start and at its end.
            let at_a = a.y - (x - a.x) * dx / dy;
            let at_b = at_a + length_sq / dy;
            y0 = y0.max(at_a.min(at_b));
            y1 = y1.min(at_a.max(at_b));
        } else if !(a.x.min(b.x) <= x && x <= a.x.max(b.x)) {
            // Along a level edge the projection depends on `x` alone.
            y1 = f64::NEG_INFINITY;
        }
        take(y0, y1);
    }
    (lo <= hi).then_some((lo, hi))
}

/// Calls `hold` for every cell of column `n` whose centre lies in `y0..=y1`.
fn fill(grid: &FieldGrid, n: u32, y0: f64, y1: f64, hold: &mut dyn FnMut(CellIndex)) {
    let along = grid.cells_along();
    let l1 = grid.cell_length_m();
    let base = grid.column_centre_x(n) * grid.tan_lean();
    let centre = |m: u32| grid.cell_centre(CellIndex { m, n }).y;
    // `y = base + (m - 0.5) l1`, so `m = (y - base) / l1 + 0.5`; estimated, clamped into
    // the field, then corrected against the centres themselves.
    let estimate = |y: f64| ((y - base) / l1 + 0.5).clamp(0.0, f64::from(along) + 1.0) as u32;
    let mut first = estimate(y0).clamp(1, along);
    while first > 1 && centre(first - 1) >= y0 {
        first -= 1;
    }
    while first <= along && centre(first) < y0 {
        first += 1;
    }
    let mut last = estimate(y1).clamp(1, along);
    while last < along && centre(last + 1) <= y1 {
        last += 1;
    }
    while last >= 1 && centre(last) > y1 {
        last -= 1;
    }
    for m in first..=last {
        hold(CellIndex { m, n });
    }
}

/// A GeoJSON polygon (exterior ring, then holes) in the field's local frame.
fn polygon(origin: &Origin, rings: &[Vec<Vec<f64>>]) -> Result<Polygon<f64>, String> {
    let mut local = Vec::with_capacity(rings.len());
    for ring in rings {
        let mut coords = Vec::with_capacity(ring.len());
        for position in ring {
            let (lon, lat) = match position.as_slice() {
                [lon, lat, ..] if lon.is_finite() && lat.is_finite() => (*lon, *lat),
                _ => return Err("every position must be [longitude, latitude] in degrees".into()),
            };
            if !(-180.0..=180.0).contains(&lon) || !(-90.0..=90.0).contains(&lat) {
                return Err(format!("[{lon}, {lat}] is not a longitude and latitude"));
            }
            let p: LocalPoint = origin.to_local(LatLon { lat, lon });
            coords.push(Coord { x: p.x, y: p.y });
        }
        if coords.len() < 4 {
            return Err("a ring needs at least four positions, the first repeated last".into());
        }
        local.push(LineString(coords));
    }
    let mut rings = local.into_iter();
    let exterior = rings
        .next()
        .ok_or("a polygon needs at least its exterior ring")?;
    Ok(Polygon::new(exterior, rings.collect()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cancel::Cancel;
    use crate::grid::GridSpec;
    use crate::limits::DEFAULT_MAX_RATE;
    use geo::{BoundingRect, Distance, Euclidean, Point};
    use proptest::prelude::*;
    use std::collections::BTreeSet;

    /// The placement this module had before the scanline, kept as the oracle: every
    /// centre under the polygon's bounding box is tested against the whole polygon, which
    /// costs cells times vertices. A centre within [`EDGE_TOLERANCE_M`] of an edge counts as
    /// inside, as the scanline's does.
    fn brute_force(grid: &FieldGrid, polygon: &Polygon<f64>, hold: &mut dyn FnMut(CellIndex)) {
        let Some(bbox) = polygon.bounding_rect() else {
            return;
        };
        let pad = Coord {
            x: EDGE_TOLERANCE_M,
            y: EDGE_TOLERANCE_M,
        };
        for cell in cells_under(grid, bbox.min() - pad, bbox.max() + pad) {
            let centre = grid.cell_centre(cell);
            if Euclidean::distance(&Point::new(centre.x, centre.y), polygon) <= EDGE_TOLERANCE_M {
                hold(cell);
            }
        }
    }

    /// The cells whose centres may lie in the box from `min` to `max` of the local frame.
    fn cells_under(
        grid: &FieldGrid,
        min: Coord<f64>,
        max: Coord<f64>,
    ) -> impl Iterator<Item = CellIndex> + '_ {
        let w = grid.column_width_m();
        let l1 = grid.cell_length_m();
        let across = i64::from(grid.cells_across());
        let along = i64::from(grid.cells_along());
        // A centre's x is (n - 0.5) w.
        let n_lo = ((min.x / w + 0.5).floor() as i64).clamp(1, across + 1);
        let n_hi = ((max.x / w + 0.5).ceil() as i64).clamp(0, across);
        let tan = grid.spec().lean_deg.to_radians().tan();
        (n_lo..=n_hi).flat_map(move |n| {
            let x = (n as f64 - 0.5) * w;
            // A centre's y is x tan(alpha) + (m - 0.5) l1.
            let base = x * tan;
            let m_lo = (((min.y - base) / l1 + 0.5).floor() as i64).clamp(1, along + 1);
            let m_hi = (((max.y - base) / l1 + 0.5).ceil() as i64).clamp(0, along);
            (m_lo..=m_hi).map(move |m| CellIndex {
                m: m as u32,
                n: n as u32,
            })
        })
    }

    /// The cells whose centres `polygon` holds, by the scanline.
    fn scanned(grid: &FieldGrid, polygon: &Polygon<f64>) -> BTreeSet<(u32, u32)> {
        let mut cells = BTreeSet::new();
        Scanline::default()
            .cells_held(grid, polygon, &mut |c| {
                assert!(cells.insert((c.m, c.n)), "{c} held twice");
            })
            .expect("not stopped");
        cells
    }

    /// The cells whose centres `polygon` holds, by the oracle.
    fn by_brute_force(grid: &FieldGrid, polygon: &Polygon<f64>) -> BTreeSet<(u32, u32)> {
        let mut cells = BTreeSet::new();
        brute_force(grid, polygon, &mut |c| {
            cells.insert((c.m, c.n));
        });
        cells
    }

    /// A polygon of the local frame from its exterior ring and holes, each as `(x, y)`.
    fn local(exterior: &[(f64, f64)], holes: &[&[(f64, f64)]]) -> Polygon<f64> {
        let ring = |points: &[(f64, f64)]| {
            LineString(points.iter().map(|&(x, y)| Coord { x, y }).collect())
        };
        Polygon::new(ring(exterior), holes.iter().map(|h| ring(h)).collect())
    }

    fn rectangle(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<(f64, f64)> {
        vec![(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
    }

    fn lean_grid(l1: f64, l2: f64, lean_deg: f64, along: u32, across: u32) -> FieldGrid {
        FieldGrid::new(GridSpec {
            cell_length_m: l1,
            cell_width_m: l2,
            lean_deg,
            cells_along: along,
            cells_across: across,
        })
        .expect("valid grid")
    }

    /// The ceiling of most tests: the contract's default.
    const MAX: f64 = DEFAULT_MAX_RATE;

    fn field() -> (FieldGrid, Origin) {
        let grid = FieldGrid::new(GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 20.0,
            lean_deg: 0.0,
            cells_along: 4,
            cells_across: 3,
        })
        .expect("valid grid");
        (
            grid,
            Origin {
                lat: 43.83,
                lon: 125.35,
                bearing_deg: 12.5,
            },
        )
    }

    /// A GeoJSON ring around the local rectangle `x0..x1, y0..y1`.
    fn ring(origin: &Origin, x0: f64, y0: f64, x1: f64, y1: f64) -> String {
        let corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)];
        let points: Vec<String> = corners
            .iter()
            .map(|&(x, y)| {
                let p = origin.to_lat_lon(LocalPoint { x, y });
                format!("[{},{}]", p.lon, p.lat)
            })
            .collect();
        format!("[[{}]]", points.join(","))
    }

    /// A GeoJSON polygon geometry around the local rectangle `x0..x1, y0..y1`.
    fn polygon(origin: &Origin, x0: f64, y0: f64, x1: f64, y1: f64) -> String {
        let coordinates = ring(origin, x0, y0, x1, y1);
        format!(r#"{{"type":"Polygon","coordinates":{coordinates}}}"#)
    }

    fn feature(geometry: &str, rate: &str) -> String {
        format!(r#"{{"type":"Feature","properties":{{"rate":{rate}}},"geometry":{geometry}}}"#)
    }

    fn collection(features: &[String]) -> String {
        format!(
            r#"{{"type":"FeatureCollection","features":[{}]}}"#,
            features.join(",")
        )
    }

    #[test]
    fn each_cell_takes_the_rate_of_the_polygon_holding_its_centre() {
        let (grid, origin) = field();
        // The western column (x 0..20) at 180, the lower half of the rest at 120.
        let west = feature(&polygon(&origin, -1.0, -1.0, 20.0, 161.0), "180");
        let south = feature(&polygon(&origin, 20.5, 0.0, 60.0, 80.0), "120");
        let text = collection(&[west, south]);
        let p = parse_geojson(&grid, &origin, text.as_bytes(), "kg/ha", 150.0, MAX)
            .expect("valid upload");
        let rate = |m, n| p.rate(CellIndex { m, n }).expect("inside");
        for m in 1..=4 {
            assert_eq!(rate(m, 1), 180.0);
        }
        assert_eq!((rate(1, 2), rate(2, 3)), (120.0, 120.0));
        assert_eq!((rate(3, 2), rate(4, 3)), (150.0, 150.0));
    }

    #[test]
    fn bad_features_are_all_named() {
        let (grid, origin) = field();
        let good = polygon(&origin, 0.0, 0.0, 10.0, 10.0);
        let text = collection(&[
            feature(&good, "-5"),
            feature(&good, r#""high""#),
            feature(&good, "5000.5"),
            feature(r#"{"type":"Point","coordinates":[125.35,43.83]}"#, "100"),
            format!(r#"{{"type":"Feature","properties":{{}},"geometry":{good}}}"#),
        ]);
        let err = parse_geojson(&grid, &origin, text.as_bytes(), "kg/ha", 0.0, MAX).unwrap_err();
        let fields: Vec<_> = err
            .0
            .iter()
            .map(|p| p.field.clone().unwrap_or_default())
            .collect();
        assert_eq!(
            fields,
            [
                "features[0].properties.rate",
                "features[1].properties.rate",
                "features[2].properties.rate",
                "features[3].geometry",
                "features[4].properties.rate"
            ]
        );
        assert_eq!(
            err.0[2].message,
            "must be at most 5000 per ha, found 5000.5"
        );
        assert!(err.0[3].message.contains("Point"), "{}", err.0[3].message);
    }

    #[test]
    fn overlapping_polygons_of_different_rates_are_refused() {
        let (grid, origin) = field();
        let a = feature(&polygon(&origin, 0.0, 0.0, 20.0, 40.0), "100");
        let b = feature(&polygon(&origin, 5.0, 5.0, 15.0, 35.0), "110");
        let err = parse_geojson(
            &grid,
            &origin,
            collection(&[a, b]).as_bytes(),
            "kg/ha",
            0.0,
            MAX,
        )
        .unwrap_err();
        assert!(
            err.0[0].message.contains("cell (1, 1)"),
            "{}",
            err.0[0].message
        );
    }

    #[test]
    fn the_ceiling_holds_for_feature_and_default_rates() {
        let (grid, origin) = field();
        let zone = |rate: &str| {
            let geometry = polygon(&origin, 0.0, 0.0, 20.0, 40.0);
            collection(&[feature(&geometry, rate)])
        };
        // `(feature rate, default rate, ceiling, expected (field, message) or None)`.
        let cases = [
            ("5000", 5000.0, MAX, None),
            ("1e300", 1e308, f64::INFINITY, None),
            (
                "1e308",
                0.0,
                MAX,
                Some((
                    "features[0].properties.rate",
                    "must be at most 5000 per ha, found 1e308",
                )),
            ),
            (
                "100",
                5001.0,
                MAX,
                Some(("default_rate", "must be at most 5000 per ha, found 5001")),
            ),
        ];
        for (rate, default_rate, max_rate, expected) in cases {
            let text = zone(rate);
            let result = parse_geojson(
                &grid,
                &origin,
                text.as_bytes(),
                "kg/ha",
                default_rate,
                max_rate,
            );
            let got = result.as_ref().err().map(|e| {
                (
                    e.0[0].field.clone().unwrap_or_default(),
                    e.0[0].message.clone(),
                )
            });
            let expected = expected.map(|(f, m)| (f.to_owned(), m.to_owned()));
            assert_eq!(got, expected, "rate {rate}, default {default_rate}");
            if let Ok(p) = result {
                assert_eq!(p.rate(CellIndex { m: 1, n: 1 }), rate.parse().ok());
            }
        }
    }

    #[test]
    fn files_that_are_not_geojson_say_what_they_are() {
        let (grid, origin) = field();
        let cases = [
            ("m,n,rate\n1,1,100\n", "looks like CSV"),
            (r#"{"type":"Polygon","coordinates":[]}"#, "bare geometry"),
            (r#"{"cells":[]}"#, "not GeoJSON"),
            (
                r#"{"type":"FeatureCollection","features":[]}"#,
                "no features",
            ),
        ];
        for (text, fragment) in cases {
            let err =
                parse_geojson(&grid, &origin, text.as_bytes(), "kg/ha", 0.0, MAX).unwrap_err();
            assert!(err.to_string().contains(fragment), "{text}: {err}");
        }
    }

    #[test]
    fn centres_on_an_edge_or_a_vertex_count_as_inside() {
        // 40 m x 20 m cells, no lean: centres at x = 10, 30, 50 and y = 20, 60, 100, 140.
        let g = lean_grid(40.0, 20.0, 0.0, 4, 3);
        /// Cells as `(m, n)`.
        type Cells = Vec<(u32, u32)>;
        // `(what, polygon, the cells it must hold)`.
        let cases: Vec<(&str, Polygon<f64>, Cells)> = vec![
            (
                "corners on four centres, edges along column lines and through rows",
                local(&rectangle(10.0, 20.0, 30.0, 60.0), &[]),
                vec![(1, 1), (1, 2), (2, 1), (2, 2)],
            ),
            (
                "a vertex on a centre where the ring crosses column 1's line: counted once",
                local(
                    &[
                        (0.0, 0.0),
                        (60.0, 0.0),
                        (60.0, 160.0),
                        (10.0, 100.0),
                        (0.0, 160.0),
                    ],
                    &[],
                ),
                vec![
                    (1, 1),
                    (2, 1),
                    (3, 1),
                    (1, 2),
                    (2, 2),
                    (3, 2),
                    (1, 3),
                    (2, 3),
                    (3, 3),
                    (4, 3),
                ],
            ),
            (
                "vertices on centres where the ring only touches column 2's line",
                local(&[(0.0, 0.0), (30.0, 60.0), (0.0, 80.0)], &[]),
                vec![(1, 1), (2, 1), (2, 2)],
            ),
            (
                "a vertex off the centres touching column 2's line",
                local(&[(0.0, 0.0), (30.0, 100.0), (0.0, 160.0)], &[]),
                vec![(2, 1), (3, 1), (4, 1), (3, 2)],
            ),
            (
                "an edge along column 1's line; a hole whose edge runs through (2, 2)",
                local(
                    &rectangle(10.0, 0.0, 60.0, 160.0),
                    &[&rectangle(30.0, 40.0, 40.0, 80.0)],
                ),
                (1..=4).flat_map(|m| [(m, 1), (m, 2), (m, 3)]).collect(),
            ),
            (
                "a hole strictly around one centre leaves it out",
                local(
                    &rectangle(0.0, 0.0, 60.0, 160.0),
                    &[&rectangle(25.0, 50.0, 35.0, 70.0)],
                ),
                (1..=4)
                    .flat_map(|m| [(m, 1), (m, 2), (m, 3)])
                    .filter(|&c| c != (2, 2))
                    .collect(),
            ),
            (
                "a sliver along a column line, thinner than the tolerance",
                local(&rectangle(30.0 - 4e-10, 0.0, 30.0 + 4e-10, 160.0), &[]),
                (1..=4).map(|m| (m, 2)).collect(),
            ),
        ];
        for (what, polygon, expected) in cases {
            let expected: BTreeSet<(u32, u32)> = expected.into_iter().collect();
            assert_eq!(scanned(&g, &polygon), expected, "{what}");
            assert_eq!(by_brute_force(&g, &polygon), expected, "oracle: {what}");
        }
    }

    #[test]
    fn the_edge_tolerance_is_a_nanometre() {
        let g = lean_grid(40.0, 20.0, 0.0, 4, 3);
        // Column 1's centres lie on x = 10; row 1's on y = 20. `(gap between the edge and
        // the centres, whether they count as on the edge)`.
        let cases = [
            (0.0, true),
            (0.5e-9, true),
            (0.99e-9, true),
            (2e-9, false),
            (1e-6, false),
        ];
        for (gap, inside) in cases {
            // A vertical edge beside column 1's centre line, and a slanted edge that passes
            // the centre of (1, 1) at `gap` across its own direction.
            let vertical = local(&rectangle(10.0 + gap, 0.0, 60.0, 160.0), &[]);
            assert_eq!(
                scanned(&g, &vertical).contains(&(1, 1)),
                inside,
                "vertical, {gap}"
            );
            let slope = 0.75f64;
            let lift = gap * (1.0 + slope * slope).sqrt();
            let slanted = local(
                &[
                    (0.0, 20.0 - 10.0 * slope + lift),
                    (60.0, 20.0 + 50.0 * slope + lift),
                    (60.0, 200.0),
                    (0.0, 200.0),
                ],
                &[],
            );
            assert_eq!(
                scanned(&g, &slanted).contains(&(1, 1)),
                inside,
                "slanted, {gap}"
            );
            assert_eq!(scanned(&g, &slanted), by_brute_force(&g, &slanted), "{gap}");
        }
    }

    #[test]
    fn a_polygon_larger_than_the_field_fills_it_and_one_beside_it_nothing() {
        let g = lean_grid(40.0, 20.0, 25.0, 4, 3);
        let all: BTreeSet<(u32, u32)> = g.cells().map(|c| (c.m, c.n)).collect();
        let huge = local(&rectangle(-1e6, -1e6, 1e6, 1e6), &[]);
        assert_eq!(scanned(&g, &huge), all);
        let beside = local(&rectangle(-500.0, 0.0, -1.0, 100.0), &[]);
        assert!(scanned(&g, &beside).is_empty());
        let above = local(&rectangle(0.0, 1000.0, 60.0, 1100.0), &[]);
        assert!(scanned(&g, &above).is_empty());
    }

    #[test]
    fn holes_and_multipolygon_parts_through_geojson() {
        let (grid, origin) = field();
        // The whole field at 180 with a hole around the centre of (2, 2), and a second
        // feature of two parts, at 90, in the hole and over nothing else.
        let outer = ring(&origin, -5.0, -5.0, 65.0, 165.0);
        let hole = ring(&origin, 25.0, 55.0, 35.0, 65.0);
        let with_hole = format!(
            r#"{{"type":"Polygon","coordinates":[{},{}]}}"#,
            &outer[1..outer.len() - 1],
            &hole[1..hole.len() - 1]
        );
        let parts = format!(
            r#"{{"type":"MultiPolygon","coordinates":[{},{}]}}"#,
            ring(&origin, 26.0, 56.0, 34.0, 64.0),
            ring(&origin, 100.0, 0.0, 120.0, 10.0)
        );
        let text = collection(&[feature(&with_hole, "180"), feature(&parts, "90")]);
        let p = parse_geojson(&grid, &origin, text.as_bytes(), "kg/ha", 0.0, MAX)
            .expect("valid upload");
        for cell in grid.cells() {
            let expected = if (cell.m, cell.n) == (2, 2) {
                90.0
            } else {
                180.0
            };
            assert_eq!(p.rate(cell), Some(expected), "{cell}");
        }
        // Without the second feature the hole's cell takes the default.
        let text = collection(&[feature(&with_hole, "180")]);
        let p = parse_geojson(&grid, &origin, text.as_bytes(), "kg/ha", 7.0, MAX)
            .expect("valid upload");
        assert_eq!(p.rate(CellIndex { m: 2, n: 2 }), Some(7.0));
        assert_eq!(p.explicit_cells(), grid.cell_count() - 1);
    }

    #[test]
    fn a_raised_flag_stops_the_scanline_within_the_column_it_is_filling() {
        let g = lean_grid(4.0, 2.0, 0.0, 50, 40);
        let everything = local(&rectangle(-1.0, -1.0, 81.0, 201.0), &[]);
        let cancel = Cancel::new();
        let mut held = 0;
        let placed = cancel.run(|| {
            Scanline::default().cells_held(&g, &everything, &mut |_| {
                held += 1;
                cancel.cancel();
            })
        });
        assert_eq!(placed, Err(Stopped));
        assert_eq!(held, 50, "one column of the 40, then stopped");
        // Under a flag nobody raises, every cell.
        let mut held = 0;
        let placed = Cancel::new()
            .run(|| Scanline::default().cells_held(&g, &everything, &mut |_| held += 1));
        assert_eq!((placed, held), (Ok(()), 2_000));
    }

    #[test]
    fn a_raised_flag_stops_a_costly_geojson_upload_and_a_lowered_one_places_it() {
        // 200 squares over the whole field, each filling every cell.
        let (grid, origin) = field();
        let square = feature(&polygon(&origin, -5.0, -5.0, 65.0, 165.0), "180");
        let text = collection(&vec![square; 200]);
        let read = |cancel: &Cancel| {
            cancel.run(|| parse_geojson(&grid, &origin, text.as_bytes(), "kg/ha", 0.0, MAX))
        };
        let raised = Cancel::new();
        raised.cancel();
        let err = read(&raised).expect_err("stopped");
        assert_eq!(err, BadLines::whole_file(cancel::STOPPED));
        let p = read(&Cancel::new()).expect("placed");
        assert_eq!(p.explicit_cells(), grid.cell_count());
    }

    /// A value in `0..1` per vertex, for jittering the angles of a star.
    fn unit() -> impl Strategy<Value = f64> {
        0.0f64..1.0
    }

    /// A random simple polygon somewhere over `grid`, possibly sticking out of it: a star
    /// (vertices in angular order around a centre), with or without a hole inside it, or
    /// an orthogonal or row-parallel polygon with its vertices on a lattice of half cells,
    /// so that its edges lie along column lines and cell boundaries and its vertices on
    /// centres.
    fn shape(grid: &FieldGrid) -> BoxedStrategy<Polygon<f64>> {
        let w = grid.column_width_m();
        let l1 = grid.cell_length_m();
        let tan = grid.tan_lean();
        let across = f64::from(grid.cells_across());
        let along = f64::from(grid.cells_along());
        let width = across * w;
        let height = along * l1 + (width * tan).abs();
        let y_floor = (width * tan).min(0.0);
        let star = (
            (-0.2f64..1.2, -0.2f64..1.2, 0.05f64..0.8),
            prop::collection::vec((unit(), 0.3f64..1.0), 3..40),
            prop::option::of((
                prop::collection::vec((unit(), 0.3f64..1.0), 3..12),
                0.1f64..0.55,
            )),
        )
            .prop_map(move |((cx, cy, r), outer, hole)| {
                let centre = (cx * width, y_floor + cy * height);
                let radius = r * width.max(height);
                let ring = |points: &[(f64, f64)], scale: f64| -> Vec<(f64, f64)> {
                    let k = points.len() as f64;
                    points
                        .iter()
                        .enumerate()
                        .map(|(i, &(jitter, reach))| {
                            let angle = (i as f64 + 0.9 * jitter) / k * std::f64::consts::TAU;
                            let (sin, cos) = angle.sin_cos();
                            (
                                centre.0 + scale * reach * cos,
                                centre.1 + scale * reach * sin,
                            )
                        })
                        .collect()
                };
                let exterior = ring(&outer, radius);
                // With 8 vertices or more no two are more than 90 degrees apart, so the
                // exterior stays beyond 0.3 cos(45) of the radius from the centre; a hole
                // within 0.55 x 0.3 of it is inside.
                match hole {
                    Some((hole, scale)) if outer.len() >= 8 => {
                        local(&exterior, &[&ring(&hole, radius * scale * 0.3)])
                    }
                    _ => local(&exterior, &[]),
                }
            });
        let half_cells_across = (2.0 * across) as i32;
        let half_cells_along = (2.0 * along) as i32;
        let x_of = move |j: i32| (f64::from(j) / 2.0) * w;
        let staircase = (
            prop::collection::btree_set(-2i32..half_cells_across + 3, 2..7),
            prop::collection::vec(1i32..half_cells_along + 3, 6),
            -3i32..half_cells_along,
            any::<bool>(),
        )
            .prop_map(move |(xs, heights, bottom, leaning)| {
                let xs: Vec<i32> = xs.into_iter().collect();
                // A row-parallel polygon follows the lean; an orthogonal one ignores it.
                let y_of = move |x: f64, j: i32| {
                    let lift = if leaning { x * tan } else { 0.0 };
                    lift + (f64::from(j) / 2.0) * l1
                };
                let mut ring = Vec::new();
                let first = x_of(xs[0]);
                let last = x_of(xs[xs.len() - 1]);
                ring.push((first, y_of(first, bottom)));
                ring.push((last, y_of(last, bottom)));
                // Up the right side, then across the steps from right to left.
                for i in (0..xs.len() - 1).rev() {
                    let top = bottom + heights[i % heights.len()];
                    let right = x_of(xs[i + 1]);
                    let left = x_of(xs[i]);
                    ring.push((right, y_of(right, top)));
                    ring.push((left, y_of(left, top)));
                }
                // Consecutive steps of equal height give a vertex in the middle of an
                // edge, which is still a simple polygon.
                local(&ring, &[])
            });
        let framed = (
            -2i32..half_cells_across,
            1i32..half_cells_across + 2,
            -2i32..half_cells_along,
            1i32..half_cells_along + 2,
            prop::option::of((unit(), unit(), unit(), unit())),
        )
            .prop_map(move |(x0, dx, y0, dy, hole)| {
                let (x1, y1) = (x0 + dx, y0 + dy);
                let outer = rectangle(
                    x_of(x0),
                    f64::from(y0) / 2.0 * l1,
                    x_of(x1),
                    f64::from(y1) / 2.0 * l1,
                );
                // A hole on the same lattice, strictly inside, when there is room.
                let inner = hole.and_then(|(a, b, c, d)| {
                    let pick = |lo: i32, hi: i32, u: f64| lo + ((f64::from(hi - lo)) * u) as i32;
                    (dx >= 3 && dy >= 3).then(|| {
                        let hx0 = pick(x0 + 1, x1 - 2, a);
                        let hx1 = pick(hx0 + 1, x1 - 1, b).max(hx0 + 1);
                        let hy0 = pick(y0 + 1, y1 - 2, c);
                        let hy1 = pick(hy0 + 1, y1 - 1, d).max(hy0 + 1);
                        rectangle(
                            x_of(hx0),
                            f64::from(hy0) / 2.0 * l1,
                            x_of(hx1),
                            f64::from(hy1) / 2.0 * l1,
                        )
                    })
                });
                match inner {
                    Some(inner) => local(&outer, &[&inner]),
                    None => local(&outer, &[]),
                }
            });
        prop_oneof![star, staircase, framed].boxed()
    }

    /// A small grid, leaning or not, with cells of varied proportions.
    fn small_grid() -> impl Strategy<Value = FieldGrid> {
        (
            prop_oneof![Just(40.0), 1.0f64..60.0],
            prop_oneof![Just(20.0), 1.0f64..40.0],
            prop_oneof![Just(0.0), -60.0f64..60.0],
            1u32..12,
            1u32..12,
        )
            .prop_map(|(l1, l2, lean, along, across)| lean_grid(l1, l2, lean, along, across))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        /// The scanline holds exactly the cells the old brute-force test holds.
        #[test]
        fn the_scanline_agrees_with_the_brute_force_oracle(
            (g, polygon) in small_grid().prop_flat_map(|g| { let s = shape(&g); (Just(g), s) })
        ) {
            prop_assert_eq!(scanned(&g, &polygon), by_brute_force(&g, &polygon), "{:?}", polygon);
        }

        /// Over several features, possibly overlapping and of two rates, placement gives
        /// the same rates, or the same problems, by either method.
        #[test]
        fn placement_agrees_with_the_oracle_over_several_features(
            (g, shapes) in small_grid().prop_flat_map(|g| {
                let s = prop::collection::vec((prop::collection::vec(shape(&g), 1..3), prop_oneof![Just(100.0), Just(200.0)]), 1..5);
                (Just(g), s)
            })
        ) {
            let zones: Vec<Zone> = shapes
                .into_iter()
                .enumerate()
                .map(|(feature, (parts, rate))| Zone { id: ZoneId::Feature(feature), shape: MultiPolygon(parts), rate })
                .collect();
            let mut scan = Scanline::default();
            let by_scanline = place(&g, &zones, Overlap::MustAgree, |p, hold| scan.cells_held(&g, p, hold)).map(|p| p.rates);
            let by_oracle = place(&g, &zones, Overlap::MustAgree, |p, hold| { brute_force(&g, p, hold); Ok(()) }).map(|p| p.rates);
            prop_assert_eq!(by_scanline, by_oracle);
        }
    }
}
