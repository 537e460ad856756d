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
    /// The unit of `total_product`: the part of `unit` before `/ha` (`kg`).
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
            total_product: sum * cell_area_ha,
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
}
