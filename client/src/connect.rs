//! Where the server is and who the caller is: [`ClientConfig`], and [`Client`], one channel to
//! the server with the caller's metadata on every call.

use std::path::PathBuf;
use std::time::Duration;

use tonic::metadata::{AsciiMetadataValue, MetadataMap};
use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint};
use tpose_api::{self as api, predictor_client::PredictorClient};

use crate::stream::TrackStream;
use crate::{Error, Result};

/// How to reach a server and who to say the caller is.
#[derive(Debug, Clone)]
pub struct ClientConfig {
    /// `http://host:port`, or `https://host:port` with [`tls_ca`](Self::tls_ca).
    pub server: String,
    /// The PEM of the CA that signed the server's certificate (an `https://` server).
    pub tls_ca: Option<PathBuf>,
    /// The name the server's certificate must carry, when it is not the address's host.
    pub tls_domain: Option<String>,
    /// A bearer token, for a server with `[auth]` (sent as `authorization: Bearer …`).
    pub token: Option<String>,
    /// Sent as `x-session-key` on Track streams: a session-sticky proxy keeps the robot's
    /// streams on one replica.
    pub session_key: Option<String>,
    /// How long a connection attempt may take.
    pub connect_timeout: Duration,
}

impl Default for ClientConfig {
    fn default() -> Self {
        ClientConfig {
            server: "http://127.0.0.1:50051".into(),
            tls_ca: None,
            tls_domain: None,
            token: None,
            session_key: None,
            connect_timeout: Duration::from_secs(5),
        }
    }
}

impl ClientConfig {
    /// A configuration for `server` with the defaults.
    pub fn new(server: impl Into<String>) -> ClientConfig {
        ClientConfig {
            server: server.into(),
            ..ClientConfig::default()
        }
    }

    /// The endpoint, with TLS trusting `tls_ca` for an `https://` address.
    fn endpoint(&self) -> Result<Endpoint> {
        let bad =
            |e: tonic::transport::Error| Error::Config(format!("server `{}`: {e}", self.server));
        let e = Endpoint::from_shared(self.server.clone())
            .map_err(bad)?
            .connect_timeout(self.connect_timeout);
        let https = self.server.starts_with("https://");
        match (&self.tls_ca, https) {
            (None, false) => Ok(e),
            (None, true) => Err(Error::Config(format!(
                "server `{}`: an https:// server needs tls_ca (the CA's PEM)",
                self.server
            ))),
            (Some(_), false) => Err(Error::Config(format!(
                "server `{}`: tls_ca is set, so the address must be https://",
                self.server
            ))),
            (Some(ca), true) => {
                let pem = std::fs::read(ca)
                    .map_err(|e| Error::Config(format!("tls_ca {}: {e}", ca.display())))?;
                let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(pem));
                if let Some(d) = &self.tls_domain {
                    tls = tls.domain_name(d.clone());
                }
                e.tls_config(tls).map_err(bad)
            }
        }
    }

    /// The caller's metadata, checked once (a value a header cannot carry is a config error).
    fn metadata(&self) -> Result<Metadata> {
        let value = |what: &str, v: String| {
            AsciiMetadataValue::try_from(v)
                .map_err(|e| Error::Config(format!("{what}: not a header value ({e})")))
        };
        Ok(Metadata {
            authorization: self
                .token
                .as_ref()
                .map(|t| value("token", format!("Bearer {}", t.trim())))
                .transpose()?,
            session_key: self
                .session_key
                .clone()
                .map(|k| value("session_key", k))
                .transpose()?,
        })
    }
}

/// The headers every call carries.
#[derive(Debug, Clone)]
struct Metadata {
    authorization: Option<AsciiMetadataValue>,
    session_key: Option<AsciiMetadataValue>,
}

impl Metadata {
    fn put(&self, md: &mut MetadataMap, stream: bool) {
        if let Some(a) = &self.authorization {
            md.insert("authorization", a.clone());
        }
        if let (true, Some(k)) = (stream, &self.session_key) {
            md.insert("x-session-key", k.clone());
        }
    }
}

/// One connection to a server (a channel that HTTP/2 multiplexes: clone it for more calls).
#[derive(Debug, Clone)]
pub struct Client {
    grpc: PredictorClient<Channel>,
    metadata: Metadata,
}

impl Client {
    /// Connects to `cfg.server`.
    pub async fn connect(cfg: &ClientConfig) -> Result<Client> {
        let metadata = cfg.metadata()?;
        let channel = cfg
            .endpoint()?
            .connect()
            .await
            .map_err(|e| Error::Connect {
                server: cfg.server.clone(),
                message: source_chain(&e),
            })?;
        Ok(Client {
            grpc: PredictorClient::new(channel),
            metadata,
        })
    }

    /// One prediction from a whole history, no state kept on the server.
    pub async fn predict(&mut self, req: api::PredictRequest) -> Result<api::PredictResponse> {
        let mut r = tonic::Request::new(req);
        self.metadata.put(r.metadata_mut(), false);
        Ok(self.grpc.predict(r).await?.into_inner())
    }

    /// The served models, their options and (for the caller's scope) the online correction.
    pub async fn model_info(&mut self) -> Result<api::GetModelInfoResponse> {
        let mut r = tonic::Request::new(api::GetModelInfoRequest {});
        self.metadata.put(r.metadata_mut(), false);
        Ok(self.grpc.get_model_info(r).await?.into_inner())
    }

    /// A new `Track` stream, one frame in flight (it starts with its first frame).
    pub fn track(&self) -> TrackStream {
        let mut md = MetadataMap::new();
        self.metadata.put(&mut md, true);
        TrackStream::new(self.grpc.clone(), md)
    }
}

/// The error and its causes on one line (tonic's transport error alone says "transport error").
fn source_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        s.push_str(": ");
        s.push_str(&c.to_string());
        cause = c.source();
    }
    s
}
