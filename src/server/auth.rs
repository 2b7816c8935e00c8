//! Client identity on the gRPC port: bearer tokens (`authorization: bearer <token>`), each
//! known to the server by its SHA-256 only (in the configuration or a tokens file, e.g. a
//! mounted Kubernetes Secret) and compared in constant time; or, under mutual TLS, a name the
//! client's certificate carries (a DNS or URI subject alternative name, or the subject's common
//! name) that the configuration lists. The client rides in the request's extensions to the
//! handlers. Off when neither is configured; health is never behind it (probes carry no token).

use std::sync::Arc;

use serde::Deserialize;
use sha2::{Digest, Sha256};
use tonic::{Request, Status};

use super::error::{Error, Result};

/// One client and the SHA-256 (64 hex digits) of its token.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ClientToken {
    pub name: String,
    pub sha256: String,
}

/// The `[auth]` table.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(default)]
pub struct Auth {
    /// Clients and their tokens' digests.
    pub clients: Vec<ClientToken>,
    /// A TOML file of more `[[clients]]` (`name`, `sha256`); empty: none.
    pub tokens_file: String,
    /// The name of an environment variable holding more clients as `name:sha256` pairs,
    /// separated by commas or white space (a Secret mapped into the environment); empty: none.
    pub tokens_env: String,
    /// Server reflection (what grpcurl needs without a .proto); behind the tokens when they are
    /// on, and `false` takes it away.
    pub reflection: bool,
    /// Client names that a client certificate (mutual TLS, `tls.client_ca`) may carry: such a
    /// client is that name without a token. Only these names become clients, so metric labels
    /// stay few.
    pub certificate_clients: Vec<String>,
    /// Refuse to start without a client configured, so that a deployment whose Secret is still
    /// empty never serves everyone.
    pub required: bool,
    /// Clients allowed to call `ReloadModels` (with no client configured: loopback callers).
    pub admin_clients: Vec<String>,
}

