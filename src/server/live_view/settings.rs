//! The `[foxglove]` table: the live view's port, who may look, and how many at once.

use std::net::SocketAddr;

use serde::{Deserialize, Serialize};
use tpose_config::{Error, Result, check};

use crate::server::auth::Tokens;

#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(default)]
pub struct LiveViewSettings {
    /// Serve the live view (a Foxglove WebSocket server): off by default.
    pub enabled: bool,
    /// Where viewers connect (`host:port`). Loopback by default; another address needs client
    /// identities (`[auth]`), since the view shows every session's people.
    pub listen: String,
    /// Viewers connected at once; one more is answered 503 naming this key.
    pub max_viewers: usize,
    /// The scene's frame (empty: each frame's own `frame_id`, `map` when it has none).
    pub frame_id: String,
}

impl Default for LiveViewSettings {
    fn default() -> Self {
        LiveViewSettings {
            enabled: false,
            listen: "127.0.0.1:8765".into(),
            max_viewers: 4,
            frame_id: String::new(),
        }
    }
}

impl LiveViewSettings {
    /// Checks the address, the bound on viewers, and that a view reachable from elsewhere has
    /// identities to check (`tokens`).
    pub fn validate(&self, tokens: &Tokens, admin_clients: &[String]) -> Result<()> {
        if !self.enabled {
            return Ok(());
        }
        let addr: SocketAddr = self.listen.parse().map_err(|e| {
            Error::invalid(
                "foxglove.listen",
                format!("`{}` is no host:port address: {e}", self.listen),
            )
        })?;
        check::count("foxglove.max_viewers", self.max_viewers as u64, 1, 1024)?;
        if tokens.is_empty() && !addr.ip().is_loopback() {
            return Err(Error::invalid(
                "foxglove.listen",
                format!(
                    "`{}` is not loopback and no client identity is configured: anyone who \
                     reaches it would see every session; bind it to loopback (reach it by \
                     port-forward) or configure [auth] with auth.admin_clients",
                    self.listen
                ),
            ));
        }
        if !tokens.is_empty() && admin_clients.is_empty() {
            return Err(Error::invalid(
                "foxglove.enabled",
                "with client identities on, the view admits auth.admin_clients only, and none \
                 is configured",
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::server::auth::{Auth, ClientToken, sha256_hex};

    fn on(listen: &str) -> LiveViewSettings {
        LiveViewSettings {
            enabled: true,
            listen: listen.into(),
            ..LiveViewSettings::default()
        }
    }

    fn identities() -> Tokens {
        let auth = Auth {
            clients: vec![ClientToken {
                name: "ops".into(),
                sha256: sha256_hex("t"),
            }],
            ..Auth::default()
        };
        auth.tokens().unwrap_or_default()
    }

    #[test]
    fn a_view_reachable_from_elsewhere_needs_identities_and_an_admin() {
        let none = Tokens::default();
        assert!(on("127.0.0.1:8765").validate(&none, &[]).is_ok());
        assert!(on("[::1]:0").validate(&none, &[]).is_ok());
        let open = on("0.0.0.0:8765").validate(&none, &[]).unwrap_err();
        assert!(open.to_string().contains("foxglove.listen"), "{open}");
        let ids = identities();
        assert!(!ids.is_empty());
        let no_admin = on("0.0.0.0:8765").validate(&ids, &[]).unwrap_err();
        assert!(no_admin.to_string().contains("admin_clients"), "{no_admin}");
        assert!(on("0.0.0.0:8765").validate(&ids, &["ops".into()]).is_ok());
        assert!(on("localhost").validate(&none, &[]).is_err(), "no port");
        let off = LiveViewSettings {
            listen: "nonsense".into(),
            ..LiveViewSettings::default()
        };
        assert!(off.validate(&none, &[]).is_ok(), "not checked while off");
    }
}
