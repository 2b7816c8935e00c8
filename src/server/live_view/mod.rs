//! The live view: a running server's sessions as Foxglove scenes, while they stream. Each
//! Track stream gets a channel `/tpose/sessions/<session>/scene` (the deployment log's opaque
//! session id; its client in the channel's metadata) carrying, for every answered frame, the
//! same `foxglove.SceneUpdate` that the bags and log scenes hold ([`tpose_scene`]). It is
//! served by the Foxglove SDK's WebSocket server behind [`gate`]; a scene is built only while a
//! viewer subscribes to its channel, and each viewer's queue is the SDK's bounded backlog.

mod gate;
pub mod settings;

use std::net::SocketAddr;
use std::sync::{Arc, OnceLock};

use foxglove::schemas::SceneUpdate;
use tokio::net::TcpListener;
use tokio::sync::Semaphore;
use tokio_util::sync::CancellationToken;

pub use settings::LiveViewSettings;
use tpose_api as api;

use super::auth::Tokens;
use super::error::{Error, Result};

/// The channels of every session, and the port viewers reach once it is bound.
#[derive(Debug)]
pub struct LiveView {
    ctx: Arc<foxglove::Context>,
    cfg: LiveViewSettings,
    addr: OnceLock<SocketAddr>,
}

/// What runs while the server does; dropped, it stops (the gate, then the SDK's server).
pub struct Running {
    sdk: Option<foxglove::WebSocketServerHandle>,
    stop: CancellationToken,
}

impl std::fmt::Debug for Running {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Running")
            .field("sdk_port", &self.sdk.as_ref().map(|h| h.port()))
            .finish()
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.cancel();
        if let Some(sdk) = self.sdk.take() {
            // The SDK's own shutdown finishes on its tasks; nothing waits on it.
            drop(sdk.stop());
        }
    }
}

impl LiveView {
    /// The view of `cfg`, or None when it is off.
    pub fn new(cfg: &LiveViewSettings) -> Option<LiveView> {
        cfg.enabled.then(|| LiveView {
            ctx: foxglove::Context::new(),
            cfg: cfg.clone(),
            addr: OnceLock::new(),
        })
    }

    /// Where viewers connect, once [`LiveView::start`] has bound it.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.addr.get().copied()
    }

    /// Binds `foxglove.listen` and starts the SDK's server on an ephemeral loopback port behind
    /// the gate, which admits what `tokens` and `admin_clients` allow.
    pub async fn start(
        &self,
        replica: &str,
        tokens: Arc<Tokens>,
        admin_clients: Vec<String>,
    ) -> Result<Running> {
        let bind = |source| Error::Bind {
            what: "foxglove.listen",
            addr: self.cfg.listen.clone(),
            source,
        };
        let listener = TcpListener::bind(&self.cfg.listen).await.map_err(bind)?;
        let addr = listener.local_addr().map_err(bind)?;
        let sdk = self
            .ctx
            .websocket_server()
            .name(format!("tpose {replica}"))
            .bind("127.0.0.1", 0)
            .start()
            .await
            .map_err(|e| Error::Internal(format!("live view: {e}")))?;
        let inner = SocketAddr::from(([127, 0, 0, 1], sdk.port()));
        let door = Arc::new(gate::Door {
            tokens,
            admin_clients,
            viewers: Arc::new(Semaphore::new(self.cfg.max_viewers)),
            max_viewers: self.cfg.max_viewers,
            pending: Arc::new(Semaphore::new(gate::MAX_PENDING)),
        });
        let stop = CancellationToken::new();
        tokio::spawn(gate::run(listener, inner, door, stop.clone()));
        let _ = self.addr.set(addr);
        tracing::info!(%addr, "live view (Foxglove WebSocket) listening");
        Ok(Running {
            sdk: Some(sdk),
            stop,
        })
    }

    /// The channel of one session (closed when it is dropped).
    pub fn session(&self, session: &str, client: &str) -> SessionScene {
        let channel = self
            .ctx
            .channel_builder(format!("/tpose/sessions/{session}/scene"))
            .add_metadata("client", client)
            .build::<SceneUpdate>();
        SessionScene {
            channel,
            frame_id: self.cfg.frame_id.clone(),
        }
    }
}

/// One session's scene channel.
pub struct SessionScene {
    channel: foxglove::Channel<SceneUpdate>,
    frame_id: String,
}

impl std::fmt::Debug for SessionScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SessionScene")
            .field("topic", &self.channel.topic())
            .finish()
    }
}

impl SessionScene {
    /// Publishes the scene of one answered frame, at the time it came in, when a viewer
    /// subscribes.
    pub fn publish(
        &self,
        req: &api::TrackRequest,
        answer: &api::TrackResponse,
        received: std::time::SystemTime,
    ) {
        if !self.channel.has_sinks() {
            return;
        }
        let frame_id = match (self.frame_id.is_empty(), req.frame_id.is_empty()) {
            (false, _) => self.frame_id.as_str(),
            (true, false) => req.frame_id.as_str(),
            (true, true) => "map",
        };
        let people = tpose_scene::people(req, answer);
        let update = tpose_scene::scene(tpose_scene::timestamp(req.stamp), frame_id, &people);
        self.channel.log_with_time(&update, received);
    }
}

impl Drop for SessionScene {
    fn drop(&mut self) {
        self.channel.close();
    }
}
