//! Prescriptions: the rate to apply in every cell of a field grid.
//!
//! Agronomy software exports a prescription either as CSV (a header `m,n,rate`, then one
//! cell a line) or as JSON
//! (`{"unit":"kg/ha","default_rate":150,"cells":[{"m":1,"n":1,"rate":180}]}`). This module
//! checks such an upload against the field's [`FieldGrid`] and answers either a whole,
//! checked [`Prescription`] or every problem it found, each on the line the user's editor
//! shows. It never answers part of a prescription: the parsers return
//! `Result<Prescription, BadLines>`, so a caller that got problems has nothing it could
//! store by mistake. A cell the upload leaves out takes the default rate (0 when none).
//!
//! Decisions the contract leaves open, made here and tested here:
//!
//! - CSV header: the three columns `m`, `n` and `rate`, each exactly once, in any order,
//!   compared case-insensitively after trimming. Any other column is rejected by name, so a
//!   column the user meant to matter never disappears silently.
//! - CSV lines that are empty or hold only commas and spaces (spreadsheets write them) are
//!   skipped. They still count for line numbers, which are the editor's, header line 1.
//! - A UTF-8 byte-order mark at the start of either kind of file is ignored.
//! - `m` and `n` must be written as whole numbers (`1`, not `1.0` or `"1"`) in both formats.
//! - A rate of `-0` is stored as 0. A rate, the default rate included, must be finite, not
//!   negative and at most the ceiling `max_rate` every parser and constructor takes as its
//!   last argument: the server passes its configured ceiling (`WHEELGRID_MAX_RATE`, by
//!   default [`crate::limits::DEFAULT_MAX_RATE`] per ha) for an upload, and
//!   `f64::INFINITY`, which means no ceiling, when it reads back a document it stored
//!   under a ceiling that may since have changed. A rate above the ceiling is refused like
//!   a negative one, on its line or `cells[i]`. The ceiling is per hectare in whatever
//!   unit the prescription has: units vary too much (kg, L, seeds) for one limit per unit
//!   to be known here, so the caller chooses.
//! - A JSON upload must have `cells`, though the list may be empty: that is a uniform
//!   prescription, and it is what [`Prescription::uniform`] serialises to. A CSV upload
//!   with a header and no cells is rejected: its rows were most likely lost on export.
//! - JSON problems about `cells[i]` are reported on the line where that element starts;
//!   top-level fields on the line of their key. A key repeated within one object is
//!   rejected, since JSON readers disagree on which copy wins.
//! - `unit`: at most [`MAX_UNIT_CHARS`] characters, ending in `/ha` or `/ac` after a
//!   non-empty product unit without spaces at its ends (`kg/ha`, `L/ha`, `kg N/ha`,
//!   `lb/ac`, `gal/ac`). The rates stay in that unit; [`RateUnit`] converts them where
//!   the implement needs kilograms or litres per hectare.
//! - At most [`MAX_PROBLEMS`] problems are listed, then one line counts the rest; and a
//!   list of more cells than the field has stops being read at the first extra cell.
//!
//! The module is split by concern. This file holds the [`Prescription`] type, how it is
//! made from a list of cells and what it answers. [`read`] reads an upload in any
//! [`UploadFormat`], answering a [`Read`] or a [`ReadError`]. `builder` checks cells one
//! by one against the grid; `problems` holds what every reader shares (the capped list
//! of problems, the text and unit checks, and the one rate rule, [`rate_rule`], worded
//! once); each reader words its own format's other problems. `csv` and `json` read the two uploads that
//! list cells (`json` over the scan in `json_scan`, which keeps the line of each value),
//! [`geojson`] the upload of polygons (and places every format's zones), [`shapefile`]
//! and [`isoxml`] the farm-software formats; `stored` is the compact form a prescription
//! is kept in, and `summary` the figures a good upload answers.

mod builder;
mod csv;
#[cfg(test)]
mod fixtures;
pub mod geojson;
pub mod isoxml;
mod json;
mod json_scan;
mod problems;
mod read;
pub mod shapefile;
mod stored;
mod summary;