impl Default for Auth {
    fn default() -> Self {
        Auth {
            clients: Vec::new(),
            tokens_file: String::new(),
            tokens_env: String::new(),
            reflection: true,
            certificate_clients: Vec::new(),
            required: false,
            admin_clients: Vec::new(),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TokensFile {
    #[serde(default)]
    clients: Vec<ClientToken>,
}

/// The tokens the server accepts (digests and client names, checked), and the client names a
/// certificate may carry.
#[derive(Debug, Clone, Default)]
pub struct Tokens {
    entries: Vec<([u8; 32], String)>,
    certified: Vec<String>,
}

/// The client a request came from (`anonymous` with authentication off).
#[derive(Debug, Clone, PartialEq)]
pub struct Client(pub String);

/// The hex SHA-256 of a token, as the configuration holds it (`tpose-server hash-token`).
pub fn sha256_hex(token: &str) -> String {
    format!("{:x}", Sha256::digest(token.trim().as_bytes()))
}

fn parse_digest(name: &str, hex: &str) -> Result<[u8; 32]> {
    let bad = || {
        Error::ConfigFile(format!(
            "configuration: auth client `{name}`: sha256 must be 64 hex digits (tpose-server \
             hash-token makes it)"
        ))
    };
    if hex.len() != 64 || !hex.is_ascii() {
        return Err(bad());
    }
    let mut out = [0u8; 32];
    for (i, b) in out.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
    }
    Ok(out)
}

impl Auth {
    /// The tokens of the configuration and of the tokens file, checked (names non-empty,
    /// digests well-formed and unique); read when the configuration is validated.
    pub fn tokens(&self) -> Result<Tokens> {
        let mut all = self.clients.clone();
        if !self.tokens_file.is_empty() {
            let text = std::fs::read_to_string(&self.tokens_file).map_err(|e| {
                Error::ConfigFile(format!(
                    "configuration: auth.tokens_file `{}` cannot be read: {e}",
                    self.tokens_file
                ))
            })?;
            let file: TokensFile = toml_from_str(&text).map_err(|e| {
                Error::ConfigFile(format!(
                    "configuration: auth.tokens_file `{}`: {e}",
                    self.tokens_file
                ))
            })?;
            all.extend(file.clients);
        }
        if !self.tokens_env.is_empty() {
            let text = std::env::var(&self.tokens_env).map_err(|_| {
                Error::ConfigFile(format!(
                    "configuration: auth.tokens_env names `{}`, which is not set (or not UTF-8)",
                    self.tokens_env
                ))
            })?;
            for pair in text.split(|c: char| c == ',' || c.is_whitespace()) {
                if pair.is_empty() {
                    continue;
                }
                let Some((name, sha256)) = pair.split_once(':') else {
                    return Err(Error::ConfigFile(format!(
                        "configuration: auth.tokens_env `{}`: `name:sha256` pairs expected",
                        self.tokens_env
                    )));
                };
                all.push(ClientToken {
                    name: name.into(),
                    sha256: sha256.into(),
                });
            }
        }
        let mut entries = Vec::with_capacity(all.len());
        for c in &all {
            if c.name.is_empty() || c.name.len() > 64 {
                return Err(Error::ConfigFile(
                    "configuration: auth client names must be 1..=64 bytes".into(),
                ));
            }
            let d = parse_digest(&c.name, &c.sha256)?;
            if entries.iter().any(|(e, _)| *e == d) {
                return Err(Error::ConfigFile(format!(
                    "configuration: auth client `{}`: the same token as another client",
                    c.name
                )));
            }
            entries.push((d, c.name.clone()));
        }
        for n in &self.certificate_clients {
            if n.is_empty() || n.len() > 64 {
                return Err(Error::ConfigFile(
                    "configuration: auth.certificate_clients names must be 1..=64 bytes".into(),
                ));
            }
        }
        let tokens = Tokens {
            entries,
            certified: self.certificate_clients.clone(),
        };
        if self.required && tokens.is_empty() {
            return Err(Error::ConfigFile(format!(
                "configuration: auth.required is set and no client is configured (auth.clients, \
                 auth.tokens_file `{}`, auth.tokens_env `{}`, auth.certificate_clients): add a \
                 token (tpose-server hash-token)",
                self.tokens_file, self.tokens_env
            )));
        }
        Ok(tokens)
    }
}

/// The tokens file is TOML, read with the configuration crate's own TOML support.
fn toml_from_str(text: &str) -> std::result::Result<TokensFile, config::ConfigError> {
    config::Config::builder()
        .add_source(config::File::from_str(text, config::FileFormat::Toml))
        .build()?
        .try_deserialize()
}

/// Equal in time independent of where the bytes differ.
fn same(a: &[u8; 32], b: &[u8]) -> bool {
    b.len() == 32 && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

impl Tokens {
    /// No token and no certificate name: authentication is off.
    /// Whether `name` is a configured client (by token or certificate).
    pub fn knows(&self, name: &str) -> bool {
        self.entries.iter().any(|(_, n)| n == name) || self.certified.iter().any(|n| n == name)
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty() && self.certified.is_empty()
    }

    /// The first configured name that the leaf certificate `der` carries: DNS or URI subject
    /// alternative names, then the subject's common names.
    pub fn certified(&self, der: &[u8]) -> Option<&str> {
        let (_, cert) = x509_parser::parse_x509_certificate(der).ok()?;
        let mut carried: Vec<String> = Vec::new();
        if let Ok(Some(san)) = cert.subject_alternative_name() {
            for n in &san.value.general_names {
                match n {
                    x509_parser::extensions::GeneralName::DNSName(s)
                    | x509_parser::extensions::GeneralName::URI(s) => carried.push(s.to_string()),
                    _ => {}
                }
            }
        }
        for cn in cert.subject().iter_common_name() {
            if let Ok(s) = cn.as_str() {
                carried.push(s.to_string());
            }
        }
        carried
            .iter()
            .find_map(|c| self.certified.iter().find(|n| *n == c))
            .map(String::as_str)
    }

    /// The client whose token this is; every entry is compared, whatever matches.
    pub fn identify(&self, token: &str) -> Option<&str> {
        let d = Sha256::digest(token.as_bytes());
        let mut found = None;
        for (h, name) in &self.entries {
            if same(h, &d) {
                found = Some(name.as_str());
            }
        }
        found
    }
}

/// The interceptor in front of the Predictor and reflection services.
#[derive(Debug, Clone)]
pub struct Authenticate {
    pub tokens: Arc<Tokens>,
}

impl tonic::service::Interceptor for Authenticate {
    fn call(&mut self, mut req: Request<()>) -> std::result::Result<Request<()>, Status> {
        if self.tokens.is_empty() {
            req.extensions_mut().insert(Client("anonymous".into()));
            return Ok(req);
        }
        let token = req
            .metadata()
            .get("authorization")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| {
                let (scheme, token) = v.split_once(' ')?;
                scheme.eq_ignore_ascii_case("bearer").then(|| token.trim())
            });
        // A token, when one is sent, decides (a wrong one is refused even with a certificate).
        let name = match token {
            Some(t) => self.tokens.identify(t),
            None => req
                .peer_certs()
                .and_then(|certs| certs.first().and_then(|c| self.tokens.certified(c))),
        };
        match name {
            Some(name) => {
                let client = Client(name.to_string());
                req.extensions_mut().insert(client);
                Ok(req)
            }
            None => Err(Status::unauthenticated(
                "this server needs `authorization: bearer <token>` with a token it knows, or a \
                 client certificate naming a client of auth.certificate_clients",
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::service::Interceptor;

    fn with(header: Option<&str>, auth: &mut Authenticate) -> std::result::Result<String, Status> {
        let mut r = Request::new(());
        if let Some(h) = header {
            r.metadata_mut().insert(
                "authorization",
                h.parse().unwrap_or_else(|e| panic!("{e:?}")),
            );
        }
        auth.call(r).map(|r| {
            r.extensions()
                .get::<Client>()
                .map(|c| c.0.clone())
                .unwrap_or_default()
        })
    }

    #[test]
    fn only_known_tokens_pass_and_name_their_client() {
        let cfg = Auth {
            clients: vec![
                ClientToken {
                    name: "robot-7".into(),
                    sha256: sha256_hex("s3cret"),
                },
                ClientToken {
                    name: "planner".into(),
                    sha256: sha256_hex("other"),
                },
            ],
            ..Auth::default()
        };
        let mut auth = Authenticate {
            tokens: Arc::new(cfg.tokens().unwrap()),
        };
        assert_eq!(
            with(Some("Bearer s3cret"), &mut auth).ok().as_deref(),
            Some("robot-7")
        );
        assert_eq!(
            with(Some("bearer other"), &mut auth).ok().as_deref(),
            Some("planner")
        );
        for bad in [
            None,
            Some("Bearer wrong"),
            Some("Basic s3cret"),
            Some("s3cret"),
        ] {
            let st = with(bad, &mut auth).err();
            assert_eq!(
                st.map(|s| s.code()),
                Some(tonic::Code::Unauthenticated),
                "{bad:?}"
            );
        }
        let off = Authenticate {
            tokens: Arc::new(Tokens::default()),
        };
        assert_eq!(
            with(None, &mut off.clone()).ok().as_deref(),
            Some("anonymous")
        );
        // A malformed digest or a repeated token is named when the configuration is read.
        let mut twice = cfg.clone();
        twice.clients[1].sha256 = sha256_hex("s3cret");
        assert!(twice.tokens().is_err());
        let mut short = cfg;
        short.clients[0].sha256 = "abc".into();
        assert!(short.tokens().is_err());
    }
}
