//! What every request must be and every answer carries, whatever the route.
//!
//! A request must name this server in its `Host`: an IP address (which DNS rebinding
//! cannot forge: the attacker's page would have to be served from that very address),
//! `localhost`, the machine's own name, the name it listens on, or one of
//! `WHEELGRID_ALLOWED_HOSTS`. Any other name is answered 421, so a page on some other
//! site whose name an attacker points at the farm PC cannot reach the sign-in form. A
//! request must name exactly one host: one without a `Host` (an HTTP/1.0 client's) or
//! with two, or whose `Host` is not text, is answered 400, since which name it meant is
//! then the guess of whoever reads it next (docs/security.md).
//!
//! Every answer carries a Content Security Policy with no inline script and no framing,
//! `nosniff`, a `same-origin` referrer policy, and — unless the route set its own —
//! `Cache-Control: no-store`, so no signed-in page or API answer is kept by a shared
//! cache or the browser's history.

use axum::body::Body;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::net::IpAddr;
use std::sync::Arc;

/// The policy of every page: scripts, styles, images and connections from this server
/// only, no inline script, no plugins, and no other site may frame it.
pub(crate) const CONTENT_SECURITY_POLICY: &str = "default-src 'self'; script-src 'self'; style-src 'self'; \
     img-src 'self' data:; connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; \
     frame-ancestors 'none'";

/// The names a request's `Host` may carry besides IP addresses.
#[derive(Debug, Clone, Default)]
pub struct AllowedHosts {
    names: Arc<Vec<String>>,
}

impl AllowedHosts {
    /// `localhost`, the machine's name (and `NAME.local`), and `extra` (the listen
    /// address's host, `WHEELGRID_ALLOWED_HOSTS`).
    pub fn new(extra: impl IntoIterator<Item = String>) -> AllowedHosts {
        let mut names = vec!["localhost".to_string()];
        if let Some(machine) = machine_name() {
            names.push(format!("{machine}.local"));
            names.push(machine);
        }
        names.extend(
            extra
                .into_iter()
                .map(|n| n.trim().trim_end_matches('.').to_lowercase())
                .filter(|n| !n.is_empty()),
        );
        AllowedHosts {
            names: Arc::new(names),
        }
    }

    /// Whether `host` (a `Host` header, maybe with a port) names this server.
    pub(crate) fn allows(&self, host: &str) -> bool {
        let name = strip_port(host).trim_end_matches('.').to_lowercase();
        let bare = name.trim_start_matches('[').trim_end_matches(']');
        bare.parse::<IpAddr>().is_ok() || self.names.contains(&name)
    }
}

/// `host:port` or `[v6]:port` without its port.
fn strip_port(host: &str) -> &str {
    if host.starts_with('[') {
        return host
            .split(']')
            .next()
            .map_or(host, |h| &host[..h.len() + 1]);
    }
    match host.rsplit_once(':') {
        Some((name, port)) if port.bytes().all(|b| b.is_ascii_digit()) && !name.contains(':') => {
            name
        }
        _ => host,
    }
}

/// The machine's own name, as the kernel has it.
fn machine_name() -> Option<String> {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .ok()
        .map(|n| n.trim().to_lowercase())
        .filter(|n| !n.is_empty())
}

/// The client's address: the TCP peer's, or, behind a TLS proxy and only when the peer is
/// that proxy (`proxies`: loopback by default, `WHEELGRID_TRUSTED_PROXIES` when set), the
/// last entry of `X-Forwarded-For` — the one the proxy itself appended; what came before
/// it is whatever the client sent and proves nothing. A peer that is not a trusted proxy
/// gets its own address whatever it sends (docs/security.md, V6).
pub(crate) fn client_addr(
    peer: IpAddr,
    headers: &axum::http::HeaderMap,
    proxies: Option<&TrustedProxies>,
) -> IpAddr {
    if !proxies.is_some_and(|p| p.trusts(peer)) {
        return peer;
    }
    headers
        .get_all("x-forwarded-for")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .last()
        .and_then(|a| a.trim().parse().ok())
        .unwrap_or(peer)
}

/// The peers whose `X-Forwarded-For` is believed behind a TLS proxy.
#[derive(Debug, Clone, Default)]
pub struct TrustedProxies {
    /// Empty: loopback addresses only (a proxy on this machine).
    addresses: Arc<Vec<IpAddr>>,
}

