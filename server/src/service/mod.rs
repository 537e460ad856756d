//! What the API, the pages and the command line share: the rules and steps behind jobs,
//! calibrations, users and sessions, prescriptions and exports. `api/` and `pages/` are
//! adapters around it: they extract a request, call in here (or `db::`, or the live
//! side's `Hub`), and answer.
//! SQL stays in `db/`, the method in `wheelgrid-core`.

pub(crate) mod calibrations;
pub(crate) mod exports;
pub(crate) mod fields;
pub(crate) mod job_view;
pub(crate) mod jobs;
pub(crate) mod metering;
pub(crate) mod notes;
pub(crate) mod prescriptions;
pub(crate) mod products;
pub(crate) mod records;
pub(crate) mod seal;
pub(crate) mod users;

use crate::db::{self, Named};
use crate::error::AppResult;
use crate::state::AppState;
use wheelgrid_core::validate::{self, Checker};

/// The longest name of a field, implement, device, token, calibration or job.
pub(crate) const MAX_NAME_CHARS: usize = 100;

/// Checks a name field (trimmed, 1 to [`MAX_NAME_CHARS`] characters, none of them a
/// control or text-direction character).
pub(crate) fn check_name(c: &mut Checker, field: &str, name: &str) {
    let n = name.trim().chars().count();
    if n == 0 || n > MAX_NAME_CHARS {
        c.problem(field, format!("must be 1 to {MAX_NAME_CHARS} characters"));
    } else if let Some(hidden) = validate::hidden_char(name) {
        c.problem(field, validate::hidden_char_problem(hidden));
    }
}

/// Checks that no other row of `table` (than `except`) has the name a farmer will tell
/// this one apart by, as a problem of the field `name`.
pub(crate) async fn check_unique_name(
    state: &AppState,
    c: &mut Checker,
    table: Named,
    name: &str,
    except: Option<i64>,
) -> AppResult<()> {
    // The write pool: a row just added by another request is seen.
    if !name.trim().is_empty() && db::name_taken(&state.db.write, table, name, except).await? {
        let what = match table {
            Named::Fields => "field",
            Named::Implements => "implement",
            Named::Devices => "device",
            Named::Calibrations => "calibration setup",
            Named::Products => "product",
        };
        c.conflict(
            "name",
            format!(
                "another {what} is already called “{}”: give this one a name that tells them apart",
                name.trim()
            ),
        );
    }
    Ok(())
}
