//! The figures of a whole prescription that a good upload answers: cell counts, the
//! lowest, highest and mean rate, and the product the field needs.

use super::Prescription;
use serde::Serialize;

/// What a good upload answers: the figures an operator checks before driving out.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
#[cfg_attr(feature = "schema", schemars(rename = "PrescriptionSummary"))]
pub struct Summary {
    /// Number of cells in the field.
    pub cells: usize,
    /// Number of cells the prescription gives a rate for; the others take the default.
    pub explicit_cells: usize,
    /// Lowest rate of any cell, defaults included.
    pub min_rate: f64,
    /// Highest rate of any cell, defaults included.
    pub max_rate: f64,
    /// Mean rate over every cell of the field, defaults included.
    pub mean_rate: f64,
    /// Product needed for the whole field, in `product_unit`: the sum over cells of rate
    /// times cell area.
    pub total_product: f64,
    /// The unit of `total_product`: the part of `unit` before `/ha` or `/ac` (`kg`, `lb`).
    pub product_unit: String,
    /// The unit of the rates (`kg/ha`).
    pub unit: String,
    /// The rate of cells the prescription leaves out.
    pub default_rate: f64,
    /// Area of the field, hectares.
    pub area_ha: f64,
}

impl Prescription {
    /// The figures of the whole field: counts, lowest, highest and mean rate, and the
    /// product needed.
    pub fn summary(&self) -> Summary {
        let cells = self.rates.len();
        let sum: f64 = self.rates.iter().sum();
        let cell_area_ha = self.grid.cell_area_ha();
        Summary {
            cells,
            explicit_cells: self.explicit_cells(),
            min_rate: self.rates.iter().copied().fold(f64::INFINITY, f64::min),
            max_rate: self.rates.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            // A field has at least one cell, so this never divides by zero.
            mean_rate: sum / cells as f64,
            // Every cell has the same area, so the total is the sum of rates times it.
            total_product: self.rate_unit().amount(sum, cell_area_ha),
            product_unit: self.product_unit().to_string(),
            unit: self.unit.clone(),
            default_rate: self.default_rate,
            area_ha: self.grid.area_ha(),
        }
    }

    /// Every cell's rate as runs of equal rates, `(count, rate)`, row-major by `m` then
    /// `n` as the pages' scripts read them: a zone map of a million cells is a few runs,
    /// not a million numbers.
    pub fn rate_runs(&self) -> Vec<(usize, f64)> {
        let mut runs: Vec<(usize, f64)> = Vec::new();
        for cell in self.grid.cells() {
            let rate = self.rate(cell).unwrap_or(0.0);
            match runs.last_mut() {
                Some((count, last)) if *last == rate => *count += 1,
                _ => runs.push((1, rate)),
            }
        }
        runs
    }
}

/// A figure for every cell in few bytes, for drawing a field: the distinct figures once,
/// and each cell as an index into them. A zone map of a million cells is a handful of
/// runs; a map with a rate for every cell is one byte a cell (two past 256 distinct
/// rates), where the JSON upload form is some fifteen. What the pages draw the
/// prescription from, and the as-applied record cell by cell.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub struct RateRaster {
    /// Mmax: the rows of cells along the passes.
    pub cells_along: u32,
    /// Nmax: the columns of cells across the field.
    pub cells_across: u32,
    /// The unit of the figures (`kg/ha`).
    pub unit: String,
    /// The distinct figures, lowest first; `null` last, for cells without one.
    pub values: Vec<Option<f64>>,
    /// Runs of cells with the same figure, row-major by `m` then `n`: `(count, index into
    /// values)`. Given instead of `index` when it is the shorter.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub runs: Option<Vec<(usize, u32)>>,
    /// Each cell's index into `values`, row-major by `m` then `n`, `bytes` bytes each,
    /// little-endian, in base64. Given when `runs` is not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub index: Option<String>,
    /// The bytes of each index in `index`: 1, 2 or 4.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bytes: Option<u8>,
}

/// Bytes of JSON a run takes, about: `[1234,56],`.
const RUN_BYTES: usize = 10;

impl RateRaster {
    /// The raster of `cells` (row-major by `m` then `n`, `cells_along * cells_across` of
    /// them); a NaN is a cell without a figure.
    pub fn of(cells_along: u32, cells_across: u32, unit: &str, cells: &[f64]) -> RateRaster {
        use base64::Engine as _;
        let mut values = cells.to_vec();
        values.sort_by(f64::total_cmp);
        values.dedup_by(|a, b| a.total_cmp(b).is_eq() || (a.is_nan() && b.is_nan()));
        let index_of = |x: &f64| {
            if x.is_nan() {
                values.len() as u32 - 1
            } else {
                values
                    .binary_search_by(|v| v.total_cmp(x))
                    .unwrap_or_default() as u32
            }
        };
        let mut runs: Vec<(usize, u32)> = Vec::new();
        for x in cells {
            let i = index_of(x);
            match runs.last_mut() {
                Some((count, last)) if *last == i => *count += 1,
                _ => runs.push((1, i)),
            }
        }
        let bytes: u8 = match values.len() {
            0..=256 => 1,
            257..=65_536 => 2,
            _ => 4,
        };
        let index_len = cells.len() * usize::from(bytes) * 4 / 3;
        let (runs, index) = if runs.len() * RUN_BYTES <= index_len {
            (Some(runs), None)
        } else {
            let mut packed = Vec::with_capacity(cells.len() * usize::from(bytes));
            for x in cells {
                packed.extend_from_slice(&index_of(x).to_le_bytes()[..usize::from(bytes)]);
            }
            (
                None,
                Some(base64::engine::general_purpose::STANDARD.encode(packed)),
            )
        };
        RateRaster {
            cells_along,
            cells_across,
            unit: unit.to_string(),
            values: values
                .into_iter()
                .map(|v| (!v.is_nan()).then_some(v))
                .collect(),
            bytes: index.as_ref().map(|_| bytes),
            runs,
            index,
        }
    }
}

