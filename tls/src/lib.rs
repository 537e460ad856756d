//! What the server and the bridge both need of TLS, so that neither depends on the other:
//! reading a PEM certificate chain a flag names, and the one crypto provider every link is
//! made with.
//!
//! The core does no I/O, and reading a certificate is reading a file; so this small crate
//! sits beside the core, under both programs. What each side builds from these (the
//! server's `ServerConfig`, the bridge's roots and `ClientConfig`) stays with it.
#![warn(missing_docs)]

use anyhow::Context as _;
use rustls::pki_types::CertificateDer;
use rustls::pki_types::pem::PemObject as _;
use std::path::Path;
use std::sync::Arc;

/// The certificates of a PEM file, at least one; errors name the `flag` that gave it.
pub fn certificates(path: &Path, flag: &str) -> anyhow::Result<Vec<CertificateDer<'static>>> {
    let certs = CertificateDer::pem_file_iter(path)
        .with_context(|| format!("{flag}: reading {}", path.display()))?
        .collect::<Result<Vec<_>, _>>()
        .with_context(|| format!("{flag}: {} is not a PEM certificate", path.display()))?;
    anyhow::ensure!(
        !certs.is_empty(),
        "{flag}: {} holds no certificate (expected -----BEGIN CERTIFICATE-----)",
        path.display()
    );
    Ok(certs)
}

/// The cryptography of every TLS link, the server's and the bridge's: ring rather than
/// aws-lc (which offers the post-quantum hybrid key exchange), as it builds without
/// cmake on a farm PC or a Pi. X25519, P-256 and P-384 are offered.
pub fn crypto_provider() -> Arc<rustls::crypto::CryptoProvider> {
    #[allow(deprecated)]
    Arc::new(rustls::crypto::ring::default_provider())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_chain_is_read_leaf_first() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("chain.pem");
        let leaf = rcgen::generate_simple_self_signed(vec!["farm-pc".into()]).unwrap();
        let other = rcgen::generate_simple_self_signed(vec!["other".into()]).unwrap();
        std::fs::write(&path, leaf.cert.pem() + &other.cert.pem()).unwrap();
        let chain = certificates(&path, "--tls-cert").unwrap();
        assert_eq!(chain.len(), 2);
        assert_eq!(chain[0].as_ref(), leaf.cert.der().as_ref());
    }

    #[test]
    fn a_file_without_a_certificate_is_named_with_its_flag() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("missing.pem");
        let refused = format!("{:#}", certificates(&missing, "--tls-cert").unwrap_err());
        assert!(
            refused.contains("--tls-cert") && refused.contains("missing.pem"),
            "{refused}"
        );
        let empty = dir.path().join("empty.pem");
        std::fs::write(&empty, "not a certificate\n").unwrap();
        let refused = format!("{:#}", certificates(&empty, "--ca-cert").unwrap_err());
        assert!(
            refused.contains("--ca-cert") && refused.contains("holds no certificate"),
            "{refused}"
        );
    }
}
