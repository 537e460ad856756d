//! The wheelgrid localisation method, free of I/O.
//!
//! A fertilizer applicator without GPS finds its grid cell by counting wheel pulses:
//! pulses become a distance ([`odometry`]), the distance is corrected for wheel slip
//! ([`correction`], measured by a run past marker poles in [`calibration`]), the distance
//! along the pass and the pass count become a cell ([`grid`]), and the cell's prescribed
//! rate ([`prescription`]) goes to the rate controller. A [`job`] is the state machine that
//! ties these together: it is fed samples and keys in order and answers what changed.
//!
//! Nothing here touches a clock, a socket, a file or a global random generator: time
//! arrives on the inputs as `t_ms`, randomness as a seed ([`simulate`]). The same inputs
//! always give the same outputs, which is what lets a job be recomputed from its log.
//! The bridge wire protocol lives in [`wire`], converted to these types at the edge; what
//! a bridge that runs its job itself is sent, and how it reads its own stream, in [`edge`].
//! The limits every input respects (docs/api.md) are the constants of [`limits`].
#![warn(missing_docs)]

pub mod agronomy;
pub mod archive;
pub mod as_applied;
pub mod calibration;
pub mod calibration_live;
pub mod cancel;
pub mod correction;
pub mod edge;
pub mod grid;
pub mod job;
pub mod limits;
pub mod numeric;
pub mod nutrients;
pub mod odometry;
pub mod prescription;
// GeoJSON prescriptions live in `prescription::geojson`; their old path keeps working.
pub use prescription::geojson as prescription_geojson;
pub mod simulate;
pub mod taskdata;
pub mod units;
pub mod validate;
pub mod wire;
