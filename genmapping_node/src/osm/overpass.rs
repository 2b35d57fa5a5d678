//! The online tile source: one Overpass API query per tile, OSM XML back.
//!
//! Opt-in only. HTTPS for remote servers; plain HTTP only for a loopback host (a test server)
//! or when explicitly allowed (a depot server on a trusted network). Every request has a
//! timeout, a bounded number of retries with exponential back-off, a response-size limit and a
//! `User-Agent` naming the project, as the Overpass usage policy asks.

use std::collections::HashSet;
use std::io::Read;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use super::extract::{self, Extract};
use super::tile_error::TileError;
use super::tiles::TileId;

/// `User-Agent` of every request: project, version and where to find it.
pub const USER_AGENT: &str = concat!(
    "genmapping/",
    env!("CARGO_PKG_VERSION"),
    " (+https://example.invalid/genmapping)"
);

/// Settings of the Overpass source.
#[derive(Debug, Clone, PartialEq)]
pub struct OverpassConfig {
    /// The interpreter endpoint, e.g. `https://overpass.example/api/interpreter`.
    pub url: String,
    /// Limit on one whole request (connect, send, receive).
    pub timeout: Duration,
    /// Further attempts after a failed one (transport errors, timeouts, HTTP 429 and 5xx).
    pub retries: u32,
    /// Wait before the first retry; doubled for each further one.
    pub backoff: Duration,
    /// Largest accepted response body in bytes.
    pub max_response_bytes: u64,
    /// Allow `http://` to a host that is not loopback (e.g. a depot server).
    pub allow_plain_http: bool,
}

impl OverpassConfig {
    /// A config for `url` with the default limits.
    pub fn new(url: impl Into<String>) -> Self {
        Self {
            url: url.into(),
            timeout: Duration::from_secs(30),
            retries: 2,
            backoff: Duration::from_millis(500),
            max_response_bytes: 32 << 20,
            allow_plain_http: false,
        }
    }
}

/// The Overpass QL query for the highways of `tile` and all their nodes.
pub fn tile_query(tile: TileId) -> String {
    let b = tile.bbox();
    // Rounded outwards to OSM's 1e-7°, so the box asked for never falls short of the tile.
    let down = |v: f64| (v * 1e7).floor() / 1e7;
    let up = |v: f64| (v * 1e7).ceil() / 1e7;
    format!(
        "[out:xml];(way[\"highway\"]({:.7},{:.7},{:.7},{:.7});>;);out;",
        down(b.south),
        down(b.west),
        up(b.north),
        up(b.east)
    )
}

/// The host part of an http(s) URL, without brackets for IPv6.
fn url_host(url: &str) -> Option<(&str, &str)> {
    let (scheme, rest) = url.split_once("://")?;
    let authority = rest.split(['/', '?', '#']).next()?;
    let hostport = authority.rsplit('@').next()?;
    let host = if let Some(v6) = hostport.strip_prefix('[') {
        v6.split(']').next()?
    } else {
        hostport.split(':').next()?
    };
    (!host.is_empty()).then_some((scheme, host))
}

fn is_loopback(host: &str) -> bool {
    host.eq_ignore_ascii_case("localhost")
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// A client for one Overpass endpoint.
#[derive(Debug, Clone)]
pub struct OverpassClient {
    agent: ureq::Agent,
    config: OverpassConfig,
}

/// A checked Overpass response: the bytes (for the cache) and the ways read from them.
#[derive(Debug, Clone)]
pub(crate) struct Fetched {
    pub bytes: Vec<u8>,
    pub extract: Extract,
}

/// Whether `url` may be used as an Overpass endpoint: https, or http to a loopback host (to
/// any host with `allow_plain_http`); the error says why not.
pub fn check_url(url: &str, allow_plain_http: bool) -> Result<(), &'static str> {
    let (scheme, host) = url_host(url).ok_or("not an http(s) URL")?;
    match scheme.to_ascii_lowercase().as_str() {
        "https" => Ok(()),
        "http" if is_loopback(host) || allow_plain_http => Ok(()),
        "http" => {
            Err("plain http to a remote host; use https (or allow plain http for a depot server)")
        }
        _ => Err("scheme is neither https nor http"),
    }
}

impl OverpassClient {
    /// A client for `config`; refuses a URL that is not https (or allowed plain http).
    pub fn new(config: OverpassConfig) -> Result<Self, TileError> {
        let bad = |reason: &str| TileError::BadUrl {
            url: config.url.clone(),
            reason: reason.to_owned(),
        };
        check_url(&config.url, config.allow_plain_http).map_err(bad)?;
        let (scheme, _) = url_host(&config.url).ok_or_else(|| bad("not an http(s) URL"))?;
        if config.timeout.is_zero() {
            return Err(bad("the timeout is zero"));
        }
        let agent = ureq::AgentBuilder::new()
            .timeout(config.timeout)
            .user_agent(USER_AGENT)
            // An https endpoint must not be redirected to plain http.
            .https_only(scheme.eq_ignore_ascii_case("https"))
            .redirects(3)
            .build();
        Ok(Self { agent, config })
    }

    /// The settings.
    pub fn config(&self) -> &OverpassConfig {
        &self.config
    }

    /// Fetches `tile` and checks that the answer is OSM XML, retrying transient failures;
    /// `stop` cuts a back-off wait short (shutdown).
    pub(crate) fn fetch(
        &self,
        tile: TileId,
        highways: &HashSet<String>,
        stop: &Arc<AtomicBool>,
    ) -> Result<Fetched, TileError> {
        let query = tile_query(tile);
        let mut attempt = 0;
        loop {
            match self.fetch_once(tile, &query, highways) {
                Ok(f) => return Ok(f),
                Err((err, transient)) => {
                    if !transient || attempt >= self.config.retries {
                        return Err(err);
                    }
                    let wait = self.config.backoff * 2u32.saturating_pow(attempt);
                    tracing::debug!(%tile, error = %err, ?wait, "Overpass request failed, retrying");
                    attempt += 1;
                    if !sleep_unless(stop, wait) {
                        return Err(err);
                    }
                }
            }
        }
    }

