//! One `Track` stream to the server, one frame in flight: the bridge's whole use of gRPC, as any
//! client's (`x-session-key` = the robot, a bearer token when configured).

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Request;
use tonic::metadata::MetadataValue;
use tonic::transport::{Certificate, ClientTlsConfig, Endpoint};
use tpose_api::{self as api, predictor_client::PredictorClient};

use crate::config::BridgeConfig;
use crate::{Error, Result};

/// The server's endpoint, with TLS (trusting `tls_ca`) for an `https://` address.
fn endpoint(cfg: &BridgeConfig) -> Result<Endpoint> {
    let bad = |e: tonic::transport::Error| Error::Config(format!("server `{}`: {e}", cfg.server));
    let e = Endpoint::from_shared(cfg.server.clone()).map_err(bad)?;
    let Some(ca) = &cfg.tls_ca else {
        return Ok(e);
    };
    let pem =
        std::fs::read(ca).map_err(|e| Error::Config(format!("tls_ca {}: {e}", ca.display())))?;
    let mut tls = ClientTlsConfig::new().ca_certificate(Certificate::from_pem(pem));
    if let Some(d) = &cfg.tls_domain {
        tls = tls.domain_name(d.clone());
    }
    e.tls_config(tls).map_err(bad)
}

#[derive(Debug)]
pub struct TrackStream {
    tx: mpsc::Sender<api::TrackRequest>,
    answers: tonic::Streaming<api::TrackResponse>,
}

impl TrackStream {
    pub async fn open(cfg: &BridgeConfig) -> Result<TrackStream> {
        let channel = endpoint(cfg)?
            .connect()
            .await
            .map_err(|e| Error::Server(format!("{}: {e}", cfg.server)))?;
        let mut client = PredictorClient::new(channel);
        let (tx, rx) = mpsc::channel(4);
        let mut req = Request::new(ReceiverStream::new(rx));
        let md = req.metadata_mut();
        let key = MetadataValue::try_from(cfg.robot.as_str())
            .map_err(|e| Error::Config(format!("robot: {e}")))?;
        md.insert("x-session-key", key);
        if let Some(t) = cfg.bearer()? {
            let v = MetadataValue::try_from(format!("Bearer {t}"))
                .map_err(|e| Error::Config(format!("token: {e}")))?;
            md.insert("authorization", v);
        }
        let answers = client
            .track(req)
            .await
            .map_err(|s| Error::Server(format!("{:?}: {}", s.code(), s.message())))?
            .into_inner();
        Ok(TrackStream { tx, answers })
    }

    /// Sends one frame and waits for its answer.
    pub async fn call(&mut self, req: api::TrackRequest) -> Result<api::TrackResponse> {
        self.tx
            .send(req)
            .await
            .map_err(|_| Error::Server("the stream is closed".into()))?;
        match self.answers.message().await {
            Ok(Some(a)) => Ok(a),
            Ok(None) => Err(Error::Server("the server ended the stream".into())),
            Err(s) => Err(Error::Server(format!("{:?}: {}", s.code(), s.message()))),
        }
    }
}
