//! Where a device's office work is done, chosen once at start: here, on a SQLite file
//! (one server serves every device); or, on a PostgreSQL database several servers share
//! (docs/deploy.md), on the server holding the device's lease, through the fleet. The
//! leases, the requests servers hand each other and the replicas of jobs served
//! elsewhere all live behind this seam; nothing outside `office/` and the wiring
//! (`state.rs`, `lib.rs`) names `Placement` or the fleet (below the seam, the log writer
//! takes and ends the leases through `db::fleet`).

use super::fleet::Fleet;
use super::{OfficeAnswer, OfficeOp};
use crate::db::{Db, jobs::JobRow};
use crate::error::AppResult;
use crate::service::job_view::JobView;
use crate::state::AppState;
use std::sync::Arc;
use wheelgrid_core::calibration::Run;
use wheelgrid_core::job::Stay;

/// Where office work is done. See the module documentation.
#[derive(Debug, Clone)]
pub(crate) enum Placement {
    /// Every device is served here.
    Here,
    /// Each device is served by the server holding its lease.
    Fleet(Arc<Fleet>),
}

impl Placement {
    /// The placement a server on `db` works with: the fleet on PostgreSQL (a serving
    /// process, opened with its claim), here on SQLite.
    pub(crate) async fn of(db: &Db) -> anyhow::Result<Placement> {
        Ok(match (db.postgres(), db.claim_pid().await?) {
            (Some(pool), Some(pid)) => Placement::Fleet(Fleet::new(pool.clone(), pid)),
            (Some(_), None) => anyhow::bail!("a server opens its database with Opening::Server"),
            (None, _) => Placement::Here,
        })
    }

    /// Whether this server takes up every running job and live run at start (on a
    /// shared database, each server takes a device's up as it leases it).
    pub(crate) fn serves_all(&self) -> bool {
        matches!(self, Placement::Here)
    }

    /// Starts listening to the other servers.
    pub(crate) fn start(&self, state: &AppState) {
        if let Placement::Fleet(fleet) = self {
            fleet.start(state);
        }
    }

    /// Stops listening to them (the server has stopped).
    pub(crate) fn stop(&self) {
        if let Placement::Fleet(fleet) = self {
            fleet.stop();
        }
    }

    /// Does office work where its device is served.
    pub(crate) async fn perform(&self, state: &AppState, op: OfficeOp) -> AppResult<OfficeAnswer> {
        match self {
            Placement::Here => op.perform(state).await,
            Placement::Fleet(fleet) => fleet.place(state, op).await,
        }
    }

    /// A device's bridge connected here: its lease comes here first.
    pub(crate) async fn bridge_arrives(&self, state: &AppState, device_id: i64) -> AppResult<()> {
        match self {
            Placement::Here => Ok(()),
            Placement::Fleet(fleet) => fleet.take(state, device_id, true).await.map(drop),
        }
    }

    /// Whether a running job not running here may be running on another server, and so
    /// is worth looking at again.
    pub(crate) fn elsewhere(&self) -> bool {
        matches!(self, Placement::Fleet(_))
    }

    /// The view of a running job served by another server, if there may be one.
    pub(crate) async fn running_view(
        &self,
        state: &AppState,
        row: &JobRow,
    ) -> AppResult<Option<JobView>> {
        match self {
            Placement::Here => Ok(None),
            Placement::Fleet(fleet) => fleet.running_view(state, row).await.map(Some),
        }
    }

    /// The as-applied record of a running job served by another server.
    pub(crate) async fn running_stays(
        &self,
        state: &AppState,
        row: &JobRow,
    ) -> AppResult<Option<Vec<Stay>>> {
        match self {
            Placement::Here => Ok(None),
            Placement::Fleet(fleet) => fleet.running_stays(state, row).await.map(Some),
        }
    }

    /// The run a calibration is recording live on another server: its device and the
    /// run so far, read back from the log.
    pub(crate) async fn live_run(
        &self,
        state: &AppState,
        calibration_id: i64,
    ) -> AppResult<Option<(i64, Run)>> {
        match self {
            Placement::Here => Ok(None),
            Placement::Fleet(_) => {
                crate::service::calibrations::replayed_run(state, calibration_id).await
            }
        }
    }
}
