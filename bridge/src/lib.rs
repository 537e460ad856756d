//! The wheelgrid sensor bridge: reads wheel-pulse counters and the driver's keys,
//! commands the rate controller from its own copy of the job (bridge protocol version
//! 2), and streams everything to the server, buffering through network loss in a spool.
//!
//! - [`line`]: the line protocol a microcontroller prints (serial or stdin);
//! - [`source`]: the simulator, a recorded file, or a line stream;
//! - [`edge`]: the job on the implement, and the one path to the controller;
//! - [`spool`]: what is not yet acked, and the held job's messages, on disk;
//! - [`client`]: the WebSocket session, resends and reconnects;
//! - [`link`]: TLS (its certificates read by `wheelgrid-tls`, as the server's are), and
//!   when a plain link is allowed.
#![warn(missing_docs)]

pub mod client;
pub mod edge;
pub mod line;
pub mod link;
pub mod source;
pub mod spool;

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use wheelgrid_core::wire::{PROTOCOL_EDGE, PROTOCOL_VERSION};

/// A bridge, to run in this process ([`run`]): the program's `main` and `wheelgrid-demo`
/// both run one.
pub struct Bridge {
    /// Where and how to connect, and which protocol to speak.
    pub config: client::ClientConfig,
    /// The spool.
    pub spool: spool::Spool,
    /// The spool's folder, where the held job is kept too (none: in memory).
    pub dir: Option<PathBuf>,
    /// The rate controller.
    pub sink: Box<dyn client::CommandSink>,
    /// See `--latency-log`.
    pub latency_log: Option<PathBuf>,
    /// The edge's way in: the source sends its readings through clones of it.
    pub to_edge: edge::Inlet,
    /// The edge's side of it.
    pub events: edge::Outlet,
    /// See [`edge::EdgeConfig::known`].
    pub known: Option<tokio::sync::watch::Sender<bool>>,
}

/// Runs a bridge until its source has ended and everything is acked: the edge on a
/// thread of its own (the one path to the controller), the link on this task.
pub async fn run(bridge: Bridge) -> anyhow::Result<()> {
    let Bridge {
        config,
        spool,
        dir,
        sink,
        latency_log,
        to_edge,
        events,
        known,
    } = bridge;
    let (out_tx, out_rx) = tokio::sync::mpsc::unbounded_channel();
    let claim = Arc::new(Mutex::new(None));
    let edge = edge::Edge::start(
        edge::EdgeConfig {
            protocol: if config.protocol == PROTOCOL_EDGE {
                PROTOCOL_EDGE
            } else {
                PROTOCOL_VERSION
            },
            dir,
            boot: spool.boot().to_string(),
            next_seq: spool.next_seq(),
            retained: spool.retained()?,
            sink,
            latency_log,
            known,
        },
        out_tx,
        claim.clone(),
    )?;
    std::thread::Builder::new()
        .name("edge".into())
        .spawn(move || edge::run(edge, events))?;
    let link = client::Link {
        spool,
        messages: out_rx,
        edge: to_edge,
        claim,
    };
    // The edge stops once every sender is gone: the source's, and the link's here.
    client::run(config, link).await
}
