//! Serving HTTPS and WSS directly: the certificate and key the farmer gives
//! (`--tls-cert`, `--tls-key`), loaded once at start.
//!
//! A renewed certificate is read at the next start. Only TLS 1.2 and 1.3 with rustls'
//! default (ring) cipher suites are offered; HTTP/2 and HTTP/1.1 are negotiated by ALPN.

use anyhow::Context as _;
use rustls::pki_types::PrivateKeyDer;
use rustls::pki_types::pem::PemObject as _;
use std::path::Path;
use std::sync::Arc;

/// The server's TLS settings, from a PEM certificate chain (leaf first) and its PEM
/// private key (PKCS#8, PKCS#1 or SEC1).
pub fn load(cert: &Path, key: &Path) -> anyhow::Result<Arc<rustls::ServerConfig>> {
    let chain = wheelgrid_tls::certificates(cert, "--tls-cert")?;
    refuse_shared_key(key)?;
    let key = PrivateKeyDer::from_pem_file(key).with_context(|| {
        format!(
            "--tls-key: {} holds no PEM private key (expected -----BEGIN PRIVATE KEY-----)",
            key.display()
        )
    })?;
    let provider = wheelgrid_tls::crypto_provider();
    let mut config = rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .context("TLS protocol versions")?
        .with_no_client_auth()
        .with_single_cert(chain, key)
        .context("--tls-key does not fit --tls-cert (or the key type is not supported)")?;
    config.alpn_protocols = vec![b"h2".to_vec(), b"http/1.1".to_vec()];
    Ok(Arc::new(config))
}

/// Refuses a key file that other users of the machine may read or write: whoever reads
/// it can pose as this server to every tablet and bridge. `chmod 600` (or `640` with the
/// key's group) is what a key wants.
fn refuse_shared_key(key: &Path) -> anyhow::Result<()> {
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(key)
        .with_context(|| format!("--tls-key: cannot read {}", key.display()))?
        .permissions()
        .mode();
    anyhow::ensure!(
        mode & 0o007 == 0,
        "--tls-key: {} may be read by every user of this machine (mode {:o}): \
         make it its owner's alone with `chmod 600 {}`",
        key.display(),
        mode & 0o777,
        key.display()
    );
    Ok(())
}
