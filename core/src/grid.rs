//! The field grid, and which cell the implement is in.
//!
//! Transcribes docs/method.md section 2. The origin `O` is a field corner, `y` runs along the
//! rows (the direction of travel) and `x` across. The start edge leaves `O` at the lean
//! `alpha` to the `x` axis, so one cell spans `w = l2 cos(alpha)` in `x`; column `n` covers
//! `x` in `[(n-1)w, n w]` and in it cell `m` lies between `y = x tan(alpha) + (m-1) l1` and
//! `y = x tan(alpha) + m l1`. A pass `L` of an implement `d` wide covers `x` in
//! `[d L, d (L+1)]`.
//!
//! The decisions where the study is silent are made here and tested here: at `S = 0` the
//! implement is in the first cell of its pass; a boundary belongs to the cell being left;
//! a cell outside the field is reported as outside, never clamped; quotients within 1e-9 of
//! a whole number count as that number.

use crate::limits::check_cell_size;
use crate::numeric::{ceil_tolerant, floor_tolerant};
use crate::units::{CellIndex, Direction};
use crate::validate::{Checker, Invalid};
use serde::{Deserialize, Serialize};

/// Largest number of cells along or across a field.
pub const MAX_CELLS_PER_SIDE: u32 = 10_000;
/// Largest number of cells in a field; the contract's limit, kept in [`crate::limits`].
pub use crate::limits::MAX_CELLS;
/// Largest lean of the start edge, in degrees either way; beyond it a cell is a sliver.
pub const MAX_LEAN_DEG: f64 = 80.0;

/// The grid as a user describes it, before it is checked (the API's field shape).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct GridSpec {
    /// `l1`: cell length along the rows, metres.
    pub cell_length_m: f64,
    /// `l2`: cell width measured along the start edge, metres.
    pub cell_width_m: f64,
    /// `alpha`: the angle of the start edge to the `x` axis, degrees.
    pub lean_deg: f64,
    /// `Mmax`: cells along the rows.
    pub cells_along: u32,
    /// `Nmax`: cells across the rows.
    pub cells_across: u32,
}

/// Where the grid's corner `O` is on Earth, and which way its `y` axis points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct Origin {
    /// Latitude of `O`, degrees north.
    #[cfg_attr(feature = "schema", schemars(range(min = -89.0, max = 89.0)))]
    pub lat: f64,
    /// Longitude of `O`, degrees east.
    #[cfg_attr(feature = "schema", schemars(range(min = -180.0, max = 180.0)))]
    pub lon: f64,
    /// Bearing of the `y` axis, degrees clockwise from north. `x` points 90 degrees
    /// clockwise from `y`.
    #[cfg_attr(feature = "schema", schemars(range(min = -360.0, max = 360.0)))]
    pub bearing_deg: f64,
}

impl Origin {
    /// Checks the ranges of an origin, naming each bad field under `prefix`.
    pub fn check(&self, prefix: &str, checker: &mut Checker) {
        checker.within(&format!("{prefix}lat"), self.lat, -89.0, 89.0);
        checker.within(&format!("{prefix}lon"), self.lon, -180.0, 180.0);
        checker.within(
            &format!("{prefix}bearing_deg"),
            self.bearing_deg,
            -360.0,
            360.0,
        );
    }

    /// The latitude and longitude of a point of the local frame.
    ///
    /// The frame is a plane tangent to the WGS 84 ellipsoid at `O`, scaled by the
    /// meridional and prime-vertical radii of curvature there. For a field a few
    /// kilometres across the error is a few millimetres, far below the method's own.
    pub fn to_lat_lon(&self, p: LocalPoint) -> LatLon {
        let (meridional, parallel) = self.radii();
        let (sin_b, cos_b) = self.bearing_deg.to_radians().sin_cos();
        let east = p.x * cos_b + p.y * sin_b;
        let north = -p.x * sin_b + p.y * cos_b;
        LatLon {
            lat: self.lat + (north / meridional).to_degrees(),
            lon: self.lon + (east / parallel).to_degrees(),
        }
    }

