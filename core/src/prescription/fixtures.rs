//! The ceiling and the grid the prescription's unit tests share.

use crate::grid::{FieldGrid, GridSpec};
use crate::limits::DEFAULT_MAX_RATE;
use crate::units::CellIndex;

/// The ceiling of most tests: the contract's default.
pub(super) const MAX: f64 = DEFAULT_MAX_RATE;

/// A grid of 40 m x 20 m cells, 0.08 ha each.
pub(super) fn grid(along: u32, across: u32) -> FieldGrid {
    FieldGrid::new(GridSpec {
        cell_length_m: 40.0,
        cell_width_m: 20.0,
        lean_deg: 0.0,
        cells_along: along,
        cells_across: across,
    })
    .expect("valid grid")
}

pub(super) fn cell(m: u32, n: u32) -> CellIndex {
    CellIndex { m, n }
}