impl TrustedProxies {
    /// These addresses; none given means the loopback ones.
    pub fn new(addresses: Vec<IpAddr>) -> TrustedProxies {
        TrustedProxies {
            addresses: Arc::new(addresses),
        }
    }

    /// Whether `peer` is one (an IPv4 peer on an IPv6 socket counts as itself).
    pub(crate) fn trusts(&self, peer: IpAddr) -> bool {
        let peer = match peer {
            IpAddr::V6(v6) => v6.to_ipv4_mapped().map_or(peer, IpAddr::V4),
            v4 => v4,
        };
        match self.addresses.is_empty() {
            true => peer.is_loopback(),
            false => self.addresses.contains(&peer),
        }
    }
}

/// Middleware: 403 for a request that would change something (any method but GET, HEAD
/// and OPTIONS) that a browser says comes from another site: `Sec-Fetch-Site` other than
/// `same-origin` (or `none`, a user's own navigation), or an `Origin` that is not this
/// very `Host`. `same-site` is refused too: a sibling host is where cookies are tossed
/// from. A request with neither header is not a browser's (a script, the bridge, curl)
/// and passes; every browser the pages support sends `Origin` on a form's POST
/// (docs/security.md, V3/V4/V10).
pub(crate) async fn check_origin(request: Request, next: Next) -> Response {
    use axum::http::Method;
    if matches!(
        *request.method(),
        Method::GET | Method::HEAD | Method::OPTIONS
    ) {
        return next.run(request).await;
    }
    if let Some(why) = cross_site(&request) {
        tracing::warn!(
            why,
            path = request.uri().path(),
            "a cross-site request was refused"
        );
        let body = serde_json::json!({"error": {"code": "forbidden", "message": format!(
            "a request that changes something must come from this site's own pages ({why})"
        ), "details": []}});
        return (StatusCode::FORBIDDEN, axum::Json(body)).into_response();
    }
    next.run(request).await
}

/// Why a request is another site's, if a browser said it is.
fn cross_site(request: &Request) -> Option<String> {
    let headers = request.headers();
    if let Some(site) = headers.get("sec-fetch-site") {
        let site = site.to_str().unwrap_or("?");
        if !matches!(site, "same-origin" | "none") {
            return Some(format!("Sec-Fetch-Site: {site}"));
        }
    }
    let origin = headers.get(header::ORIGIN)?;
    let origin = origin.to_str().unwrap_or("?").to_ascii_lowercase();
    let host = headers
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .map(str::to_string)
        .or_else(|| request.uri().authority().map(|a| a.to_string()))
        .unwrap_or_default()
        .to_ascii_lowercase();
    let authority = origin
        .strip_prefix("https://")
        .or_else(|| origin.strip_prefix("http://"));
    match authority {
        Some(authority) if !host.is_empty() && authority == host => None,
        _ => Some(format!("Origin: {origin} for Host: {host}")),
    }
}

/// Middleware: 400 for a request that does not name exactly one host, 421 for a `Host`
/// that does not name this server.
pub(crate) async fn check_host(
    State(allowed): State<AllowedHosts>,
    request: Request,
    next: Next,
) -> Response {
    let mut hosts = request.headers().get_all(header::HOST).iter();
    let host = match (hosts.next(), hosts.next()) {
        (Some(_), Some(_)) => return no_host("a request carries one Host header, not several"),
        (Some(value), None) => match value.to_str() {
            Ok(text) if !text.trim().is_empty() => text.to_string(),
            _ => return no_host("the Host header must be the server's name or address"),
        },
        // HTTP/2 names the host in the request's authority.
        (None, _) => match request.uri().authority() {
            Some(authority) => authority.to_string(),
            None => return no_host("a request must name the server in a Host header"),
        },
    };
    // An absolute request line names a host too: both must name this server.
    let authority = request.uri().authority().map(|a| a.to_string());
    for name in std::iter::once(&host).chain(authority.as_ref()) {
        if !allowed.allows(name) {
            tracing::warn!(host = name, "a request for another host name was refused");
            let body = serde_json::json!({"error": {"code": "misdirected", "message": format!(
                "this server does not answer to the name '{name}'; add it to WHEELGRID_ALLOWED_HOSTS if it is this server's"
            ), "details": []}});
            return (StatusCode::MISDIRECTED_REQUEST, axum::Json(body)).into_response();
        }
    }
    next.run(request).await
}

/// The answer to a request that names no single host.
fn no_host(message: &str) -> Response {
    let body =
        serde_json::json!({"error": {"code": "bad_request", "message": message, "details": []}});
    (StatusCode::BAD_REQUEST, axum::Json(body)).into_response()
}

