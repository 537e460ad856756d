//! What the bridge's link to the server must be: TLS (`wss://`), unless the server is on
//! this machine or the driver says the link is trusted.
//!
//! The device token and every reading cross the link; over `ws://` anyone on the farm's
//! Wi-Fi could read the token and then feed the server pulses of their own. So a plain
//! link is refused unless its host is loopback or `--trusted-link` is given (a cable, or a
//! network only the implement is on). A `wss://` link checks the server's certificate
//! against the bundled Mozilla roots and, with `--ca-cert`, a farm's own CA or
//! self-signed certificate.

use anyhow::Context as _;
use std::net::IpAddr;
use std::path::Path;
use std::sync::Arc;
use tokio_tungstenite::tungstenite::http::Uri;

/// The TLS settings of `wss://` links: the bundled roots plus those in `ca_cert` (PEM).
pub fn tls_config(ca_cert: Option<&Path>) -> anyhow::Result<Arc<rustls::ClientConfig>> {
    let mut roots = rustls::RootCertStore::empty();
    roots.extend(webpki_roots::TLS_SERVER_ROOTS.iter().cloned());
    if let Some(path) = ca_cert {
        for cert in wheelgrid_tls::certificates(path, "--ca-cert")? {
            roots
                .add(cert)
                .with_context(|| format!("--ca-cert: a certificate in {}", path.display()))?;
        }
    }
    let config = rustls::ClientConfig::builder_with_provider(wheelgrid_tls::crypto_provider())
        .with_safe_default_protocol_versions()
        .context("TLS protocol versions")?
        .with_root_certificates(roots)
        .with_no_client_auth();
    Ok(Arc::new(config))
}

/// Refuses a plain `ws://` link to anything but this machine, unless `trusted`.
pub fn check(url: &str, trusted: bool) -> anyhow::Result<()> {
    let uri: Uri = url
        .parse()
        .with_context(|| format!("--server: '{url}' is not a URL"))?;
    let host = uri.host().unwrap_or_default();
    if uri.scheme_str() == Some("ws") && !trusted && !is_loopback(host) {
        anyhow::bail!(
            "--server: the link to {host} would carry the device token and every reading \
             in clear; use https:// (the server's --tls-cert, or a TLS proxy), or give \
             --trusted-link if this link is a cable or a network only the implement is on"
        );
    }
    Ok(())
}

/// Whether `host` (from a URL) is this machine.
fn is_loopback(host: &str) -> bool {
    let bare = host.trim_start_matches('[').trim_end_matches(']');
    bare.eq_ignore_ascii_case("localhost")
        || bare.parse::<IpAddr>().is_ok_and(|ip| ip.is_loopback())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_links_leave_this_machine_only_when_trusted() {
        for url in [
            "ws://127.0.0.1:8080/api/v1/bridge",
            "ws://127.8.9.10/api/v1/bridge",
            "ws://[::1]:8080/api/v1/bridge",
            "ws://LOCALHOST:8080/api/v1/bridge",
            "wss://farm-pc:8443/api/v1/bridge",
            "wss://192.168.1.20/api/v1/bridge",
        ] {
            assert!(check(url, false).is_ok(), "{url}");
        }
        for url in [
            "ws://farm-pc:8080/api/v1/bridge",
            "ws://192.168.1.20:8080/api/v1/bridge",
            "ws://[fe80::1]:8080/api/v1/bridge",
            "ws://localhost.evil.example/api/v1/bridge",
        ] {
            let refused = check(url, false).expect_err(url).to_string();
            assert!(refused.contains("--trusted-link"), "{refused}");
            assert!(check(url, true).is_ok(), "{url} with --trusted-link");
        }
    }

    #[test]
    fn a_ca_file_without_a_certificate_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("ca.pem");
        std::fs::write(&path, "not a certificate\n").unwrap();
        let refused = format!("{:#}", tls_config(Some(&path)).unwrap_err());
        assert!(
            refused.contains("--ca-cert") && refused.contains("ca.pem"),
            "{refused}"
        );
        assert!(tls_config(None).is_ok());
    }
}
