//! `GET /api/v1/bridge`: the bridge's WebSocket (docs/bridge-protocol.md).

use crate::auth;
use crate::error::{AppError, AppResult};
use crate::live::connection;
use crate::live::job_frame::Framer;
use crate::state::AppState;
use axum::extract::State;
use axum::extract::ws::WebSocketUpgrade;
use axum::extract::ws::rejection::WebSocketUpgradeRejection;
use axum::http::HeaderMap;
use axum::response::Response;
use wheelgrid_core::wire::{Close, MAX_FRAME_BYTES};

/// The device token is checked before the upgrade, so a bad one gets a plain 401.
pub(crate) async fn connect(
    State(state): State<AppState>,
    headers: HeaderMap,
    upgrade: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> AppResult<Response> {
    let device = auth::authenticate_device(&state, &headers).await?;
    let upgrade =
        upgrade.map_err(|e| AppError::BadRequest(format!("this endpoint is a WebSocket: {e}")))?;
    let tracker = state.hub.connections().clone();
    let live = state.live.clone();
    let serve = move |socket| async move {
        // On a database several servers share, the device's lease comes here first.
        if let Err(e) = state.placement.bridge_arrives(&state, device.id).await {
            tracing::warn!(error = %e, device = device.id, "taking the device's lease");
            connection::refuse(socket, Close::StoreFailed).await;
            return;
        }
        let wiring = connection::Wiring {
            framer: Framer {
                hub: state.hub.clone(),
                db: state.db.clone(),
                offload: state.offload.clone(),
            },
            quota: state.config.connections.device.clone(),
        };
        connection::run(wiring, device, socket).await;
    };
    Ok(upgrade
        // Small buffers: at fleet scale, memory per connection is the cost that matters.
        .read_buffer_size(4 * 1024)
        .write_buffer_size(4 * 1024)
        .max_write_buffer_size(256 * 1024)
        // Frames up to four times the protocol's limit reach the connection, which closes
        // with 1009 and says why; larger ones are cut off by the WebSocket layer.
        .max_message_size(4 * MAX_FRAME_BYTES)
        .max_frame_size(4 * MAX_FRAME_BYTES)
        // The session runs in the live world from here on: this office thread only waits
        // for it to end.
        .on_upgrade(move |socket| async move {
            let _ = live.spawn(tracker.track_future(serve(socket))).await;
        }))
}
