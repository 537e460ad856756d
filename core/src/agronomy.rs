//! What a job did against what it was told: the agronomic summary of an as-applied record.
//!
//! Each cell's prescribed rate beside the rate it got (product over the area worked in
//! it), the totals for the field, the coverage, and the cells that were due product and
//! got none. Arithmetic on a prescription and the job's stays: no I/O.

use crate::job::Stay;
use crate::prescription::Prescription;
use crate::units::CellIndex;
use serde::Serialize;

/// One cell worked: what it was due and what it got.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CellOutcome {
    /// The cell.
    pub m: u32,
    /// The cell.
    pub n: u32,
    /// Its prescribed rate, in the prescription's unit.
    pub prescribed_rate: f64,
    /// The area of it worked, hectares (more than the cell's when passes overlap).
    pub worked_ha: f64,
    /// The product put on it, in the product unit.
    pub applied: f64,
    /// `applied / worked_ha`: the rate it got.
    pub applied_rate: f64,
    /// The product the meter measured on it, where its stays were measured.
    pub measured: Option<f64>,
    /// `measured / worked_ha`.
    pub measured_rate: Option<f64>,
}

/// A job's record judged against its prescription.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Agronomy {
    /// The rates' unit (`kg/ha`).
    pub unit: String,
    /// The product's unit (`kg`).
    pub product_unit: String,
    /// Cells in the field.
    pub cells: usize,
    /// Cells worked at least once.
    pub cells_worked: usize,
    /// Cells due product (a rate above 0) that were never worked, in (m, n) order.
    pub missed: Vec<CellIndex>,
    /// The field's area, hectares.
    pub field_ha: f64,
    /// The area worked, hectares (overlaps counted twice).
    pub worked_ha: f64,
    /// Product the prescription asks for on the whole field.
    pub prescribed_field: f64,
    /// Product the prescription asks for on the area that was worked.
    pub prescribed_worked: f64,
    /// Product applied.
    pub applied: f64,
    /// Product the meter measured, when the job's stays were measured (docs/method.md
    /// section 11).
    pub measured: Option<f64>,
    /// Every cell worked, in (m, n) order.
    pub worked: Vec<CellOutcome>,
    /// The stays whose rate was not the job's command for their place (the controller
    /// had another: the last it was given), how many, their area and their product.
    pub not_commanded: (usize, f64, f64),
}

impl Agronomy {
    /// The summary of `stays` (a job's as-applied record) against `prescription`. A stay
    /// in a cell the prescription does not know (a field resized since) is counted in the
    /// totals but has no cell of its own.
    pub fn of(prescription: &Prescription, stays: &[Stay]) -> Agronomy {
        let grid = prescription.grid();
        let unit = prescription.rate_unit();
        let mut by_cell: Vec<Option<(f64, f64, Option<f64>)>> = vec![None; grid.cell_count()];
        let mut measured: Option<f64> = None;
        let mut prescribed_worked = 0.0;
        let (mut worked_ha, mut applied) = (0.0, 0.0);
        let mut not_commanded = (0, 0.0, 0.0);
        for s in stays {
            worked_ha += s.area_ha;
            applied += s.amount_kg;
            if let Some(kg) = s.measured_kg {
                *measured.get_or_insert(0.0) += kg;
            }
            if !s.commanded {
                not_commanded.0 += 1;
                not_commanded.1 += s.area_ha;
                not_commanded.2 += s.amount_kg;
            }
            let cell = CellIndex { m: s.m, n: s.n };
            if let (Some(offset), Some(rate)) = (grid.cell_offset(cell), prescription.rate(cell)) {
                prescribed_worked += unit.amount(rate, s.area_ha);
                let entry = by_cell[offset].get_or_insert((0.0, 0.0, None));
                entry.0 += s.area_ha;
                entry.1 += s.amount_kg;
                if let Some(kg) = s.measured_kg {
                    *entry.2.get_or_insert(0.0) += kg;
                }
            }
        }
        let mut worked = Vec::new();
        let mut missed = Vec::new();
        for (cell, got) in grid.cells().zip(&by_cell) {
            let rate = prescription.rate(cell).unwrap_or(0.0);
            match got {
                Some((ha, amount, measured)) => worked.push(CellOutcome {
                    m: cell.m,
                    n: cell.n,
                    prescribed_rate: rate,
                    worked_ha: *ha,
                    applied: *amount,
                    applied_rate: if *ha > 0.0 {
                        unit.rate_of(*amount, *ha)
                    } else {
                        0.0
                    },
                    measured: *measured,
                    measured_rate: measured
                        .filter(|_| *ha > 0.0)
                        .map(|amount| unit.rate_of(amount, *ha)),
                }),
                None if rate > 0.0 => missed.push(cell),
                None => {}
            }
        }
        let summary = prescription.summary();
        Agronomy {
            unit: prescription.unit().to_string(),
            product_unit: prescription.product_unit().to_string(),
            cells: grid.cell_count(),
            cells_worked: worked.len(),
            missed,
            field_ha: grid.area_ha(),
            worked_ha,
            prescribed_field: summary.total_product,
            prescribed_worked,
            applied,
            measured,
            worked,
            not_commanded,
        }
    }

