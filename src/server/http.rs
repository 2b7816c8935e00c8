//! The plain-HTTP port beside gRPC: Prometheus's `/metrics`, and `/healthz` for probes that speak
//! HTTP only (a kubelet's `httpGet`, a load balancer's check). One request per connection, which
//! is all a scrape or a probe sends, so a hand-rolled answer does and no HTTP stack is needed.

use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};

use super::metrics::Metrics;

/// A request head larger than this is refused (431); a scrape's is about 200 bytes.
const MAX_HEAD_BYTES: usize = 8 * 1024;

/// A client that has not sent its request head by then is dropped, so that idle connections
/// cannot pile up on the port (Prometheus's default scrape timeout is 10 s, and it sends at once).
const HEAD_TIMEOUT: Duration = Duration::from_secs(5);

/// What the port answers to one request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    pub status: u16,
    pub reason: &'static str,
    pub content_type: &'static str,
    pub body: String,
    /// HEAD: the head of the GET answer, without its body.
    pub head_only: bool,
    /// `Allow` header of a 405.
    pub allow: Option<&'static str>,
}

impl Reply {
    fn text(status: u16, reason: &'static str, body: impl Into<String>) -> Reply {
        Reply {
            status,
            reason,
            content_type: "text/plain; charset=utf-8",
            body: body.into(),
            head_only: false,
            allow: None,
        }
    }

    /// The bytes on the wire.
    pub fn encode(&self) -> Vec<u8> {
        let mut head = format!(
            "HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nConnection: close\r\n",
            self.status,
            self.reason,
            self.content_type,
            self.body.len()
        );
        if let Some(allow) = self.allow {
            head.push_str(&format!("Allow: {allow}\r\n"));
        }
        head.push_str("\r\n");
        let mut out = head.into_bytes();
        if !self.head_only {
            out.extend_from_slice(self.body.as_bytes());
        }
        out
    }
}

/// The answer to a request whose head is `head` (the request line and headers, as sent).
/// `/healthz` is 200 while the gRPC health service says SERVING and 503 before the warm-up ends
/// and while draining, so an HTTP probe sees what a gRPC one would.
pub fn reply(head: &[u8], metrics: &Metrics) -> Reply {
    let line = head.split(|&b| b == b'\n').next().unwrap_or_default();
    let line = String::from_utf8_lossy(line);
    let mut parts = line.split_whitespace();
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Reply::text(
            400,
            "Bad Request",
            "a request line is METHOD PATH HTTP/1.x\n",
        );
    };
    if !version.starts_with("HTTP/1.") {
        return Reply::text(400, "Bad Request", "HTTP/1.0 or HTTP/1.1 only\n");
    }
    let head_only = match method {
        "GET" => false,
        "HEAD" => true,
        _ => {
            let mut r = Reply::text(405, "Method Not Allowed", "GET or HEAD only\n");
            r.allow = Some("GET, HEAD");
            return r;
        }
    };
    let path = target.split(['?', '#']).next().unwrap_or_default();
    let mut r = match path {
        "/metrics" => Reply {
            content_type: "text/plain; version=0.0.4; charset=utf-8",
            ..Reply::text(200, "OK", metrics.render())
        },
        "/healthz" if metrics.serving.get() == 1 => Reply::text(200, "OK", "SERVING\n"),
        "/healthz" => Reply::text(503, "Service Unavailable", "NOT_SERVING\n"),
        _ => Reply::text(404, "Not Found", "paths: /metrics, /healthz\n"),
    };
    r.head_only = head_only;
    r
}

/// Serves `/metrics` and `/healthz` on `listener` until the task is dropped.
pub async fn serve_http(listener: TcpListener, metrics: Arc<Metrics>) {
    loop {
        let Ok((sock, _)) = listener.accept().await else {
            // Out of descriptors, say: wait a little rather than spin on the error.
            tokio::time::sleep(Duration::from_millis(50)).await;
            continue;
        };
        let metrics = metrics.clone();
        tokio::spawn(async move { answer(sock, &metrics).await });
    }
}

/// Reads one request head (bounded in size and time) and writes its reply.
async fn answer(mut sock: TcpStream, metrics: &Metrics) {
    let mut head = Vec::with_capacity(512);
    let mut buf = [0u8; 1024];
    let read = tokio::time::timeout(HEAD_TIMEOUT, async {
        while !head.windows(4).any(|w| w == b"\r\n\r\n") && !head.ends_with(b"\n\n") {
            if head.len() > MAX_HEAD_BYTES {
                return Some(Reply::text(
                    431,
                    "Request Header Fields Too Large",
                    "request head over 8 KiB\n",
                ));
            }
            match sock.read(&mut buf).await {
                Ok(0) | Err(_) => return None,
                Ok(n) => head.extend_from_slice(&buf[..n]),
            }
        }
        Some(reply(&head, metrics))
    })
    .await;
    if let Ok(Some(r)) = read {
        let _ = sock.write_all(&r.encode()).await;
        let _ = sock.shutdown().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_methods_and_health() {
        let m = Metrics::new();
        let get = |head: &str| reply(head.as_bytes(), &m);
        let metrics = get("GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n");
        assert_eq!(metrics.status, 200);
        assert!(
            metrics.body.contains("tpose_active_tracks"),
            "{}",
            metrics.body
        );
        assert_eq!(get("GET /metrics?x=1 HTTP/1.0\r\n\r\n").status, 200);
        assert_eq!(get("GET /healthz HTTP/1.1\r\n\r\n").status, 503);
        m.serving.set(1);
        let ok = get("GET /healthz HTTP/1.1\r\n\r\n");
        assert_eq!((ok.status, ok.body.as_str()), (200, "SERVING\n"));
        let head = get("HEAD /healthz HTTP/1.1\r\n\r\n");
        let wire = String::from_utf8(head.encode()).unwrap_or_default();
        assert!(
            wire.ends_with("Content-Length: 8\r\nConnection: close\r\n\r\n"),
            "{wire}"
        );
        assert_eq!(get("GET / HTTP/1.1\r\n\r\n").status, 404);
        assert_eq!(get("GET /metricsx HTTP/1.1\r\n\r\n").status, 404);
        let post = get("POST /metrics HTTP/1.1\r\n\r\n");
        assert_eq!((post.status, post.allow), (405, Some("GET, HEAD")));
        assert_eq!(get("GET /metrics\r\n\r\n").status, 400);
        assert_eq!(get("GET /metrics SPDY/3\r\n\r\n").status, 400);
        assert_eq!(get("\u{0}\u{1}garbage").status, 400);
    }
}
