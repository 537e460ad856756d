//! A loopback relay between a bridge and the server that can play a field's dead spot:
//! the link going silent (open connections stall, nothing passes either way, new ones
//! are refused) or down (every connection closed, new ones refused), and coming back.

use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::watch;

/// What the relay does with the link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Link {
    /// Bytes pass.
    Open,
    /// A dead spot: open connections stall, nothing passes; new ones are refused.
    Silent,
    /// No link at all: open connections are closed, new ones refused.
    Down,
}

/// A relay on 127.0.0.1 to a server.
#[derive(Debug)]
pub struct Relay {
    /// The relay's URL, for the bridge's `--server`.
    pub url: String,
    link: watch::Sender<Link>,
}

impl Relay {
    /// A relay to `target` (`http://127.0.0.1:PORT`), open.
    pub async fn start(target: &str) -> Relay {
        let listener = TcpListener::bind("127.0.0.1:0").await.expect("bind");
        let url = format!("http://{}", listener.local_addr().expect("addr"));
        let target = target.trim_start_matches("http://").to_string();
        let (link, state) = watch::channel(Link::Open);
        tokio::spawn(async move {
            loop {
                let Ok((client, _)) = listener.accept().await else {
                    break;
                };
                if *state.borrow() != Link::Open {
                    // Refused: closed at once, before a byte passes.
                    drop(client);
                    continue;
                }
                let Ok(server) = TcpStream::connect(&target).await else {
                    continue;
                };
                let (cr, cw) = client.into_split();
                let (sr, sw) = server.into_split();
                tokio::spawn(pump(cr, sw, state.clone()));
                tokio::spawn(pump(sr, cw, state.clone()));
            }
        });
        Relay { url, link }
    }

    /// Sets what the link does from now.
    pub fn set(&self, link: Link) {
        self.link.send_replace(link);
    }
}

/// Copies one direction while the link is open, holds the bytes while it is silent,
/// and ends when it goes down or either side closes.
async fn pump(
    mut from: tokio::net::tcp::OwnedReadHalf,
    mut to: tokio::net::tcp::OwnedWriteHalf,
    mut state: watch::Receiver<Link>,
) {
    let mut buf = vec![0u8; 16 * 1024];
    loop {
        // Silent: read nothing (the sender's buffers fill and it stalls), until the link
        // opens again or goes down.
        if !open(&mut state).await {
            return;
        }
        let n = tokio::select! {
            read = from.read(&mut buf) => match read {
                Ok(0) | Err(_) => return,
                Ok(n) => n,
            },
            changed = state.changed() => {
                if changed.is_err() {
                    return;
                }
                continue;
            }
        };
        // What was read before the link went silent is held until it opens again.
        if !open(&mut state).await {
            return;
        }
        if to.write_all(&buf[..n]).await.is_err() {
            return;
        }
    }
}

/// Waits while the link is silent: true once it is open, false once it is down (or the
/// relay is gone).
async fn open(state: &mut watch::Receiver<Link>) -> bool {
    loop {
        let now = *state.borrow_and_update();
        match now {
            Link::Open => return true,
            Link::Down => return false,
            Link::Silent => {
                if state.changed().await.is_err() {
                    return false;
                }
            }
        }
    }
}

/// Waits until `f` holds, checking every 50 ms, for at most `limit`.
pub async fn until(limit: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = tokio::time::Instant::now() + limit;
    while tokio::time::Instant::now() < deadline {
        if f() {
            return true;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    f()
}