    /// The point of the local frame at a latitude and longitude: the exact inverse of
    /// [`Origin::to_lat_lon`].
    pub fn to_local(&self, p: LatLon) -> LocalPoint {
        let (meridional, parallel) = self.radii();
        let (sin_b, cos_b) = self.bearing_deg.to_radians().sin_cos();
        let north = (p.lat - self.lat).to_radians() * meridional;
        let east = (p.lon - self.lon).to_radians() * parallel;
        LocalPoint {
            x: east * cos_b - north * sin_b,
            y: east * sin_b + north * cos_b,
        }
    }

    /// Metres per radian of latitude (the meridional radius of curvature) and of longitude
    /// (the prime-vertical radius times the cosine of the latitude) at `O`, on WGS 84.
    fn radii(&self) -> (f64, f64) {
        const A: f64 = 6_378_137.0;
        const E2: f64 = 6.694_379_990_14e-3;
        let lat0 = self.lat.to_radians();
        let w = (1.0 - E2 * lat0.sin().powi(2)).sqrt();
        (A * (1.0 - E2) / (w * w * w), A / w * lat0.cos())
    }
}

/// A point of the field's local frame, metres from `O`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct LocalPoint {
    /// Across the rows.
    pub x: f64,
    /// Along the rows.
    pub y: f64,
}

/// A point on Earth, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct LatLon {
    /// Degrees north.
    pub lat: f64,
    /// Degrees east.
    pub lon: f64,
}

/// A checked field grid. [`FieldGrid::new`] is the only way to make one.
#[derive(Debug, Clone, PartialEq)]
pub struct FieldGrid {
    spec: GridSpec,
    /// `w = l2 cos(alpha)`, the width of a column in `x`.
    column_width_m: f64,
    tan_lean: f64,
}

/// Where the implement is: the cell index the formulas give, which may lie outside the
/// field, and the cell itself when it is inside.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    /// `m` by the formula, possibly outside `1..=Mmax`.
    pub m: i64,
    /// `n` by the formula, possibly outside `1..=Nmax`.
    pub n: i64,
    /// The cell, when `(m, n)` is inside the field.
    pub cell: Option<CellIndex>,
}

/// One column under the implement and the share of the working width that falls in it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct ColumnShare {
    /// The column, possibly outside `1..=Nmax` when the implement overhangs the field.
    pub n: i64,
    /// The fraction of the working width over this column, in `(0, 1]`.
    pub share: f64,
    /// Whether the column is one of the field's.
    pub inside: bool,
}

impl FieldGrid {
    /// Checks a grid description, naming every bad field: cell sizes within
    /// [`crate::limits::MIN_CELL_SIZE_M`] to [`crate::limits::MAX_CELL_SIZE_M`], the lean
    /// within [`MAX_LEAN_DEG`] either way, each side 1 to [`MAX_CELLS_PER_SIDE`] cells and
    /// at most [`MAX_CELLS`] cells in all.
    pub fn new(spec: GridSpec) -> Result<FieldGrid, Invalid> {
        let mut c = Checker::new();
        check_cell_size(&mut c, "cell_length_m", spec.cell_length_m);
        check_cell_size(&mut c, "cell_width_m", spec.cell_width_m);
        c.within("lean_deg", spec.lean_deg, -MAX_LEAN_DEG, MAX_LEAN_DEG);
        for (field, count) in [
            ("cells_along", spec.cells_along),
            ("cells_across", spec.cells_across),
        ] {
            if count == 0 || count > MAX_CELLS_PER_SIDE {
                c.problem(
                    field,
                    format!("must be between 1 and {MAX_CELLS_PER_SIDE}, got {count}"),
                );
            }
        }
        let cells = u64::from(spec.cells_along) * u64::from(spec.cells_across);
        if cells > MAX_CELLS {
            c.problem(
                "cells_across",
                format!(
                    "the field may have at most {MAX_CELLS} cells in all (cells_along times \
                     cells_across), got {} x {} = {cells}",
                    spec.cells_along, spec.cells_across
                ),
            );
        }
        let lean = spec.lean_deg.to_radians();
        let grid = FieldGrid {
            spec,
            column_width_m: spec.cell_width_m * lean.cos(),
            tan_lean: lean.tan(),
        };
        c.finish(grid)
    }

