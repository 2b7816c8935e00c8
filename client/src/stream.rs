//! One `Track` stream, one frame in flight: a frame sent, its answer read.

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::metadata::MetadataMap;
use tonic::transport::Channel;
use tpose_api::{self as api, predictor_client::PredictorClient};

use crate::{Error, Result};

/// A `Track` stream. The call starts when the first frame is queued, not before: some servers
/// of the API (grpcio's) send the response headers only with the first answer.
#[derive(Debug)]
pub struct TrackStream {
    grpc: PredictorClient<Channel>,
    metadata: MetadataMap,
    tx: mpsc::Sender<api::TrackRequest>,
    unstarted: Option<mpsc::Receiver<api::TrackRequest>>,
    answers: Option<tonic::Streaming<api::TrackResponse>>,
}

impl TrackStream {
    pub(crate) fn new(grpc: PredictorClient<Channel>, metadata: MetadataMap) -> TrackStream {
        // One frame in flight; the second slot lets a frame be queued while the call starts.
        let (tx, rx) = mpsc::channel(2);
        TrackStream {
            grpc,
            metadata,
            tx,
            unstarted: Some(rx),
            answers: None,
        }
    }

    /// Whether no frame has gone out on this stream yet (the server knows none of its tracks).
    pub fn is_new(&self) -> bool {
        self.unstarted.is_some()
    }

    /// Sends one frame and waits for its answer.
    pub async fn call(&mut self, frame: api::TrackRequest) -> Result<api::TrackResponse> {
        self.tx.send(frame).await.map_err(|_| Error::Closed)?;
        if let Some(rx) = self.unstarted.take() {
            let mut req = tonic::Request::new(ReceiverStream::new(rx));
            *req.metadata_mut() = std::mem::take(&mut self.metadata);
            self.answers = Some(self.grpc.track(req).await?.into_inner());
        }
        let answers = self.answers.as_mut().ok_or(Error::Closed)?;
        answers.message().await?.ok_or(Error::Closed)
    }
}
