//! The server's routes, as a function from a request path to a reply (no sockets here, so
//! every route is tested directly): the page and its pinned scripts, `/api/manifest`,
//! `/api/tile/ID?faces=N` (a display buffer, see `display`) and `/api/edges`.

use super::assets::asset;
use super::display::{display_mesh, encode};
use super::edges::{classify, encode as encode_edges};
use super::source::{Refusal, Source};
use glam::DVec3;
use serde_json::Value;

/// What the server sends back.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub status: u16,
    pub content_type: &'static str,
    pub body: Vec<u8>,
}

impl Reply {
    fn ok(content_type: &'static str, body: Vec<u8>) -> Reply {
        Reply {
            status: 200,
            content_type,
            body,
        }
    }
}

impl From<Refusal> for Reply {
    fn from(r: Refusal) -> Reply {
        Reply {
            status: r.status,
            content_type: "text/plain; charset=utf-8",
            body: (r.message + "\n").into_bytes(),
        }
    }
}

/// Faces drawn of one tile when the page does not say.
const DEFAULT_TILE_FACES: usize = 1_000_000;

/// Answers one GET.
pub fn respond(source: &Source, url: &str) -> Reply {
    let (path, query) = url.split_once('?').unwrap_or((url, ""));
    let result = match path {
        "/" | "/index.html" => static_file("index.html"),
        "/api/manifest" => source
            .manifest()
            .map(|m| Reply::ok("application/json", serde_json::to_vec(&m).expect("json"))),
        "/api/edges" => edges(source, query),
        "/api/clock" => Ok(Reply::ok("text/plain", clock_us().to_string().into_bytes())),
        _ => match (
            path.strip_prefix("/assets/"),
            path.strip_prefix("/api/tile/"),
        ) {
            (Some(name), _) => static_file(name),
            (_, Some(id)) => tile(source, id, query),
            _ => Err(not_found(path)),
        },
    };
    result.unwrap_or_else(Reply::from)
}

/// Microseconds on the server's monotonic clock: the page times its frames against it, since a
/// headless browser run on virtual time has a page clock that does not move while it draws.
fn clock_us() -> u128 {
    static START: std::sync::OnceLock<std::time::Instant> = std::sync::OnceLock::new();
    START
        .get_or_init(std::time::Instant::now)
        .elapsed()
        .as_micros()
}

fn not_found(what: &str) -> Refusal {
    Refusal {
        status: 404,
        message: format!("not found: {what}"),
    }
}

fn static_file(name: &str) -> Result<Reply, Refusal> {
    let (content_type, body) = asset(name).ok_or_else(|| not_found(name))?;
    Ok(Reply::ok(content_type, body.to_vec()))
}

fn origin(manifest: &Value) -> DVec3 {
    let o = &manifest["grid"]["origin"];
    DVec3::from(std::array::from_fn::<f64, 3, _>(|k| {
        o[k].as_f64().unwrap_or(0.0)
    }))
}

fn tile(source: &Source, id: &str, query: &str) -> Result<Reply, Refusal> {
    let id: u64 = id.parse().map_err(|_| not_found(id))?;
    let max_faces = query_number(query, "faces=").unwrap_or(DEFAULT_TILE_FACES);
    let manifest = source.manifest()?;
    let t = source.tile(&manifest, id)?;
    let d = display_mesh(&t.vertices, &t.faces, &t.tags, origin(&manifest), max_faces);
    Ok(Reply::ok("application/octet-stream", encode(&d)))
}

/// Segments drawn of each kind when the page does not say: a scan with holes everywhere has
/// millions of boundary edges, more than a browser draws smoothly.
const DEFAULT_MAX_SEGMENTS: usize = 400_000;

fn edges(source: &Source, query: &str) -> Result<Reply, Refusal> {
    let max = query_number(query, "max=").unwrap_or(DEFAULT_MAX_SEGMENTS);
    let manifest = source.manifest()?;
    let tiles = source.final_tile_edges(&manifest)?;
    let refs: Vec<_> = tiles.iter().map(|(i, e)| (*i, e.as_ref())).collect();
    let (b, n) = classify(&refs, origin(&manifest));
    Ok(Reply::ok(
        "application/octet-stream",
        encode_edges(&b, &n, max),
    ))
}

fn query_number(query: &str, key: &str) -> Option<usize> {
    query
        .split('&')
        .find_map(|kv| kv.strip_prefix(key))
        .and_then(|n| n.parse().ok())
}