impl Prescription {
    /// Every cell's rate as a [`RateRaster`].
    pub fn raster(&self) -> RateRaster {
        let spec = self.grid.spec();
        RateRaster::of(spec.cells_along, spec.cells_across, &self.unit, &self.rates)
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{MAX, grid};
    use super::super::parse_csv;
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
    }

    #[test]
    fn summary_adds_up_by_hand() {
        // 2 along by 3 across, 40 m x 20 m cells: 0.08 ha each, 0.48 ha in all. Rates
        // 180, 100, 100 / 100, 100, 60 sum to 640 kg/ha; times 0.08 ha that is 51.2 kg.
        let g = grid(2, 3);
        let p = parse_csv(&g, b"m,n,rate\n1,1,180\n2,3,60\n", "kg/ha", 100.0, MAX).expect("good");
        let s = p.summary();
        assert_eq!(s.cells, 6);
        assert_eq!(s.explicit_cells, 2);
        assert_eq!(s.min_rate, 60.0);
        assert_eq!(s.max_rate, 180.0);
        assert!(close(s.mean_rate, 640.0 / 6.0), "{}", s.mean_rate);
        assert!(close(s.total_product, 51.2), "{}", s.total_product);
        assert!(close(s.area_ha, 0.48), "{}", s.area_ha);
        assert_eq!(s.product_unit, "kg");
        assert_eq!(s.unit, "kg/ha");
        assert_eq!(s.default_rate, 100.0);

        // Litres per hectare total in litres; a uniform field is all default.
        let p = Prescription::uniform(&g, "L/ha", 50.0, MAX).expect("good");
        let s = p.summary();
        assert_eq!((s.min_rate, s.max_rate, s.explicit_cells), (50.0, 50.0, 0));
        assert!(close(s.total_product, 24.0));
        assert_eq!(s.product_unit, "L");
    }

    /// Every cell's rate back from a raster, as the pages' script reads it.
    fn unpacked(r: &RateRaster) -> Vec<f64> {
        use base64::Engine as _;
        match (&r.runs, &r.index, r.bytes) {
            (Some(runs), None, None) => runs
                .iter()
                .flat_map(|&(count, i)| {
                    std::iter::repeat_n(r.values[i as usize].unwrap_or(f64::NAN), count)
                })
                .collect(),
            (None, Some(index), Some(bytes)) => {
                let packed = base64::engine::general_purpose::STANDARD
                    .decode(index)
                    .expect("base64");
                packed
                    .chunks(usize::from(bytes))
                    .map(|b| {
                        let mut le = [0u8; 4];
                        le[..b.len()].copy_from_slice(b);
                        r.values[u32::from_le_bytes(le) as usize].unwrap_or(f64::NAN)
                    })
                    .collect()
            }
            other => panic!("runs or index, not {other:?}"),
        }
    }

    #[test]
    fn a_raster_gives_every_cells_rate_in_few_bytes() {
        // Six cells: one byte each is shorter than three runs.
        let g = grid(2, 3);
        let p = parse_csv(&g, b"m,n,rate\n1,1,180\n2,3,60\n", "kg/ha", 100.0, MAX).expect("good");
        let r = p.raster();
        assert_eq!(
            (r.cells_along, r.cells_across, r.unit.as_str()),
            (2, 3, "kg/ha")
        );
        assert_eq!(r.values, [Some(60.0), Some(100.0), Some(180.0)]);
        assert_eq!(r.bytes, Some(1));
        assert_eq!(unpacked(&r), [180.0, 100.0, 100.0, 100.0, 100.0, 60.0]);

        // A zone map of 40,000 cells: two zones are a few runs.
        let g = grid(200, 200);
        let mut csv = String::from("m,n,rate\n");
        for m in 1..=100 {
            for n in 1..=200 {
                csv.push_str(&format!("{m},{n},120.5\n"));
            }
        }
        let p = parse_csv(&g, csv.as_bytes(), "kg/ha", 80.0, MAX).expect("good");
        let r = p.raster();
        assert_eq!(r.runs, Some(vec![(20_000, 1), (20_000, 0)]));
        assert_eq!((r.index, r.bytes), (None, None));

        // 300 distinct rates, one a cell: two bytes a cell, every rate exact.
        let g = grid(10, 30);
        let mut csv = String::from("m,n,rate\n");
        for m in 1..=10 {
            for n in 1..=30 {
                csv.push_str(&format!("{m},{n},{}\n", 0.1 * f64::from(m * 30 + n)));
            }
        }
        let p = parse_csv(&g, csv.as_bytes(), "kg/ha", 0.0, MAX).expect("good");
        let r = p.raster();
        assert_eq!(r.bytes, Some(2));
        let expected: Vec<f64> = (1..=10u32)
            .flat_map(|m| (1..=30u32).map(move |n| 0.1 * f64::from(m * 30 + n)))
            .collect();
        assert_eq!(unpacked(&r), expected);

        // Cells without a figure are null, listed last.
        let r = RateRaster::of(1, 4, "", &[f64::NAN, 2.5, f64::NAN, 1.0]);
        assert_eq!(r.values, [Some(1.0), Some(2.5), None]);
        let back = unpacked(&r);
        assert!(back[0].is_nan() && back[2].is_nan());
        assert_eq!((back[1], back[3]), (2.5, 1.0));
    }
}
