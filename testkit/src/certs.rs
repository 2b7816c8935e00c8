//! Certificates for the TLS tests: one CA and certificates it signed, as PEM files.

use std::path::Path;

use rcgen::{BasicConstraints, CertificateParams, IsCa, Issuer, KeyPair};

/// Writes into `dir` a CA (`ca.pem`) and, for each `(name, names)`, a certificate for those
/// DNS names or IP addresses signed by it (`NAME.pem`) with its key (`NAME-key.pem`).
pub fn write_certificates(dir: &Path, certificates: &[(&str, &[&str])]) {
    let ca_key = KeyPair::generate().unwrap_or_else(|e| panic!("a CA key: {e}"));
    let mut ca_params = CertificateParams::new(Vec::<String>::new())
        .unwrap_or_else(|e| panic!("CA parameters: {e}"));
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    let ca_cert = ca_params
        .self_signed(&ca_key)
        .unwrap_or_else(|e| panic!("the CA certificate: {e}"));
    let ca = Issuer::new(ca_params, ca_key);
    let write = |name: &str, text: String| {
        std::fs::write(dir.join(name), text).unwrap_or_else(|e| panic!("{name}: {e}"));
    };
    write("ca.pem", ca_cert.pem());
    for (name, names) in certificates {
        let key = KeyPair::generate().unwrap_or_else(|e| panic!("{name}'s key: {e}"));
        let sans = names.iter().map(|n| n.to_string()).collect::<Vec<_>>();
        let cert = CertificateParams::new(sans)
            .and_then(|p| p.signed_by(&key, &ca))
            .unwrap_or_else(|e| panic!("{name}'s certificate: {e}"));
        write(&format!("{name}.pem"), cert.pem());
        write(&format!("{name}-key.pem"), key.serialize_pem());
    }
}
