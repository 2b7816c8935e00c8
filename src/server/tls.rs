//! TLS on the gRPC port: the server's certificate and key, and for mutual TLS the CA whose
//! client certificates are let in, all PEM files named in the configuration's `[tls]` table.

use std::path::Path;

use serde::Deserialize;
use tonic::transport::{Certificate, Identity, Server, ServerTlsConfig};

use super::error::{Error, Result};

/// The `[tls]` table; all empty: plaintext (a proxy or mesh in front may terminate TLS).
#[derive(Debug, Clone, Default, PartialEq, Deserialize, serde::Serialize)]
#[serde(default)]
pub struct Tls {
    /// The server's certificate chain (PEM).
    pub cert: String,
    /// Its private key (PEM).
    pub key: String,
    /// CA certificates (PEM); set, only clients with a certificate one of them signed connect.
    pub client_ca: String,
}

fn read(key: &str, path: &str) -> Result<Vec<u8>> {
    std::fs::read(Path::new(path)).map_err(|e| {
        Error::ConfigFile(format!(
            "configuration: tls.{key} `{path}` cannot be read: {e}"
        ))
    })
}

impl Tls {
    /// The server's TLS configuration, read from the files (`None` for plaintext).
    pub fn server_config(&self) -> Result<Option<ServerTlsConfig>> {
        match (self.cert.is_empty(), self.key.is_empty()) {
            (true, true) if self.client_ca.is_empty() => return Ok(None),
            (true, true) => {
                return Err(Error::ConfigFile(
                    "configuration: tls.client_ca needs tls.cert and tls.key".into(),
                ));
            }
            (false, false) => {}
            _ => {
                return Err(Error::ConfigFile(
                    "configuration: tls.cert and tls.key go together".into(),
                ));
            }
        }
        let identity = Identity::from_pem(read("cert", &self.cert)?, read("key", &self.key)?);
        let mut c = ServerTlsConfig::new().identity(identity);
        if !self.client_ca.is_empty() {
            c = c.client_ca_root(Certificate::from_pem(read("client_ca", &self.client_ca)?));
        }
        Ok(Some(c))
    }

    /// The gRPC server builder with TLS applied: where the files do not parse, the error says
    /// so before anything binds.
    pub fn apply(&self, server: Server) -> Result<Server> {
        match self.server_config()? {
            None => Ok(server),
            Some(c) => server.tls_config(c).map_err(|e| {
                Error::ConfigFile(format!(
                    "configuration: tls: the certificate or key in `{}` / `{}` is not usable: {e}",
                    self.cert, self.key
                ))
            }),
        }
    }
}
