//! A hand-written Overpass API stand-in for the tests: an HTTP server on 127.0.0.1 that answers
//! `way["highway"](S,W,N,E)` queries with the ways of a map cut to the box, as OSM XML, or
//! with the faults a real server shows (slow, 500, truncated, HTML, not OSM), and that can be
//! stopped (connections refused) to play a server that is gone.
//!
//! Only 127.0.0.1 is ever bound: no test that uses it contacts anything off this machine.

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use genmapping::osm::OsmWay;

/// What the stand-in server does with the next requests.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// Answers with the ways in the query's box.
    Ok,
    /// Waits this long, then answers with an empty document.
    Sleep(Duration),
    /// HTTP 500.
    Status500,
    /// The first half of the right answer.
    Truncated,
    /// A rate-limit page in HTML.
    Html,
    /// Well-formed XML that is not OSM.
    NotOsm,
}

/// The running stand-in.
pub struct Server {
    /// Its interpreter URL, `http://127.0.0.1:<port>/api/interpreter`.
    pub url: String,
    mode: Arc<Mutex<Mode>>,
    /// Requests accepted so far.
    pub requests: Arc<AtomicUsize>,
    /// The User-Agent of each request.
    pub agents: Arc<Mutex<Vec<String>>>,
    /// The box (S, W, N, E) of each query answered.
    pub boxes: Arc<Mutex<Vec<[f64; 4]>>>,
    stop: Arc<AtomicBool>,
}

impl Server {
    /// Starts serving `ways` on a free port of 127.0.0.1.
    pub fn start(ways: Vec<OsmWay>) -> Self {
        let ways = Arc::new(ways);
        let listener = TcpListener::bind("127.0.0.1:0").expect("binding 127.0.0.1");
        let url = format!(
            "http://127.0.0.1:{}/api/interpreter",
            listener.local_addr().expect("local address").port()
        );
        // Non-blocking accepts, so that `stop` can close the socket: a stopped server
        // refuses connections like one that is gone.
        listener
            .set_nonblocking(true)
            .expect("non-blocking listener");
        let mode = Arc::new(Mutex::new(Mode::Ok));
        let requests = Arc::new(AtomicUsize::new(0));
        let agents = Arc::new(Mutex::new(Vec::new()));
        let boxes = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let (m, r, a, b, st) = (
            mode.clone(),
            requests.clone(),
            agents.clone(),
            boxes.clone(),
            stop.clone(),
        );
        std::thread::spawn(move || {
            while !st.load(Ordering::SeqCst) {
                match listener.accept() {
                    Ok((s, _)) => {
                        let _ = s.set_nonblocking(false);
                        r.fetch_add(1, Ordering::SeqCst);
                        let (ways, mode, agents, boxes) =
                            (ways.clone(), *m.lock().unwrap(), a.clone(), b.clone());
                        std::thread::spawn(move || handle(s, &ways, mode, &agents, &boxes));
                    }
                    Err(_) => std::thread::sleep(Duration::from_millis(5)),
                }
            }
        });
        Self {
            url,
            mode,
            requests,
            agents,
            boxes,
            stop,
        }
    }

    /// Sets what the next requests get.
    pub fn set(&self, m: Mode) {
        *self.mode.lock().unwrap() = m;
    }

    /// Closes the socket for good: further connections are refused.
    pub fn stop(&self) {
        self.stop.store(true, Ordering::SeqCst);
        // The accept loop sleeps at most 5 ms between looks at the flag.
        std::thread::sleep(Duration::from_millis(50));
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
    }
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < b.len() => {
                let hex = std::str::from_utf8(&b[i + 1..i + 3]).unwrap();
                out.push(u8::from_str_radix(hex, 16).unwrap());
                i += 2;
            }
            c => out.push(c),
        }
        i += 1;
    }
    String::from_utf8(out).unwrap()
}

/// S, W, N, E from `way["highway"](S,W,N,E)` of an Overpass query.
fn query_bbox(q: &str) -> [f64; 4] {
    let inner = q
        .split("way[\"highway\"](")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .unwrap_or_else(|| panic!("no bbox in {q}"));
    let v: Vec<f64> = inner
        .split(',')
        .map(|x| x.trim().parse().unwrap())
        .collect();
    [v[0], v[1], v[2], v[3]]
}

