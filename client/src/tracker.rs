//! [`Tracker`]: a robot's `Track` session that outlives its streams. A frame that finds the
//! stream broken reconnects; the first frame of each new stream carries the stream's options
//! and re-warms every track from its ring of accepted poses.

use tpose_api as api;

use crate::connect::{Client, ClientConfig};
use crate::rewarm::Rewarm;
use crate::stream::TrackStream;
use crate::{Error, Result};

/// The server's answer to one frame, and what the client sent with it.
#[derive(Debug, Clone)]
pub struct Answer {
    pub response: api::TrackResponse,
    /// The frame opened a new stream (the first, or one after a reconnect).
    pub new_stream: bool,
    /// How many history poses each observation carried, in the frame's order.
    pub history: Vec<usize>,
}

/// A Track session across reconnects. One frame in flight: [`send`](Tracker::send) returns its
/// answer. When a stream fails, `send` returns the error and the next `send` opens a new
/// stream (the caller chooses how long to wait: [`Error::is_retryable`]).
#[derive(Debug)]
pub struct Tracker {
    config: ClientConfig,
    client: Option<Client>,
    stream: Option<TrackStream>,
    /// The options of the stream: those of the last frame that carried any.
    options: Option<api::PredictionOptions>,
    rewarm: Rewarm,
    reconnects: u64,
}

impl Tracker {
    /// A session with `options` for every stream and re-warm rings of `ring_len` poses.
    pub fn new(config: ClientConfig, options: api::PredictionOptions, ring_len: usize) -> Tracker {
        Tracker {
            config,
            client: None,
            stream: None,
            options: Some(options),
            rewarm: Rewarm::new(ring_len),
            reconnects: 0,
        }
    }

    /// Connects now, if not connected (else the first `send` does).
    pub async fn connect(&mut self) -> Result<&mut Client> {
        let client = match self.client.take() {
            Some(c) => c,
            None => Client::connect(&self.config).await?,
        };
        Ok(self.client.insert(client))
    }

    /// Sends `frame` (without histories: the rings add them after a reconnect) and returns its
    /// answer. Tracks named in `ended_track_ids` are forgotten here too.
    pub async fn send(&mut self, mut frame: api::TrackRequest) -> Result<Answer> {
        if frame.options.is_some() {
            self.options.clone_from(&frame.options);
        }
        if self.stream.is_none() {
            let stream = self.connect().await?.track();
            self.stream = Some(stream);
        }
        let stream = self.stream.as_mut().ok_or(Error::Closed)?;
        let new_stream = stream.is_new();
        if new_stream && frame.options.is_none() {
            frame.options.clone_from(&self.options);
        }
        let history = self.rewarm.prepare(&mut frame, new_stream);
        match stream.call(frame).await {
            Ok(response) => {
                self.rewarm.answered(&response);
                Ok(Answer {
                    response,
                    new_stream,
                    history,
                })
            }
            Err(e) => {
                self.rewarm.unanswered();
                self.stream = None;
                self.reconnects += 1;
                // A new connection too: the server may be a new one behind the same address.
                self.client = None;
                Err(e)
            }
        }
    }

    /// Streams that failed so far (each one's next frame re-warmed a new stream).
    pub fn reconnects(&self) -> u64 {
        self.reconnects
    }

    /// The re-warm rings.
    pub fn rings(&self) -> &Rewarm {
        &self.rewarm
    }
}