    /// One attempt; the flag says whether trying again may help.
    fn fetch_once(
        &self,
        tile: TileId,
        query: &str,
        highways: &HashSet<String>,
    ) -> Result<Fetched, (TileError, bool)> {
        let url = &self.config.url;
        let http = |reason: String, transient| {
            (
                TileError::Http {
                    tile,
                    url: url.clone(),
                    reason,
                },
                transient,
            )
        };
        let started = Instant::now();
        let resp = match self.agent.post(url).send_form(&[("data", query)]) {
            Ok(r) => r,
            Err(ureq::Error::Status(code, r)) => {
                let transient = code == 429 || code >= 500;
                return Err(http(format!("HTTP {code} {}", r.status_text()), transient));
            }
            Err(ureq::Error::Transport(t)) => return Err(http(t.to_string(), true)),
        };
        let limit = self.config.max_response_bytes;
        if let Some(len) = resp
            .header("Content-Length")
            .and_then(|v| v.trim().parse::<u64>().ok())
            && len > limit
        {
            return Err((
                TileError::TooLarge {
                    tile,
                    url: url.clone(),
                    limit,
                },
                false,
            ));
        }
        let mut bytes = Vec::new();
        resp.into_reader()
            .take(limit + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| http(format!("reading the response: {e}"), true))?;
        if bytes.len() as u64 > limit {
            return Err((
                TileError::TooLarge {
                    tile,
                    url: url.clone(),
                    limit,
                },
                false,
            ));
        }
        let extract = check_response(tile, url, &bytes, highways).map_err(|e| (e, false))?;
        tracing::debug!(
            %tile,
            bytes = bytes.len(),
            ways = extract.ways.len(),
            ms = started.elapsed().as_millis() as u64,
            "Overpass tile fetched"
        );
        Ok(Fetched { bytes, extract })
    }
}

/// Parses an Overpass answer; refuses anything that is not OSM XML, and OSM XML that carries an
/// Overpass runtime error (which comes with HTTP 200 and would otherwise read as an empty tile).
pub(crate) fn check_response(
    tile: TileId,
    url: &str,
    bytes: &[u8],
    highways: &HashSet<String>,
) -> Result<Extract, TileError> {
    let label = Path::new(url);
    let extract =
        extract::parse_xml(label, bytes, highways).map_err(|source| TileError::Parse {
            tile,
            origin: url.to_owned(),
            source: Box::new(source),
        })?;
    if let Some(i) = find(bytes, b"<remark>") {
        let rest = &bytes[i + 8..];
        let text = &rest[..find(rest, b"</remark>").unwrap_or(rest.len()).min(300)];
        let text = String::from_utf8_lossy(text).trim().to_owned();
        if text.contains("error") {
            return Err(TileError::Http {
                tile,
                url: url.to_owned(),
                reason: format!("Overpass reported: {text}"),
            });
        }
    }
    Ok(extract)
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Sleeps `d` in short slices; false when `stop` was raised meanwhile.
pub(crate) fn sleep_unless(stop: &AtomicBool, d: Duration) -> bool {
    let end = Instant::now() + d;
    loop {
        if stop.load(Ordering::Relaxed) {
            return false;
        }
        let now = Instant::now();
        if now >= end {
            return true;
        }
        std::thread::sleep((end - now).min(Duration::from_millis(20)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_query_names_the_tile_bbox_south_west_north_east() {
        let q = tile_query(TileId::new(15, 18653, 9484).unwrap());
        assert_eq!(
            q,
            "[out:xml];(way[\"highway\"](60.1688416,24.9279785,60.1743063,24.9389649);>;);out;"
        );
    }

    #[test]
    fn only_https_or_loopback_http_is_accepted() {
        let ok = |u: &str| OverpassClient::new(OverpassConfig::new(u)).is_ok();
        assert!(ok("https://overpass.example/api/interpreter"));
        assert!(ok("http://127.0.0.1:8080/api/interpreter"));
        assert!(ok("http://[::1]:8080/x"));
        assert!(ok("http://localhost/x"));
        assert!(!ok("http://overpass.example/api/interpreter"));
        assert!(!ok("ftp://127.0.0.1/x"));
        assert!(!ok("127.0.0.1:80"));
        let mut depot = OverpassConfig::new("http://depot.lan/api");
        depot.allow_plain_http = true;
        assert!(OverpassClient::new(depot).is_ok());
        assert!(USER_AGENT.starts_with("genmapping/0."));
    }

    #[test]
    fn runtime_errors_and_html_are_refused() {
        let t = TileId::new(15, 1, 1).unwrap();
        let hw: HashSet<String> = ["primary".to_string()].into_iter().collect();
        let remark =
            b"<osm version=\"0.6\"><remark> runtime error: Query timed out </remark></osm>";
        let e = check_response(t, "u", remark, &hw).unwrap_err();
        assert!(e.to_string().contains("runtime error"), "{e}");
        let html = b"<html><body>Too many requests</body></html>";
        let e = check_response(t, "u", html, &hw).unwrap_err();
        assert!(e.to_string().contains("expected <osm>"), "{e}");
        assert!(check_response(t, "u", b"<osm version=\"0.6\"></osm>", &hw).is_ok());
    }
}