pub use builder::DEFAULT_UNIT;
pub use json::parse_json;
pub use problems::{MAX_PROBLEMS, MAX_UNIT_CHARS, RateAt, RateProblem, rate_rule};
pub use read::{Asked, Read, ReadError, Source, UploadFormat, read};
// `self::` because the `csv` crate has the same name as the module.
pub use self::csv::parse_csv;
pub use summary::{RateRaster, Summary};

use crate::grid::FieldGrid;
use crate::units::{CellIndex, RateUnit};
use crate::validate::BadLines;
use builder::{Builder, Origin};
use serde::Serialize;

/// A checked prescription: a rate for every cell of one field grid.
///
/// Made only by [`parse_csv`], [`parse_json`], [`Prescription::from_cells`] and
/// [`Prescription::uniform`]. It keeps a copy of the grid it was checked against, so
/// [`Prescription::rate`] needs no grid. When a field's grid changes, [`Prescription::fits`]
/// says so, and the stored form must be checked again with [`parse_json`]. The rate
/// ceiling it was checked under is not kept: a job holds its own
/// ([`crate::job::JobConfig::max_rate`]) and refuses a cell above it.
///
/// It serialises to the JSON upload shape (`unit`, `default_rate`, and the cells given
/// explicitly), so what a GET returns a PUT accepts.
#[derive(Debug, Clone, PartialEq)]
pub struct Prescription {
    grid: FieldGrid,
    unit: String,
    default_rate: f64,
    /// The rate of every cell, defaults included, in [`FieldGrid::cell_offset`] order.
    rates: Vec<f64>,
    /// Whether each cell was given rather than left to the default, in the same order.
    given: Vec<bool>,
}

/// One cell given explicitly, in the shape of a JSON upload's `cells` element.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PrescribedCell {
    /// Along the rows, from 1.
    pub m: u32,
    /// Across the rows, from 1.
    pub n: u32,
    /// The rate, in the prescription's unit.
    pub rate: f64,
}

impl PrescribedCell {
    /// The cell this rate is for.
    pub fn cell(&self) -> CellIndex {
        CellIndex {
            m: self.m,
            n: self.n,
        }
    }
}

impl Prescription {
    /// The same rate in every cell of the field, at most `max_rate`.
    ///
    /// The rate is checked as a default rate and, like the unit, named so in a problem.
    pub fn uniform(
        grid: &FieldGrid,
        unit: &str,
        rate: f64,
        max_rate: f64,
    ) -> Result<Prescription, BadLines> {
        Prescription::from_cells(grid, unit, rate, [], max_rate)
    }

    /// A prescription from a list of cells, checked as an upload would be, every rate at
    /// most `max_rate` (`f64::INFINITY` for no ceiling): a problem names its cell as
    /// `cells[i]` by its place in the list, with no line.
    pub fn from_cells(
        grid: &FieldGrid,
        unit: &str,
        default_rate: f64,
        cells: impl IntoIterator<Item = (CellIndex, f64)>,
        max_rate: f64,
    ) -> Result<Prescription, BadLines> {
        let mut builder = Builder::new(grid, builder::Source::List, max_rate);
        builder.set_unit(None, unit);
        builder.set_default_rate(None, default_rate);
        for (index, (cell, rate)) in cells.into_iter().enumerate() {
            let at = Origin { index, line: None };
            if !builder.admit(at) {
                break;
            }
            builder.add(at, Some(cell.m.into()), Some(cell.n.into()), Some(rate));
        }
        builder.finish()
    }

    /// The grid this prescription was checked against.
    pub fn grid(&self) -> &FieldGrid {
        &self.grid
    }

    /// Whether this prescription was checked against exactly `grid`. When it was not (the
    /// field's cells were resized or renumbered), its rates may mean other places.
    pub fn fits(&self, grid: &FieldGrid) -> bool {
        self.grid == *grid
    }

