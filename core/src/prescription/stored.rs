//! The compact form a prescription is stored in, and reading a stored prescription back:
//! either that form or the upload form that earlier versions stored.

use super::Prescription;
use super::json::parse_json;
use super::problems::unit_problem;
use crate::grid::FieldGrid;
use crate::validate::BadLines;
use serde::Serialize;

/// The compact form a prescription is stored in (`Prescription::to_stored`): every
/// cell's rate in [`FieldGrid::cell_offset`] order as runs of equal rates, `null` for
/// cells left to the default. A zone map of a million cells is a few thousand runs
/// (kilobytes) where the upload form lists every cell (megabytes); writing it holds the
/// database's write lock, which the bridges' log needs too, for that much less.
#[derive(Serialize, serde::Deserialize)]
struct Stored {
    format: String,
    unit: String,
    default_rate: f64,
    runs: Vec<(usize, Option<f64>)>,
}

/// The value of [`Stored::format`].
const STORED_FORMAT: &str = "runs";

impl Prescription {
    /// The compact stored form: runs of equal rates over every cell, in
    /// [`FieldGrid::cell_offset`] order. [`Prescription::from_stored`] reads it back.
    pub fn to_stored(&self) -> String {
        let mut runs: Vec<(usize, Option<f64>)> = Vec::new();
        for (rate, given) in self.rates.iter().zip(&self.given) {
            let this = given.then_some(*rate);
            match runs.last_mut() {
                Some((count, last)) if *last == this => *count += 1,
                _ => runs.push((1, this)),
            }
        }
        let stored = Stored {
            format: STORED_FORMAT.to_string(),
            unit: self.unit.clone(),
            default_rate: self.default_rate,
            runs,
        };
        serde_json::to_string(&stored).unwrap_or_default()
    }

    /// A stored prescription read back for `grid`: the compact form of
    /// [`Prescription::to_stored`], or the upload form (what earlier versions stored).
    /// It was checked when it was uploaded, so only its shape is checked here, with no
    /// rate ceiling (a job refuses a rate above its own as it meters).
    pub fn from_stored(grid: &FieldGrid, text: &[u8]) -> Result<Prescription, BadLines> {
        let stored: Stored = match serde_json::from_slice(text) {
            Ok(stored) => stored,
            Err(_) => return parse_json(grid, text, f64::INFINITY),
        };
        let bad = |message: String| Err(BadLines::whole_file(message));
        if stored.format != STORED_FORMAT {
            return bad(format!(
                "a stored prescription of format '{}'",
                stored.format
            ));
        }
        if let Some(message) = unit_problem(&stored.unit) {
            return bad(format!("unit: {message}"));
        }
        if !stored.default_rate.is_finite() || stored.default_rate < 0.0 {
            return bad(format!("default_rate: {}", stored.default_rate));
        }
        let cells = grid.cell_count();
        let total = stored
            .runs
            .iter()
            .fold(0usize, |sum, (count, _)| sum.saturating_add(*count));
        if total != cells {
            return bad(format!(
                "the stored runs cover {total} cells; the field has {cells}"
            ));
        }
        let mut rates = Vec::with_capacity(cells);
        let mut given = Vec::with_capacity(cells);
        for (count, rate) in stored.runs {
            if let Some(r) = rate
                && (!r.is_finite() || r < 0.0)
            {
                return bad(format!("a stored rate of {r}"));
            }
            rates.extend(std::iter::repeat_n(
                rate.unwrap_or(stored.default_rate),
                count,
            ));
            given.extend(std::iter::repeat_n(rate.is_some(), count));
        }
        Ok(Prescription {
            grid: grid.clone(),
            unit: stored.unit,
            default_rate: stored.default_rate,
            rates,
            given,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::GridSpec;

    fn grid(along: u32, across: u32) -> FieldGrid {
        FieldGrid::new(GridSpec {
            cell_length_m: 10.0,
            cell_width_m: 3.6,
            lean_deg: 0.0,
            cells_along: along,
            cells_across: across,
        })
        .expect("grid")
    }

    #[test]
    fn the_stored_form_reads_back_the_same_and_a_zone_map_is_small() {
        let g = grid(1000, 1000);
        // A disc of 180 in a default of 150, as a polygon upload gives.
        let cells = g.cells().filter_map(|c| {
            let (dm, dn) = (f64::from(c.m) - 500.0, f64::from(c.n) - 500.0);
            (dm * dm + dn * dn < 400.0 * 400.0).then_some((c, 180.0))
        });
        let p = Prescription::from_cells(&g, "kg/ha", 150.0, cells, f64::INFINITY).expect("valid");
        let stored = p.to_stored();
        assert!(stored.len() < 40_000, "{} bytes", stored.len());
        let upload_form = serde_json::to_string(&p).expect("json");
        assert!(
            upload_form.len() > 10_000_000,
            "{} bytes",
            upload_form.len()
        );
        assert_eq!(
            Prescription::from_stored(&g, stored.as_bytes()).expect("reads"),
            p
        );
    }

    #[test]
    fn the_upload_form_of_earlier_versions_is_read_too() {
        let g = grid(7, 2);
        let text = br#"{"unit":"kg/ha","default_rate":90,"cells":[{"m":2,"n":1,"rate":180}]}"#;
        let p = Prescription::from_stored(&g, text).expect("reads");
        assert_eq!(p, parse_json(&g, text, f64::INFINITY).expect("parses"));
        assert_eq!(
            Prescription::from_stored(&g, p.to_stored().as_bytes()).expect("reads"),
            p
        );
    }

    #[test]
    fn a_stored_form_that_does_not_fit_the_grid_is_refused() {
        let p = Prescription::uniform(&grid(7, 2), "kg/ha", 150.0, f64::INFINITY).expect("valid");
        let err = Prescription::from_stored(&grid(7, 3), p.to_stored().as_bytes())
            .expect_err("14 cells are not 21");
        assert!(err.to_string().contains("14 cells"), "{err}");
    }
}