    /// The description this grid was made from.
    pub fn spec(&self) -> &GridSpec {
        &self.spec
    }

    /// `l1`, metres.
    pub fn cell_length_m(&self) -> f64 {
        self.spec.cell_length_m
    }

    /// `w = l2 cos(alpha)`: how wide a column is in `x`, metres.
    pub fn column_width_m(&self) -> f64 {
        self.column_width_m
    }

    /// `Mmax`.
    pub fn cells_along(&self) -> u32 {
        self.spec.cells_along
    }

    /// `Nmax`.
    pub fn cells_across(&self) -> u32 {
        self.spec.cells_across
    }

    /// Number of cells in the field.
    pub fn cell_count(&self) -> usize {
        self.spec.cells_along as usize * self.spec.cells_across as usize
    }

    /// The length of a row, `Mmax l1`, metres.
    pub fn row_length_m(&self) -> f64 {
        f64::from(self.spec.cells_along) * self.spec.cell_length_m
    }

    /// Area of one cell in hectares: a parallelogram `l1` high and `w` wide.
    pub fn cell_area_ha(&self) -> f64 {
        self.spec.cell_length_m * self.column_width_m / 10_000.0
    }

    /// Area of the whole grid in hectares, `Mmax l1 Nmax w / 10000`.
    pub fn area_ha(&self) -> f64 {
        self.row_length_m() * f64::from(self.spec.cells_across) * self.column_width_m / 10_000.0
    }

    /// Whether `cell` is one of the field's.
    pub fn contains(&self, cell: CellIndex) -> bool {
        (1..=self.spec.cells_along).contains(&cell.m)
            && (1..=self.spec.cells_across).contains(&cell.n)
    }

    /// A dense index of a cell of the field, row-major by `m` then `n`, for tables.
    pub fn cell_offset(&self, cell: CellIndex) -> Option<usize> {
        self.contains(cell).then(|| {
            (cell.m as usize - 1) * self.spec.cells_across as usize + (cell.n as usize - 1)
        })
    }