/// The ways with a segment whose lat/lon box overlaps the bbox, and their nodes, as OSM XML
/// (written here independently of the library's writer).
pub fn cut_xml(ways: &[OsmWay], [s, w, n, e]: [f64; 4]) -> String {
    let mut nodes = std::collections::BTreeMap::new();
    let mut body = String::new();
    for way in ways {
        let hit = way.coords.windows(2).any(|p| {
            let (la0, la1) = (
                p[0].lat_deg.min(p[1].lat_deg),
                p[0].lat_deg.max(p[1].lat_deg),
            );
            let (lo0, lo1) = (
                p[0].lon_deg.min(p[1].lon_deg),
                p[0].lon_deg.max(p[1].lon_deg),
            );
            la1 >= s && la0 <= n && lo1 >= w && lo0 <= e
        });
        if !hit {
            continue;
        }
        body.push_str(&format!("<way id=\"{}\">", way.id));
        for (id, c) in way.node_ids.iter().zip(&way.coords) {
            nodes.insert(*id, *c);
            body.push_str(&format!("<nd ref=\"{id}\"/>"));
        }
        body.push_str(&format!(
            "<tag k=\"highway\" v=\"{}\"/></way>\n",
            way.highway
        ));
    }
    let mut xml = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<osm version=\"0.6\" generator=\"test\">\n",
    );
    for (id, c) in nodes {
        xml.push_str(&format!(
            "<node id=\"{id}\" lat=\"{:.7}\" lon=\"{:.7}\"/>\n",
            c.lat_deg, c.lon_deg
        ));
    }
    xml.push_str(&body);
    xml.push_str("</osm>\n");
    xml
}

fn respond(mut s: TcpStream, status: &str, ctype: &str, body: &[u8]) {
    let head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {ctype}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    let _ = s.write_all(head.as_bytes());
    let _ = s.write_all(body);
}

fn handle(
    mut s: TcpStream,
    ways: &[OsmWay],
    mode: Mode,
    agents: &Mutex<Vec<String>>,
    boxes: &Mutex<Vec<[f64; 4]>>,
) {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    let head_end = loop {
        let n = s.read(&mut chunk).unwrap_or(0);
        if n == 0 {
            return;
        }
        buf.extend_from_slice(&chunk[..n]);
        if let Some(p) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break p + 4;
        }
    };
    let head = String::from_utf8_lossy(&buf[..head_end]).into_owned();
    let header = |name: &str| {
        head.lines()
            .find(|l| l.to_ascii_lowercase().starts_with(&format!("{name}:")))
            .map(|l| l[name.len() + 1..].trim().to_owned())
    };
    let len: usize = header("content-length").map_or(0, |v| v.parse().unwrap());
    while buf.len() < head_end + len {
        let n = s.read(&mut chunk).unwrap_or(0);
        if n == 0 {
            break;
        }
        buf.extend_from_slice(&chunk[..n]);
    }
    agents
        .lock()
        .unwrap()
        .push(header("user-agent").unwrap_or_default());
    let request_line = head.lines().next().unwrap_or_default();
    let form = if request_line.starts_with("POST") {
        String::from_utf8_lossy(&buf[head_end..]).into_owned()
    } else {
        request_line
            .split_whitespace()
            .nth(1)
            .and_then(|p| p.split_once('?'))
            .map(|(_, q)| q.to_owned())
            .unwrap_or_default()
    };
    let data = form
        .split('&')
        .find_map(|kv| kv.strip_prefix("data="))
        .map(percent_decode)
        .unwrap_or_default();
    match mode {
        Mode::Ok => {
            let bbox = query_bbox(&data);
            boxes.lock().unwrap().push(bbox);
            let xml = cut_xml(ways, bbox);
            respond(s, "200 OK", "application/osm3s+xml", xml.as_bytes());
        }
        Mode::Sleep(d) => {
            std::thread::sleep(d);
            respond(s, "200 OK", "application/osm3s+xml", b"<osm></osm>");
        }
        Mode::Status500 => respond(s, "500 Internal Server Error", "text/plain", b"oops"),
        Mode::Truncated => {
            let xml = cut_xml(ways, query_bbox(&data));
            respond(
                s,
                "200 OK",
                "application/osm3s+xml",
                &xml.as_bytes()[..xml.len() / 2],
            );
        }
        Mode::Html => respond(
            s,
            "200 OK",
            "text/html",
            b"<html><body><h1>429 Too Many Requests</h1></body></html>",
        ),
        Mode::NotOsm => respond(
            s,
            "200 OK",
            "application/xml",
            b"<?xml version=\"1.0\"?><gpx version=\"1.1\"><trk/></gpx>",
        ),
    }
}