    /// The share of the field's area worked (above 1 when passes overlapped).
    pub fn coverage(&self) -> f64 {
        if self.field_ha > 0.0 {
            self.worked_ha / self.field_ha
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{FieldGrid, GridSpec};

    fn stay(m: u32, n: u32, area_ha: f64, rate: f64) -> Stay {
        Stay {
            pass: n - 1,
            m,
            n,
            from_m: 0.0,
            to_m: 40.0,
            area_ha,
            rate,
            amount_kg: area_ha * rate,
            section: None,
            commanded: true,
            measured_kg: None,
            measured_rate: None,
            placed_from_m: None,
            placed_to_m: None,
        }
    }

    #[test]
    fn cells_worked_missed_and_the_totals_add_up() {
        let grid = FieldGrid::new(GridSpec {
            cell_length_m: 40.0,
            cell_width_m: 20.0,
            lean_deg: 0.0,
            cells_along: 2,
            cells_across: 2,
        })
        .expect("grid");
        // (1,1) 180, (2,2) 0, the rest 150: a cell area of 0.08 ha.
        let p = crate::prescription::parse_json(
            &grid,
            br#"{"unit":"kg/ha","default_rate":150,"cells":[{"m":1,"n":1,"rate":180},{"m":2,"n":2,"rate":0}]}"#,
            1000.0,
        )
        .expect("prescription");
        // (1,1) worked twice over half its area each time, at 170; (1,2) whole at 150.
        let stays = [
            stay(1, 1, 0.04, 170.0),
            stay(1, 1, 0.04, 170.0),
            stay(1, 2, 0.08, 150.0),
        ];
        let a = Agronomy::of(&p, &stays);
        assert_eq!(a.cells, 4);
        assert_eq!(a.cells_worked, 2);
        // (2,1) was due 150 and got nothing; (2,2) was due nothing.
        assert_eq!(a.missed, [CellIndex { m: 2, n: 1 }]);
        assert!((a.worked_ha - 0.16).abs() < 1e-12);
        assert!((a.applied - (0.08 * 170.0 + 0.08 * 150.0)).abs() < 1e-9);
        assert!((a.prescribed_worked - (0.08 * 180.0 + 0.08 * 150.0)).abs() < 1e-9);
        assert!((a.prescribed_field - 0.08 * (180.0 + 150.0 + 150.0)).abs() < 1e-9);
        assert!((a.coverage() - 0.5).abs() < 1e-12);
        assert_eq!(a.worked[0].m, 1);
        assert!((a.worked[0].applied_rate - 170.0).abs() < 1e-9);
        assert!((a.worked[0].prescribed_rate - 180.0).abs() < 1e-12);
        assert_eq!((a.worked[1].m, a.worked[1].n), (1, 2));
        // Nothing worked: everything due is missed.
        let none = Agronomy::of(&p, &[]);
        assert_eq!(none.missed.len(), 3);
        assert_eq!(none.coverage(), 0.0);
    }
}