    /// Every cell of the field in [`FieldGrid::cell_offset`] order.
    pub fn cells(&self) -> impl Iterator<Item = CellIndex> + '_ {
        (1..=self.spec.cells_along)
            .flat_map(move |m| (1..=self.spec.cells_across).map(move |n| CellIndex { m, n }))
    }

    /// `ceil(S / l1)`, at least 1: how many cells along its pass the implement has reached
    /// at corrected distance `s` (at `S = 0` it is in the first). A negative `s` counts as 0.
    pub fn cells_into_pass(&self, s: f64) -> i64 {
        ceil_tolerant(s.max(0.0) / self.spec.cell_length_m).max(1)
    }

    /// The column under the implement's outer edge on pass `pass`:
    /// `n = ceil(d (L+1) / (l2 cos alpha))`.
    pub fn column_of_pass(&self, pass: u32, working_width_m: f64) -> i64 {
        ceil_tolerant(working_width_m * (f64::from(pass) + 1.0) / self.column_width_m)
    }

    /// The cell of the implement on pass `pass` in `direction`, `s` corrected metres
    /// after the pass began:
    ///
    /// - forward: `m = ceil(S / l1)`;
    /// - reverse: `m = Mmax - (ceil(S / l1) - 1)`;
    ///
    /// and `n` as [`FieldGrid::column_of_pass`].
    pub fn locate(
        &self,
        pass: u32,
        direction: Direction,
        s: f64,
        working_width_m: f64,
    ) -> Location {
        self.cell_of_count(pass, direction, self.cells_into_pass(s), working_width_m)
    }

    /// The cell of the `k`-th cell along pass `pass` (`k = ceil(S / l1)`, from 1).
    pub fn cell_of_count(
        &self,
        pass: u32,
        direction: Direction,
        k: i64,
        working_width_m: f64,
    ) -> Location {
        let n = self.column_of_pass(pass, working_width_m);
        self.cell_in_column(direction, k, n)
    }

    /// The column under a point `x` metres across the field (`ceil(x / w)`; a point on a
    /// column boundary is in the column to its left, as the outer edge is).
    pub fn column_at(&self, x: f64) -> i64 {
        ceil_tolerant(x / self.column_width_m)
    }

    /// The cell of the `k`-th cell along a pass in `direction`, in column `n` (which may
    /// lie outside the field).
    pub fn cell_in_column(&self, direction: Direction, k: i64, n: i64) -> Location {
        let m = match direction {
            Direction::Forward => k,
            Direction::Reverse => i64::from(self.spec.cells_along) - (k - 1),
        };
        let inside = (1..=i64::from(self.spec.cells_along)).contains(&m)
            && (1..=i64::from(self.spec.cells_across)).contains(&n);
        Location {
            m,
            n,
            cell: inside.then_some(CellIndex {
                m: m as u32,
                n: n as u32,
            }),
        }
    }

    /// Every column the implement covers on pass `pass`,
    /// `floor(d L / w) + 1 ..= ceil(d (L+1) / w)`, with the share of the width in each.
    pub fn span(&self, pass: u32, working_width_m: f64) -> Vec<ColumnShare> {
        let w = self.column_width_m;
        let left = working_width_m * f64::from(pass);
        let right = left + working_width_m;
        let first = floor_tolerant(left / w) + 1;
        let last = ceil_tolerant(right / w);
        (first..=last)
            .filter_map(|n| {
                let lo = ((n - 1) as f64 * w).max(left);
                let hi = (n as f64 * w).min(right);
                let share = (hi - lo) / working_width_m;
                (share > 1e-12).then_some(ColumnShare {
                    n,
                    share,
                    inside: (1..=i64::from(self.spec.cells_across)).contains(&n),
                })
            })
            .collect()
    }

    /// The cell a point of the local frame lies in, if any (a point on a boundary is in
    /// the cell it begins).
    pub fn cell_under(&self, p: LocalPoint) -> Option<CellIndex> {
        let n = floor_tolerant(p.x / self.column_width_m) + 1;
        let m = floor_tolerant((p.y - p.x * self.tan_lean) / self.spec.cell_length_m) + 1;
        let cell = CellIndex {
            m: u32::try_from(m).ok()?,
            n: u32::try_from(n).ok()?,
        };
        self.contains(cell).then_some(cell)
    }

    /// The field's outline in the local frame, counter-clockwise from `O`.
    pub fn outline(&self) -> [LocalPoint; 4] {
        let width = f64::from(self.spec.cells_across) * self.column_width_m;
        let lean = width * self.tan_lean;
        let rows = self.row_length_m();
        [
            LocalPoint { x: 0.0, y: 0.0 },
            LocalPoint { x: width, y: lean },
            LocalPoint {
                x: width,
                y: lean + rows,
            },
            LocalPoint { x: 0.0, y: rows },
        ]
    }

    /// The corners of a cell in the local frame, counter-clockwise from the one nearest `O`.
    pub fn cell_polygon(&self, cell: CellIndex) -> [LocalPoint; 4] {
        let w = self.column_width_m;
        let l1 = self.spec.cell_length_m;
        let x0 = f64::from(cell.n - 1) * w;
        let x1 = f64::from(cell.n) * w;
        let y0 = f64::from(cell.m - 1) * l1;
        let y1 = f64::from(cell.m) * l1;
        [
            LocalPoint {
                x: x0,
                y: x0 * self.tan_lean + y0,
            },
            LocalPoint {
                x: x1,
                y: x1 * self.tan_lean + y0,
            },
            LocalPoint {
                x: x1,
                y: x1 * self.tan_lean + y1,
            },
            LocalPoint {
                x: x0,
                y: x0 * self.tan_lean + y1,
            },
        ]
    }

    /// The centre of a cell in the local frame: `x = (n - 0.5) w`,
    /// `y = x tan(alpha) + (m - 0.5) l1`.
    ///
    /// Computed by the formula rather than as the mean of the corners, so that every user
    /// of a centre (a GeoJSON scanline walks the column lines `x = (n - 0.5) w`) gets the
    /// same bits for it.
    pub fn cell_centre(&self, cell: CellIndex) -> LocalPoint {
        let x = self.column_centre_x(cell.n);
        LocalPoint {
            x,
            y: x * self.tan_lean + (f64::from(cell.m) - 0.5) * self.spec.cell_length_m,
        }
    }

    /// `x = (n - 0.5) w`: the line the centres of column `n` lie on.
    pub fn column_centre_x(&self, n: u32) -> f64 {
        (f64::from(n) - 0.5) * self.column_width_m
    }

    /// `tan(alpha)`: how much `y` a cell boundary gains per metre of `x`.
    pub fn tan_lean(&self) -> f64 {
        self.tan_lean
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn grid(l1: f64, l2: f64, lean: f64, along: u32, across: u32) -> FieldGrid {
        FieldGrid::new(GridSpec {
            cell_length_m: l1,
            cell_width_m: l2,
            lean_deg: lean,
            cells_along: along,
            cells_across: across,
        })
        .expect("valid grid")
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// `check(direction, s, expected m)` on a 7 x 10 grid of 40 m x 20 m cells, pass 0 of a
    /// 20 m implement.
    fn check_m(direction: Direction, s: f64, expected: i64) {
        let g = grid(40.0, 20.0, 0.0, 7, 10);
        let at = g.locate(0, direction, s, 20.0);
        assert_eq!(at.m, expected, "{direction:?} at S = {s}");
        assert_eq!(
            at.cell.is_some(),
            (1..=7).contains(&expected),
            "{direction:?} at S = {s}"
        );
    }

    #[test]
    fn forward_cells_follow_ceil_of_distance() {
        check_m(Direction::Forward, 0.0, 1);
        check_m(Direction::Forward, 0.001, 1);
        check_m(Direction::Forward, 39.99, 1);
        check_m(Direction::Forward, 40.0, 1);
        check_m(Direction::Forward, 40.0 + 1e-12, 1);
        check_m(Direction::Forward, 40.0 - 1e-12, 1);
        check_m(Direction::Forward, 40.01, 2);
        check_m(Direction::Forward, 280.0, 7);
        check_m(Direction::Forward, 280.01, 8);
    }

    #[test]
    fn reverse_cells_count_down_from_the_far_edge() {
        check_m(Direction::Reverse, 0.0, 7);
        check_m(Direction::Reverse, 40.0, 7);
        check_m(Direction::Reverse, 40.01, 6);
        check_m(Direction::Reverse, 280.0, 1);
        check_m(Direction::Reverse, 280.01, 0);
    }

    #[test]
    fn boundary_flicker_is_absorbed_at_every_multiple() {
        // 0.1 + 0.2 style sums: accumulate 0.1 m steps to 40 m and the cell must still be 1.
        let g = grid(40.0, 20.0, 0.0, 7, 10);
        let s: f64 = (0..400).map(|_| 0.1).sum();
        assert!(
            s != 40.0,
            "the sum should carry rounding error for this test to mean anything"
        );
        assert_eq!(g.locate(0, Direction::Forward, s, 20.0).m, 1);
    }

    #[test]
    fn column_is_under_the_outer_edge_and_outside_is_not_clamped() {
        let g = grid(40.0, 20.0, 0.0, 7, 10);
        // d = 20 m: pass L is column L + 1.
        assert_eq!(g.column_of_pass(0, 20.0), 1);
        assert_eq!(g.column_of_pass(9, 20.0), 10);
        assert_eq!(g.locate(10, Direction::Forward, 5.0, 20.0).cell, None);
        assert_eq!(g.locate(10, Direction::Forward, 5.0, 20.0).n, 11);
        // d = 3.6 m on 20 m columns: pass 5 covers x in [18, 21.6], outer edge in column 2.
        assert_eq!(g.column_of_pass(5, 3.6), 2);
        assert_eq!(g.column_of_pass(4, 3.6), 1);
    }

    #[test]
    fn leaning_grid_narrows_columns_by_cos_alpha() {
        let g = grid(40.0, 20.0, 60.0, 7, 10);
        assert!(close(g.column_width_m(), 10.0, 1e-9));
        // 10 m implement on 10 m columns: pass L covers column L + 1 even at a steep lean.
        assert_eq!(g.column_of_pass(0, 10.0), 1);
        assert_eq!(g.column_of_pass(3, 10.0), 4);
        assert!(close(g.cell_area_ha(), 40.0 * 10.0 / 10_000.0, 1e-12));
    }

    #[test]
    fn span_reports_each_straddled_column_and_its_share() {
        let g = grid(40.0, 20.0, 0.0, 7, 2);
        // 30 m implement, pass 0: x in [0, 30] covers column 1 fully and half of column 2.
        let span = g.span(0, 30.0);
        assert_eq!(span.iter().map(|c| c.n).collect::<Vec<_>>(), vec![1, 2]);
        assert!(close(span[0].share, 20.0 / 30.0, 1e-12));
        assert!(close(span[1].share, 10.0 / 30.0, 1e-12));
        // Pass 1: x in [30, 60]; the field ends at 40, so column 3 is outside.
        let span = g.span(1, 30.0);
        assert_eq!(
            span.iter().map(|c| (c.n, c.inside)).collect::<Vec<_>>(),
            vec![(2, true), (3, false)]
        );
        // A whole multiple: 20 m implement on 20 m columns covers exactly one column.
        let span = g.span(1, 20.0);
        assert_eq!(span.len(), 1);
        assert_eq!(span[0].n, 2);
        assert!(close(span[0].share, 1.0, 1e-12));
    }

    #[test]
    fn polygons_tile_a_leaning_grid() {
        let g = grid(40.0, 20.0, 10.0, 3, 2);
        let tan = 10f64.to_radians().tan();
        let w = 20.0 * 10f64.to_radians().cos();
        let p = g.cell_polygon(CellIndex { m: 2, n: 2 });
        assert!(close(p[0].x, w, 1e-9) && close(p[0].y, w * tan + 40.0, 1e-9));
        assert!(close(p[2].x, 2.0 * w, 1e-9) && close(p[2].y, 2.0 * w * tan + 80.0, 1e-9));
        // Neighbouring cells share an edge: the top of (1, n) is the bottom of (2, n).
        let below = g.cell_polygon(CellIndex { m: 1, n: 2 });
        assert_eq!(below[3], p[0]);
        assert_eq!(below[2], p[1]);
    }

    #[test]
    fn a_centre_is_the_middle_of_its_cell() {
        let g = grid(40.0, 20.0, 10.0, 3, 2);
        for cell in g.cells() {
            let corners = g.cell_polygon(cell);
            let centre = g.cell_centre(cell);
            let mean_x = corners.iter().map(|p| p.x).sum::<f64>() / 4.0;
            let mean_y = corners.iter().map(|p| p.y).sum::<f64>() / 4.0;
            assert!(close(centre.x, mean_x, 1e-9) && close(centre.y, mean_y, 1e-9));
            assert_eq!(centre.x, g.column_centre_x(cell.n));
        }
        assert!(close(g.tan_lean(), 10f64.to_radians().tan(), 1e-15));
    }

    #[test]
    fn origin_places_the_grid_by_bearing() {
        let origin = Origin {
            lat: 43.83,
            lon: 125.35,
            bearing_deg: 90.0,
        };
        // Bearing 90: y points east, x points south.
        let east = origin.to_lat_lon(LocalPoint { x: 0.0, y: 1000.0 });
        assert!(close(east.lat, 43.83, 1e-9));
        assert!(east.lon > 125.35);
        let south = origin.to_lat_lon(LocalPoint { x: 1000.0, y: 0.0 });
        assert!(south.lat < 43.83);
        assert!(close(south.lon, 125.35, 1e-9));
        // One kilometre north is about 0.009 degrees of latitude at 44 degrees north.
        let north = Origin {
            bearing_deg: 0.0,
            ..origin
        }
        .to_lat_lon(LocalPoint { x: 0.0, y: 1000.0 });
        assert!(
            close(north.lat - 43.83, 1000.0 / 111_100.0, 2e-5),
            "{}",
            north.lat
        );
    }

    #[test]
    fn every_bad_field_is_named() {
        let err = FieldGrid::new(GridSpec {
            cell_length_m: 0.0,
            cell_width_m: f64::NAN,
            lean_deg: 85.0,
            cells_along: 0,
            cells_across: 20_000,
        })
        .unwrap_err();
        let fields: Vec<_> = err.0.iter().map(|p| p.field.as_str()).collect();
        assert_eq!(
            fields,
            [
                "cell_length_m",
                "cell_width_m",
                "lean_deg",
                "cells_along",
                "cells_across"
            ]
        );
    }

    #[test]
    fn the_contract_limits_hold_at_their_edges() {
        let spec = GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 20.0,
            lean_deg: 0.0,
            cells_along: 7,
            cells_across: 10,
        };
        // `check(spec, expected problems as (field, message))`.
        let check = |spec: GridSpec, expected: &[(&str, &str)]| {
            let got: Vec<(String, String)> = match FieldGrid::new(spec) {
                Ok(_) => vec![],
                Err(Invalid(problems)) => {
                    problems.into_iter().map(|p| (p.field, p.message)).collect()
                }
            };
            let expected: Vec<(String, String)> = expected
                .iter()
                .map(|&(f, m)| (f.to_owned(), m.to_owned()))
                .collect();
            assert_eq!(got, expected, "{spec:?}");
        };
        let sizes = |l1, l2| GridSpec {
            cell_length_m: l1,
            cell_width_m: l2,
            ..spec
        };
        check(sizes(0.5, 1000.0), &[]);
        check(sizes(1000.0, 0.5), &[]);
        check(
            sizes(0.4, 1000.5),
            &[
                (
                    "cell_length_m",
                    "must be between 0.5 m and 1000 m, got 0.4 m",
                ),
                (
                    "cell_width_m",
                    "must be between 0.5 m and 1000 m, got 1000.5 m",
                ),
            ],
        );
        check(
            sizes(1.7e308, 20.0),
            &[(
                "cell_length_m",
                "must be between 0.5 m and 1000 m, got 1.7e308 m",
            )],
        );
        let count = |along, across| GridSpec {
            cells_along: along,
            cells_across: across,
            ..spec
        };
        // 2,000 x 2,000 is the largest square field; 1,000 x 4,000 is as many cells.
        check(count(2000, 2000), &[]);
        check(count(1000, 4000), &[]);
        check(
            count(2001, 2000),
            &[(
                "cells_across",
                "the field may have at most 4000000 cells in all (cells_along times \
                 cells_across), got 2001 x 2000 = 4002000",
            )],
        );
        assert_eq!(MAX_CELLS, crate::limits::MAX_CELLS);
    }

    proptest! {
        /// `m` stays inside the field for every distance up to the far edge, and is
        /// outside (never clamped) beyond it, in both directions.
        #[test]
        fn m_stays_inside_until_the_far_edge(
            l1 in 1.0f64..200.0,
            along in 1u32..60,
            frac in 0.0f64..=1.0,
            beyond in 1e-6f64..500.0,
            reverse: bool,
        ) {
            let g = grid(l1, 20.0, 0.0, along, 3);
            let dir = if reverse { Direction::Reverse } else { Direction::Forward };
            let row = g.row_length_m();
            let inside = g.locate(0, dir, frac * row, 20.0);
            prop_assert!(inside.cell.is_some(), "S = {} of row {} gave m = {}", frac * row, row, inside.m);
            let outside = g.locate(0, dir, row + beyond.max(row * 1e-8), 20.0);
            prop_assert!(outside.cell.is_none());
            prop_assert!(outside.m < 1 || outside.m > i64::from(along));
        }

        /// The shares of a span add up to the whole width, and the outer-edge column is
        /// the last one of the span.
        #[test]
        fn span_shares_sum_to_one(
            l2 in 1.0f64..40.0,
            lean in -60.0f64..60.0,
            width in 0.5f64..40.0,
            pass in 0u32..50,
        ) {
            let g = grid(40.0, l2, lean, 10, 200);
            let span = g.span(pass, width);
            let total: f64 = span.iter().map(|c| c.share).sum();
            prop_assert!((total - 1.0).abs() < 1e-9, "shares sum to {}", total);
            prop_assert_eq!(span.last().map(|c| c.n), Some(g.column_of_pass(pass, width)));
        }
    }
}
