//! The door of the live view. The Foxglove SDK's WebSocket server has no hook on its handshake,
//! so it listens on an ephemeral loopback port and this gate stands on the configured one: it
//! reads a connection's HTTP upgrade request (bounded in size and time), admits an
//! `auth.admin_clients` identity (`Authorization: Bearer TOKEN`, or `?token=TOKEN` for viewers
//! that cannot set headers, as a browser's WebSocket cannot) when identities are configured,
//! bounds the viewers at once, and then splices the connection to the SDK's port unchanged.
//! A process on the server's own host (in Kubernetes: the pod) can reach that inner port
//! directly; nothing farther away can.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::Semaphore;
use tokio_util::sync::CancellationToken;

use crate::server::auth::Tokens;

/// The longest upgrade request read.
const MAX_REQUEST_BYTES: usize = 8 << 10;
/// How long a viewer may take to send it.
const REQUEST_TIMEOUT: Duration = Duration::from_secs(5);
/// Connections still sending their request at once.
pub const MAX_PENDING: usize = 64;

/// Who may pass.
#[derive(Debug)]
pub struct Door {
    pub tokens: Arc<Tokens>,
    pub admin_clients: Vec<String>,
    /// One permit per viewer connected (`foxglove.max_viewers`).
    pub viewers: Arc<Semaphore>,
    pub max_viewers: usize,
    /// One permit per connection still sending its request ([`MAX_PENDING`]).
    pub pending: Arc<Semaphore>,
}

/// What the gate answers a request it does not pass.
#[derive(Debug, PartialEq)]
pub struct Refusal {
    pub status: &'static str,
    pub message: String,
}

impl Door {
    /// The viewer of this upgrade request, or why not.
    pub fn admit(&self, head: &[u8]) -> Result<String, Refusal> {
        let bad = |m: &str| Refusal {
            status: "400 Bad Request",
            message: m.into(),
        };
        let mut headers = [httparse::EMPTY_HEADER; 64];
        let mut req = httparse::Request::new(&mut headers);
        match req.parse(head) {
            Ok(httparse::Status::Complete(_)) => {}
            _ => return Err(bad("not an HTTP upgrade request")),
        }
        if self.tokens.is_empty() {
            return Ok("anonymous".into());
        }
        let from_header = req.headers.iter().find_map(|h| {
            if !h.name.eq_ignore_ascii_case("authorization") {
                return None;
            }
            let v = std::str::from_utf8(h.value).ok()?.trim();
            let (scheme, token) = v.split_once(' ')?;
            scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
        });
        let from_query = req
            .path
            .and_then(|p| p.split_once('?'))
            .and_then(|(_, q)| q.split('&').find_map(|kv| kv.strip_prefix("token=")));
        let Some(token) = from_header.or(from_query) else {
            return Err(Refusal {
                status: "401 Unauthorized",
                message: "the live view needs an auth.admin_clients token: \
                          `Authorization: Bearer TOKEN` or `?token=TOKEN`"
                    .into(),
            });
        };
        match self.tokens.identify(token) {
            None => Err(Refusal {
                status: "401 Unauthorized",
                message: "unknown token".into(),
            }),
            Some(c) if !self.admin_clients.iter().any(|a| a == c) => Err(Refusal {
                status: "403 Forbidden",
                message: format!("client `{c}` is not in auth.admin_clients"),
            }),
            Some(c) => Ok(c.to_string()),
        }
    }
}

/// Reads the request head (through its blank line), at most [`MAX_REQUEST_BYTES`].
async fn read_head(s: &mut TcpStream) -> Option<Vec<u8>> {
    let mut buf = Vec::with_capacity(1024);
    let mut chunk = [0u8; 1024];
    loop {
        let n = s.read(&mut chunk).await.ok()?;
        if n == 0 {
            return None;
        }
        buf.extend_from_slice(&chunk[..n]);
        if buf.windows(4).any(|w| w == b"\r\n\r\n") {
            return Some(buf);
        }
        if buf.len() > MAX_REQUEST_BYTES {
            return None;
        }
    }
}

async fn refuse(s: &mut TcpStream, r: &Refusal) {
    let body = format!("{}\n", r.message);
    let head = format!(
        "HTTP/1.1 {}\r\nContent-Type: text/plain; charset=utf-8\r\nContent-Length: {}\r\n\
         Connection: close\r\n\r\n",
        r.status,
        body.len()
    );
    let _ = s.write_all(head.as_bytes()).await;
    let _ = s.write_all(body.as_bytes()).await;
    let _ = s.shutdown().await;
}

async fn pass(door: Arc<Door>, mut viewer: TcpStream, peer: SocketAddr, inner: SocketAddr) {
    let head = {
        // Connections still sending their request are bounded too; past it, closed unanswered.
        let Ok(_reading) = door.pending.clone().try_acquire_owned() else {
            return;
        };
        match tokio::time::timeout(REQUEST_TIMEOUT, read_head(&mut viewer)).await {
            Ok(Some(h)) => h,
            _ => return,
        }
    };
    let who = match door.admit(&head) {
        Ok(w) => w,
        Err(r) => {
            tracing::info!(%peer, status = r.status, "live view refused");
            refuse(&mut viewer, &r).await;
            return;
        }
    };
    let Ok(permit) = door.viewers.clone().try_acquire_owned() else {
        let r = Refusal {
            status: "503 Service Unavailable",
            message: format!(
                "foxglove.max_viewers = {} viewers are connected",
                door.max_viewers
            ),
        };
        refuse(&mut viewer, &r).await;
        return;
    };
    let Ok(mut sdk) = TcpStream::connect(inner).await else {
        return;
    };
    tracing::info!(%peer, viewer = %who, "live view: viewer connected");
    if sdk.write_all(&head).await.is_ok() {
        let _ = tokio::io::copy_bidirectional(&mut viewer, &mut sdk).await;
    }
    drop(permit);
    tracing::info!(%peer, viewer = %who, "live view: viewer gone");
}

/// Passes the connections of `listener` to `inner` until `stop`.
pub async fn run(
    listener: TcpListener,
    inner: SocketAddr,
    door: Arc<Door>,
    stop: CancellationToken,
) {
    loop {
        let (s, peer) = tokio::select! {
            _ = stop.cancelled() => return,
            a = listener.accept() => match a {
                Ok(a) => a,
                Err(e) => {
                    tracing::warn!(error = %e, "live view: accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        let door = door.clone();
        let stop = stop.clone();
        tokio::spawn(async move {
            tokio::select! {
                _ = stop.cancelled() => {}
                () = pass(door, s, peer, inner) => {}
            }
        });
    }
}
