//! What a job is computed with, as it is stored with the job and sent to a bridge.

use super::{Accuracy, JobConfig, Metering};
use crate::correction::Correction;
use crate::grid::{FieldGrid, GridSpec, Origin};
use crate::odometry::{Implement, ImplementSpec};
use crate::prescription::Prescription;
use crate::units::Direction;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// What a job is computed with, frozen when it is created (or recomputed), so that later
/// changes to the field or implement never change its record. The prescription is the
/// version the job names. The server stores it with the job and sends it to a
/// protocol-2 bridge, which builds the same [`JobConfig`] from it with
/// [`JobSetup::config`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobSetup {
    /// The field's grid.
    pub grid: GridSpec,
    /// Where it is on Earth.
    pub origin: Option<Origin>,
    /// The implement.
    pub implement: ImplementSpec,
    /// The coefficient `u` of each sensor (equation 4).
    pub coefficients: BTreeMap<String, f64>,
    /// The first pass's direction.
    pub start_direction: Direction,
    /// The field's reference marks when the job started (none for jobs from before).
    #[serde(default)]
    pub marks_m: Vec<f64>,
    /// The field's row length when given.
    #[serde(default)]
    pub row_length_m: Option<f64>,
    /// The calibration's residual error per metre of the primary sensor (0: unknown).
    #[serde(default)]
    pub residual_per_m: f64,
    /// Product per meter pulse from the implement's catch tests when the job started
    /// (none: no meter, no test, or a job from before).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kg_per_pulse: Option<f64>,
    /// The off-rate fraction the job warns beyond.
    #[serde(default = "default_off_rate")]
    pub off_rate: f64,
}

fn default_off_rate() -> f64 {
    super::DEFAULT_OFF_RATE
}

/// Why a setup does not make a job.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SetupError {
    /// The grid does not check out.
    #[error("job grid: {0}")]
    Grid(String),
    /// The implement does not check out.
    #[error("job implement: {0}")]
    Implement(String),
    /// The prescription is for another grid.
    #[error("the job's prescription does not fit its grid")]
    Prescription,
}

impl JobSetup {
    /// The checked grid.
    pub fn field_grid(&self) -> Result<FieldGrid, SetupError> {
        FieldGrid::new(self.grid).map_err(|e| SetupError::Grid(e.to_string()))
    }

    /// The checked configuration of the job, with its prescription and the highest rate
    /// it meters.
    pub fn config(
        &self,
        prescription: &Arc<Prescription>,
        max_rate: f64,
    ) -> Result<JobConfig, SetupError> {
        let grid = self.field_grid()?;
        let implement =
            Implement::new(&self.implement).map_err(|e| SetupError::Implement(e.to_string()))?;
        let has_meter = implement.has_meter();
        if !prescription.fits(&grid) {
            return Err(SetupError::Prescription);
        }
        let corrections = implement
            .sensors()
            .iter()
            .map(|s| {
                Correction::Coefficient(self.coefficients.get(&s.name).copied().unwrap_or(0.0))
            })
            .collect();
        Ok(JobConfig {
            grid,
            implement,
            prescription: prescription.clone(),
            corrections,
            start_direction: self.start_direction,
            max_rate,
            metering: Metering {
                kg_per_pulse: self.kg_per_pulse.filter(|_| has_meter),
                off_rate: self.off_rate,
            },
            accuracy: Accuracy {
                marks_m: self.marks_m.clone(),
                row_length_m: self.row_length_m,
                residual_per_m: self.residual_per_m,
                without_look_ahead: false,
                without_profile: false,
            },
        })
    }
}