/// Middleware: the security headers of every answer; `tls` adds HSTS (a year, for the
/// server's own name only).
pub(crate) async fn security_headers(
    State(tls): State<bool>,
    request: Request<Body>,
    next: Next,
) -> Response {
    let mut response = next.run(request).await;
    let headers = response.headers_mut();
    if tls {
        headers.insert(
            header::STRICT_TRANSPORT_SECURITY,
            HeaderValue::from_static("max-age=31536000"),
        );
    }
    let set = |headers: &mut axum::http::HeaderMap, name, value: &'static str| {
        headers.insert(name, HeaderValue::from_static(value));
    };
    set(
        headers,
        header::CONTENT_SECURITY_POLICY,
        CONTENT_SECURITY_POLICY,
    );
    set(headers, header::X_CONTENT_TYPE_OPTIONS, "nosniff");
    set(headers, header::X_FRAME_OPTIONS, "DENY");
    set(headers, header::REFERRER_POLICY, "same-origin");
    if !headers.contains_key(header::CACHE_CONTROL) {
        set(headers, header::CACHE_CONTROL, "no-store");
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_trusted_proxys_forwarded_address_is_believed_and_only_its_own_entry() {
        let mut headers = axum::http::HeaderMap::new();
        headers.append("x-forwarded-for", "203.0.113.7, 10.0.0.5".parse().unwrap());
        headers.append("x-forwarded-for", "10.0.0.6".parse().unwrap());
        let loopback: IpAddr = "127.0.0.1".parse().unwrap();
        let lan: IpAddr = "192.168.1.50".parse().unwrap();
        let local = TrustedProxies::default();
        // The proxy's own entry is the last one; the client's own claims before it count
        // for nothing.
        assert_eq!(
            client_addr(loopback, &headers, Some(&local)).to_string(),
            "10.0.0.6"
        );
        // A peer that is not the proxy is its own client, whatever it forwards.
        assert_eq!(client_addr(lan, &headers, Some(&local)), lan);
        assert_eq!(
            client_addr(loopback, &headers, None),
            loopback,
            "no proxy configured"
        );
        let haproxy = TrustedProxies::new(vec![lan]);
        assert_eq!(
            client_addr(lan, &headers, Some(&haproxy)).to_string(),
            "10.0.0.6"
        );
        assert_eq!(client_addr(loopback, &headers, Some(&haproxy)), loopback);
        let mapped: IpAddr = "::ffff:192.168.1.50".parse().unwrap();
        assert!(haproxy.trusts(mapped));
    }

    #[test]
    fn a_browsers_cross_site_changes_are_told_from_its_own_and_from_scripts() {
        let check = |headers: &[(&str, &str)]| {
            let mut request = Request::builder().method("POST").uri("/login");
            for (name, value) in headers {
                request = request.header(*name, *value);
            }
            cross_site(&request.body(Body::empty()).unwrap()).is_none()
        };
        let host = ("host", "farm-pc:8080");
        assert!(check(&[host]), "a script sends neither header");
        assert!(check(&[
            host,
            ("origin", "http://farm-pc:8080"),
            ("sec-fetch-site", "same-origin")
        ]));
        assert!(
            check(&[host, ("origin", "https://FARM-PC:8080")]),
            "behind a TLS proxy"
        );
        assert!(!check(&[host, ("origin", "http://evil.example")]));
        assert!(!check(&[host, ("origin", "http://farm-pc:8081")]));
        assert!(!check(&[host, ("origin", "null")]));
        assert!(!check(&[host, ("sec-fetch-site", "cross-site")]));
        assert!(
            !check(&[host, ("sec-fetch-site", "same-site")]),
            "a sibling host"
        );
    }

    #[test]
    fn hosts_are_addresses_or_names_of_this_machine() {
        let allowed = AllowedHosts::new(["farm-pc.example".to_string()]);
        for good in [
            "127.0.0.1:8080",
            "192.168.1.20",
            "[::1]:8080",
            "localhost:8080",
            "LOCALHOST",
            "farm-pc.example:8080",
            "farm-pc.example.",
        ] {
            assert!(allowed.allows(good), "{good}");
        }
        for bad in [
            "evil.example",
            "evil.example:8080",
            "127.0.0.1.evil.example",
            "farm-pc.example.evil",
        ] {
            assert!(!allowed.allows(bad), "{bad}");
        }
    }
}
