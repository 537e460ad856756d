//! The wheelgrid sensor bridge: reads wheel-pulse counters and the driver's keys and
//! streams them to the server over the bridge protocol, buffering through network loss
//! in a spool file, and hands the server's rate commands to the rate controller.
//!
//! - [`line`]: the line protocol a microcontroller prints (serial or stdin);
//! - [`source`]: the simulator, a recorded file, or a line stream;
//! - [`spool`]: what is not yet acked, on disk;
//! - [`client`]: the WebSocket session, resends and reconnects;
//! - [`link`]: TLS, and when a plain link is allowed.
#![warn(missing_docs)]

pub mod client;
pub mod line;
pub mod link;
pub mod source;
pub mod spool;
