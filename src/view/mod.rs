//! `circmesh view DIR|MESH`: a local web viewer. A small HTTP server (tiny_http) serves a
//! page with three.js that polls a `--stream DIR` run's manifest and adds each finalised tile
//! as it appears, or shows one finished mesh file. Bound to 127.0.0.1 unless told otherwise;
//! only the page, its pinned scripts and the files the manifest lists are served.

mod assets;
pub mod display;
pub mod edges;
pub mod routes;
pub mod source;

use source::Source;
use std::net::{IpAddr, SocketAddr};
use std::path::Path;
use std::sync::Arc;

/// A viewer ready to serve.
pub struct Viewer {
    server: tiny_http::Server,
    source: Arc<Source>,
}

impl Viewer {
    /// Opens `path` (a stream directory or a mesh file) and binds the server; port 0 lets the
    /// system choose one.
    pub fn bind(path: &Path, ip: IpAddr, port: u16) -> Result<Viewer, String> {
        let source = Arc::new(Source::open(path)?);
        let addr = SocketAddr::new(ip, port);
        let server =
            tiny_http::Server::http(addr).map_err(|e| format!("cannot listen on {addr}: {e}"))?;
        Ok(Viewer { server, source })
    }

    /// The address to open in a browser.
    pub fn url(&self) -> String {
        match self.server.server_addr() {
            tiny_http::ListenAddr::IP(a) => format!("http://{a}/"),
            #[allow(unreachable_patterns)]
            other => format!("{other}"),
        }
    }

    /// Answers requests until the process ends, each on its own thread (tile reads take a
    /// while; the page asks for several at once).
    pub fn serve(self) {
        for request in self.server.incoming_requests() {
            let source = self.source.clone();
            std::thread::spawn(move || answer(&source, request));
        }
    }
}

fn answer(source: &Source, request: tiny_http::Request) {
    let reply = match request.method() {
        tiny_http::Method::Get | tiny_http::Method::Head => routes::respond(source, request.url()),
        _ => routes::Reply {
            status: 405,
            content_type: "text/plain; charset=utf-8",
            body: b"only GET\n".to_vec(),
        },
    };
    let header = |k: &str, v: &str| tiny_http::Header::from_bytes(k, v).expect("ascii header");
    let response = tiny_http::Response::from_data(reply.body)
        .with_status_code(reply.status)
        .with_header(header("Content-Type", reply.content_type))
        .with_header(header("Cache-Control", "no-store"));
    // a browser that went away is not the server's problem
    let _ = request.respond(response);
}