    /// The unit of the rates (`kg/ha`).
    pub fn unit(&self) -> &str {
        &self.unit
    }

    /// The unit of product, the part of the unit before `/ha` or `/ac` (`kg`, `lb`).
    pub fn product_unit(&self) -> &str {
        self.unit
            .rsplit_once('/')
            .map_or(&self.unit, |(product, _)| product)
    }

    /// What the unit means in figures: its area and its product in kilograms or litres.
    pub fn rate_unit(&self) -> RateUnit {
        RateUnit::of(&self.unit)
    }

    /// The rate of cells the prescription leaves out.
    pub fn default_rate(&self) -> f64 {
        self.default_rate
    }

    /// The rate to apply in `cell`; `None` when the cell is not one of the field's.
    pub fn rate(&self, cell: CellIndex) -> Option<f64> {
        let offset = self.grid.cell_offset(cell)?;
        self.rates.get(offset).copied()
    }

    /// The cells given explicitly, in [`FieldGrid::cell_offset`] order.
    pub fn cells(&self) -> impl Iterator<Item = PrescribedCell> + '_ {
        self.grid
            .cells()
            .zip(self.rates.iter().zip(&self.given))
            .filter(|(_, (_, given))| **given)
            .map(|(cell, (rate, _))| PrescribedCell {
                m: cell.m,
                n: cell.n,
                rate: *rate,
            })
    }

    /// How many cells are given explicitly.
    pub fn explicit_cells(&self) -> usize {
        self.given.iter().filter(|given| **given).count()
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::{MAX, cell, grid};
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn left_out_cells_take_the_default_or_zero() {
        let g = grid(3, 2);
        let p = parse_json(
            &g,
            br#"{"default_rate":150,"cells":[{"m":2,"n":2,"rate":90}]}"#,
            MAX,
        )
        .expect("good");
        assert_eq!(p.unit(), DEFAULT_UNIT);
        assert_eq!(p.rate(cell(2, 2)), Some(90.0));
        assert_eq!(p.rate(cell(1, 1)), Some(150.0));
        assert_eq!(p.rate(cell(3, 2)), Some(150.0));
        // Outside the field there is no rate at all, not the default.
        assert_eq!(p.rate(cell(4, 1)), None);
        assert_eq!(p.rate(cell(0, 1)), None);

        let p = parse_json(&g, br#"{"cells":[{"m":2,"n":2,"rate":90}]}"#, MAX).expect("good");
        assert_eq!(p.default_rate(), 0.0);
        assert_eq!(p.rate(cell(1, 1)), Some(0.0));
        let p = parse_csv(&g, b"m,n,rate\n2,2,90\n", "kg/ha", 0.0, MAX).expect("good");
        assert_eq!(p.rate(cell(1, 2)), Some(0.0));
    }

    #[test]
    fn nothing_partial_is_returned_on_error() {
        // The parsers answer `Result<Prescription, BadLines>`: on any problem there is no
        // prescription to store, however many lines were good. This only shows it.
        let g = grid(3, 2);
        let result = parse_csv(&g, b"m,n,rate\n1,1,5\n1,2,5\n2,1,bad\n", "kg/ha", 0.0, MAX);
        assert!(
            matches!(result, Err(BadLines(ref p)) if p.len() == 1),
            "{result:?}"
        );
    }

    #[test]
    fn a_list_in_code_is_checked_like_an_upload() {
        let g = grid(3, 2);
        let BadLines(problems) = Prescription::from_cells(
            &g,
            "kg/ha",
            f64::NAN,
            [
                (cell(1, 1), 1.0),
                (cell(1, 1), 2.0),
                (cell(5, 1), 1.0),
                (cell(2, 2), f64::INFINITY),
            ],
            MAX,
        )
        .expect_err("bad");
        let got: Vec<_> = problems
            .iter()
            .map(|p| (p.line, p.field.clone(), p.message.clone()))
            .collect();
        assert_eq!(got.len(), 4, "{got:#?}");
        assert_eq!(got[0].1.as_deref(), Some("default_rate"));
        assert_eq!(got[1].1.as_deref(), Some("cells[1]"));
        assert!(
            got[1].2.ends_with("first given at cells[0]"),
            "{}",
            got[1].2
        );
        assert_eq!(got[2].1.as_deref(), Some("cells[2].m"));
        assert_eq!(got[3].1.as_deref(), Some("cells[3].rate"));
        assert!(got.iter().all(|p| p.0.is_none()));
    }

    #[test]
    fn a_prescription_fits_only_its_own_grid() {
        let p = Prescription::uniform(&grid(3, 2), "kg/ha", 1.0, MAX).expect("good");
        assert!(p.fits(&grid(3, 2)));
        assert!(!p.fits(&grid(2, 3)));
        assert_eq!(p.grid(), &grid(3, 2));
    }

    /// A grid and a valid cell list for it, in random order, every cell given at most once.
    fn cell_sets() -> impl Strategy<Value = (FieldGrid, Vec<(CellIndex, f64)>, f64)> {
        (1u32..7, 1u32..7).prop_flat_map(|(along, across)| {
            let g = grid(along, across);
            let rate = prop_oneof![
                Just(0.0),
                0.0f64..1e6,
                (0u32..5000).prop_map(f64::from),
                1e-300f64..1e300
            ];
            let slots = prop::collection::vec(prop::option::of(rate), g.cell_count());
            (Just(g), slots, 0.0f64..500.0).prop_flat_map(|(g, slots, default_rate)| {
                let cells: Vec<_> = g
                    .cells()
                    .zip(slots)
                    .filter_map(|(c, rate)| rate.map(|r| (c, r)))
                    .collect();
                (Just(g), Just(cells).prop_shuffle(), Just(default_rate))
            })
        })
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
            let g = grid(3, 2);
            let _ = parse_csv(&g, &bytes, "kg/ha", 0.0, MAX);
            let _ = parse_json(&g, &bytes, MAX);
        }

        #[test]
        fn random_near_miss_text_never_panics(text in r#"[mnrate0-9,.\-eE\n\r "{}\[\]:\\a-z]{0,200}"#) {
            let g = grid(3, 2);
            let _ = parse_csv(&g, text.as_bytes(), "kg/ha", 0.0, MAX);
            let _ = parse_json(&g, text.as_bytes(), MAX);
        }

        #[test]
        fn valid_cell_sets_round_trip_through_csv_and_json((g, cells, default_rate) in cell_sets()) {
            // Under the default ceiling a set is good exactly when none of its rates is
            // above it.
            let capped = Prescription::from_cells(&g, "kg/ha", default_rate, cells.iter().copied(), MAX);
            let too_high = cells.iter().filter(|&&(_, rate)| rate > MAX).count();
            match &capped {
                Ok(_) => prop_assert_eq!(too_high, 0),
                Err(BadLines(problems)) => {
                    prop_assert_eq!(problems.len(), too_high);
                    prop_assert!(problems.iter().all(|p| p.message.starts_with("must be at most 5000 per ha")));
                }
            }
            // Without a ceiling every finite, non-negative rate is good, and survives a
            // GET and a PUT in either format.
            let p = Prescription::from_cells(&g, "kg/ha", default_rate, cells.iter().copied(), f64::INFINITY);
            let p = p.expect("a valid set");
            prop_assert_eq!(p.explicit_cells(), cells.len());
            for &(c, rate) in &cells {
                prop_assert_eq!(p.rate(c), Some(rate));
            }
            let json = serde_json::to_vec(&p).expect("serialises");
            prop_assert_eq!(parse_json(&g, &json, f64::INFINITY), Ok(p.clone()));
            let from_csv = parse_csv(&g, p.to_csv().as_bytes(), "kg/ha", default_rate, f64::INFINITY);
            if cells.is_empty() {
                prop_assert!(from_csv.is_err(), "a CSV of only a header is rejected");
            } else {
                prop_assert_eq!(from_csv, Ok(p));
            }
        }
    }
}
