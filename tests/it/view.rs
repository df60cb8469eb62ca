//! `circmesh view`: the routes serve only the page, its scripts and the tiles a stream's
//! manifest lists; tile buffers hold what the manifest says; the edges drawn are the output
//! mesh's boundary edges; a real server answers over HTTP; and headless Chromium (Debian's
//! `chromium`) shows a run's tiles as they appear and every tile at the end.

use crate::common::cli::{command, mesh_cpu};
use circmesh::view::routes::respond;
use circmesh::view::source::Source;
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};

/// `--model` of the first model: the tiles of its kitten hold faces of several sources (the
/// shipped v2 closes the kitten with confident faces alone).
fn several_sources_model() -> String {
    let m = crate::common::detect::repo(crate::common::detect::HOLE_LEAVING_MODEL);
    m.to_str().unwrap().to_owned()
}

fn kitten() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/kitten.ply")
}

/// The kitten cut open: its points below the middle height, as XYZ (a mesh with a border).
fn open_kitten(dir: &Path) -> PathBuf {
    let pts = circmesh::io::read_points(&kitten()).unwrap().points;
    let mut z: Vec<f64> = pts.iter().map(|p| p[2]).collect();
    z.sort_by(f64::total_cmp);
    let cut = z[z.len() / 2];
    let path = dir.join("open.xyz");
    let text: String = pts
        .iter()
        .filter(|p| p[2] < cut)
        .map(|p| format!("{} {} {}\n", p[0], p[1], p[2]))
        .collect();
    std::fs::write(&path, text).unwrap();
    path
}

fn streamed(input: &Path, dir: &Path, extra: &[&str]) -> PathBuf {
    let out = dir.join("out.ply");
    let stream = dir.join("stream");
    let mut args = vec!["--tile-points", "700", "--stream", stream.to_str().unwrap()];
    args.extend_from_slice(extra);
    let run = mesh_cpu(input, &out, &args);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    stream
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

fn u32_at(b: &[u8], o: usize) -> usize {
    u32::from_le_bytes(b[o..o + 4].try_into().unwrap()) as usize
}

#[test]
fn routes_serve_only_the_page_and_listed_tiles() {
    let tmp = tempfile::tempdir().unwrap();
    let stream = streamed(&kitten(), tmp.path(), &[]);
    let source = Source::open(&stream).unwrap();
    let get = |url: &str| respond(&source, url);
    assert_eq!(get("/").status, 200);
    assert!(String::from_utf8_lossy(&get("/").body).contains("viewer.js"));
    assert_eq!(get("/assets/three.min.js").status, 200);
    for bad in [
        "/../manifest.json",
        "/assets/../Cargo.toml",
        "/assets/%2e%2e/Cargo.toml",
        "/manifest.json",
        "/tile-00000.ply",
        "/api/tile/abc",
        "/api/tile/../../etc/passwd",
        "/api/tile/99999",
    ] {
        assert_eq!(get(bad).status, 404, "{bad}");
    }
    // a hand-edited manifest cannot point the server outside the directory
    std::fs::write(tmp.path().join("secret.ply"), b"secret").unwrap();
    let mut m = manifest(&stream);
    m["tiles"][0]["file"] = "../secret.ply".into();
    m["tiles"][1]["file"] = "/etc/passwd".into();
    std::os::unix::fs::symlink(tmp.path().join("secret.ply"), stream.join("link.ply")).unwrap();
    m["tiles"][2]["file"] = "link.ply".into();
    std::fs::write(
        stream.join("manifest.json"),
        serde_json::to_vec(&m).unwrap(),
    )
    .unwrap();
    for id in 0..3 {
        let r = get(&format!("/api/tile/{id}"));
        assert_eq!(
            r.status,
            403,
            "tile {id}: {}",
            String::from_utf8_lossy(&r.body)
        );
        assert!(!String::from_utf8_lossy(&r.body).contains("secret\n"));
    }
    assert_eq!(get("/api/tile/3").status, 200);
    assert_eq!(
        get("/api/edges").status,
        403,
        "edges read every listed file"
    );
}

#[test]
fn tile_buffers_hold_the_manifest_counts_and_decimate_on_request() {
    let tmp = tempfile::tempdir().unwrap();
    let stream = streamed(&kitten(), tmp.path(), &[]);
    let source = Source::open(&stream).unwrap();
    let m = manifest(&stream);
    let tiles = m["tiles"].as_array().unwrap();
    assert!(tiles.len() >= 4);
    for t in tiles {
        let r = respond(&source, &format!("/api/tile/{}", t["id"]));
        assert_eq!(r.status, 200);
        let b = r.body;
        assert_eq!(&b[..4], b"CMV2");
        let (nv, nf) = (u32_at(&b, 4), u32_at(&b, 8));
        assert_eq!(nv, t["vertices"].as_u64().unwrap() as usize);
        assert_eq!(nf, t["faces"].as_u64().unwrap() as usize);
        assert_eq!(b.len(), HEADER + 12 * nv + 12 * nf);
        let idx = HEADER + 12 * nv;
        assert!((0..3 * nf).all(|i| u32_at(&b, idx + 4 * i) < nv));
    }
    let full = tiles[0]["faces"].as_u64().unwrap() as usize;
    let r = respond(&source, &format!("/api/tile/0?faces={}", full / 4));
    let nf = u32_at(&r.body, 8);
    assert!(nf <= full / 4 && nf > full / 40, "{nf} of {full}");
    let full_sent: usize = (0..5).map(|s| u32_at(&r.body, 32 + 4 * s)).sum();
    assert_eq!(full_sent, full, "the full count travels along");
}

/// Display header: magic, vertex and face counts, drawn and full faces per source (5 each).
const HEADER: usize = 12 + 8 * 5;

/// The numbers after "faces by source:" in a `-v` run's stderr.
fn sources_reported(stderr: &str) -> [usize; 4] {
    let line = stderr
        .lines()
        .find_map(|l| l.split("faces by source: ").nth(1))
        .unwrap_or_else(|| panic!("no source line in {stderr}"));
    let n: Vec<usize> = line
        .split(", ")
        .map(|kv| kv.rsplit(' ').next().unwrap().parse().unwrap())
        .collect();
    n.try_into().unwrap()
}

#[test]
fn tile_buffers_count_faces_by_the_source_the_run_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let stream = tmp.path().join("stream");
    let out = tmp.path().join("out.ply");
    let run = command()
        .args([
            "mesh",
            kitten().to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .args(["--backend", "cpu", "-v", "--tile-points", "700"])
        .args(["--model", &several_sources_model()])
        .args(["--stream", stream.to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{err}");
    let reported = sources_reported(&err);
    assert!(
        reported.iter().filter(|&&n| n > 0).count() >= 2,
        "kitten's tiles need more than one source: {reported:?}"
    );
    let source = Source::open(&stream).unwrap();
    let mut shown = [0usize; 5];
    for t in manifest(&stream)["tiles"].as_array().unwrap() {
        let b = respond(&source, &format!("/api/tile/{}", t["id"])).body;
        let nf = u32_at(&b, 8);
        let drawn: Vec<usize> = (0..5).map(|s| u32_at(&b, 12 + 4 * s)).collect();
        assert_eq!(drawn.iter().sum::<usize>(), nf);
        (0..5).for_each(|s| shown[s] += u32_at(&b, 32 + 4 * s));
    }
    assert_eq!(shown[..4], reported, "tile files carry each face's source");
    assert_eq!(shown[4], 0, "every face of a stream has a recorded source");
    // a mesh file records none: all its faces are 'not recorded'
    let mesh = Source::open(&out).unwrap();
    let b = respond(&mesh, "/api/tile/0").body;
    assert_eq!(u32_at(&b, 32 + 16), u32_at(&b, 8));
}

/// Edges used once / more than twice by the faces of a mesh file.
fn edge_census(path: &Path) -> (usize, usize) {
    let mesh = circmesh::io::read_mesh(path).unwrap();
    let mut n: HashMap<(u32, u32), u32> = HashMap::new();
    for f in &mesh.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            *n.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    let once = n.values().filter(|&&c| c == 1).count();
    (once, n.values().filter(|&&c| c > 2).count())
}

#[test]
fn edges_drawn_are_the_output_meshes_boundary() {
    let tmp = tempfile::tempdir().unwrap();
    let stream = streamed(&open_kitten(tmp.path()), tmp.path(), &[]);
    let (boundary, nonmanifold) = edge_census(&tmp.path().join("out.ply"));
    assert!(boundary > 20, "the cut kitten has a border ({boundary})");
    let r = respond(&Source::open(&stream).unwrap(), "/api/edges");
    assert_eq!(r.status, 200);
    assert_eq!(&r.body[..4], b"CME1");
    assert_eq!(u32_at(&r.body, 4), boundary);
    assert_eq!(u32_at(&r.body, 8), nonmanifold);
    assert_eq!(r.body.len(), 20 + 28 * (boundary + nonmanifold));
    // thinned for drawing, the totals unchanged
    let r = respond(&Source::open(&stream).unwrap(), "/api/edges?max=10");
    assert_eq!(u32_at(&r.body, 4), boundary);
    assert!(u32_at(&r.body, 12) <= 10);
    // the same numbers for the finished mesh file shown alone
    let file = Source::open(&tmp.path().join("out.ply")).unwrap();
    let r = respond(&file, "/api/edges");
    assert_eq!(u32_at(&r.body, 4), boundary);
    let m: serde_json::Value =
        serde_json::from_slice(&respond(&file, "/api/manifest").body).unwrap();
    assert_eq!(m["total_tiles"], 1);
    assert_eq!(respond(&file, "/api/tile/0").status, 200);
    assert_eq!(respond(&file, "/api/tile/1").status, 404);
}

#[test]
fn a_file_without_faces_is_refused_before_serving() {
    let tmp = tempfile::tempdir().unwrap();
    let run = command()
        .args(["view", kitten().to_str().unwrap(), "--port", "0"])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(1));
    let err = String::from_utf8_lossy(&run.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("no faces"), "{err}");
    let missing = tmp.path().join("nothing-here");
    let run = command()
        .args(["view", missing.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&run.stderr).contains("nothing-here"));
}

/// A `circmesh view` process and the address it printed.
struct Server {
    child: Child,
    url: String,
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(path: &Path) -> Server {
    let mut child = command()
        .args(["view", path.to_str().unwrap(), "--port", "0"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .split_whitespace()
        .find(|w| w.starts_with("http://127.0.0.1:"))
        .unwrap_or_else(|| panic!("no address in {line:?}"))
        .to_string();
    Server { child, url }
}

/// One raw HTTP/1.0 request: (status, body).
fn http(url: &str, method: &str, path: &str) -> (u16, Vec<u8>) {
    let addr = url.trim_start_matches("http://").trim_end_matches('/');
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    write!(s, "{method} {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").unwrap();
    let mut r = Vec::new();
    s.read_to_end(&mut r).unwrap();
    let end = r.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    let status = String::from_utf8_lossy(&r[9..12]).parse().unwrap();
    (status, r[end + 4..].to_vec())
}

#[test]
fn server_answers_over_http_on_localhost() {
    let tmp = tempfile::tempdir().unwrap();
    let stream = streamed(&kitten(), tmp.path(), &[]);
    let server = serve(&stream);
    let (status, body) = http(&server.url, "GET", "/api/manifest");
    assert_eq!(status, 200);
    let m: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(m["done"], true);
    assert!(m["elapsed_s"].as_f64().unwrap() > 0.0);
    assert_eq!(http(&server.url, "GET", "/../../etc/passwd").0, 404);
    assert_eq!(http(&server.url, "POST", "/api/manifest").0, 405);
}

/// The browser, or None when it is not installed and CI did not ask for it.
fn chromium() -> Option<&'static str> {
    let found = Path::new("/usr/bin/chromium").exists();
    if !found && std::env::var_os("CIRCMESH_REQUIRE_CHROMIUM").is_some_and(|v| v == "1") {
        panic!("CIRCMESH_REQUIRE_CHROMIUM=1 but /usr/bin/chromium is missing");
    }
    found.then_some("/usr/bin/chromium")
}

fn headless(browser: &str, url: &str, what: &str) -> Vec<u8> {
    let out = std::process::Command::new(browser)
        .args(["--headless", "--no-sandbox", "--use-angle=swiftshader"])
        .args(["--enable-unsafe-swiftshader", "--window-size=900,600"])
        .args(["--virtual-time-budget=20000", what, url])
        .stderr(Stdio::null())
        .output()
        .unwrap();
    assert!(out.status.success(), "chromium {what} failed");
    out.stdout
}

/// 12,345 as the page prints it.
fn format_thousands(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// The text of the element with this id in a dumped DOM.
fn shown(dom: &str, id: &str) -> String {
    let start = dom
        .find(&format!("id=\"{id}\">"))
        .unwrap_or_else(|| panic!("no #{id}"));
    let rest = &dom[start + id.len() + 6..];
    rest[..rest.find('<').unwrap()].to_string()
}

#[test]
fn headless_chromium_shows_tiles_as_the_run_adds_them() {
    let Some(browser) = chromium() else {
        eprintln!("skipped: no chromium");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out.ply");
    let stream = tmp.path().join("stream");
    let model = several_sources_model();
    let args = [
        "--tile-points",
        "700",
        "--stream",
        stream.to_str().unwrap(),
        "--model",
        &model,
    ];
    // the run stops after 3 tiles (as if killed), the page shows those three
    let killed = command()
        .args([
            "mesh",
            kitten().to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ])
        .args(["--backend", "cpu", "-q"])
        .args(args)
        .env("CIRCMESH_TEST_ABORT_AFTER_TILES", "3")
        .output()
        .unwrap();
    assert!(!killed.status.success());
    let server = serve(&stream);
    let dom = String::from_utf8(headless(browser, &server.url, "--dump-dom")).unwrap();
    let total = manifest(&stream)["total_tiles"].as_u64().unwrap();
    assert!(total > 4);
    assert_eq!(shown(&dom, "tiles-shown"), "3");
    assert_eq!(shown(&dom, "tiles-total"), total.to_string());
    assert_eq!(shown(&dom, "status"), "running");
    // resumed to the end while the same server runs: every tile, finished
    let run = mesh_cpu(&kitten(), &out, &[&args[..], &["--resume"]].concat());
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let dom = String::from_utf8(headless(browser, &server.url, "--dump-dom")).unwrap();
    assert_eq!(shown(&dom, "tiles-shown"), total.to_string());
    assert_eq!(shown(&dom, "status"), "finished");
    assert_eq!(shown(&dom, "boundary"), "0");
    let frame_ms: f64 = shown(&dom, "frame-ms").parse().unwrap();
    assert!(frame_ms > 0.0, "frames timed against the server clock");
    let faces = manifest(&stream)["total_faces"].as_u64().unwrap();
    assert_eq!(shown(&dom, "faces-drawn"), format_thousands(faces));
    // coloured by face source, the legend counts the tiles' faces of each source
    let by_source = format!("{}?colour=source", server.url);
    let dom = String::from_utf8(headless(browser, &by_source, "--dump-dom")).unwrap();
    let source = Source::open(&stream).unwrap();
    let mut full = [0u64; 5];
    for t in manifest(&stream)["tiles"].as_array().unwrap() {
        let b = respond(&source, &format!("/api/tile/{}", t["id"])).body;
        (0..5).for_each(|s| full[s] += u32_at(&b, 32 + 4 * s) as u64);
    }
    assert!(full[0] > 0 && full[0] < faces);
    for (s, n) in full[..4].iter().enumerate() {
        assert_eq!(shown(&dom, &format!("source-{s}")), format_thousands(*n));
    }
    // a frame budget no renderer meets: the page draws fewer faces (the files stay)
    let slow = format!("{}?target_ms=0.001", server.url);
    let dom = String::from_utf8(headless(browser, &slow, "--dump-dom")).unwrap();
    let drawn: u64 = shown(&dom, "faces-drawn").replace(',', "").parse().unwrap();
    assert!(drawn < faces / 2, "{drawn} of {faces} faces drawn");
    assert_eq!(shown(&dom, "tiles-shown"), total.to_string());
    // the picture is not blank: many pixels differ from the background
    let shot = tmp.path().join("shot.png");
    headless(
        browser,
        &server.url,
        &format!("--screenshot={}", shot.display()),
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut px = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut px).unwrap();
    let channels = info.color_type.samples();
    let background = [0x20u8, 0x24, 0x2a];
    let lit = px
        .chunks(channels)
        .filter(|p| {
            p[..3]
                .iter()
                .zip(background)
                .any(|(a, b)| a.abs_diff(b) > 24)
        })
        .count();
    let share = lit as f64 / (info.width * info.height) as f64;
    assert!(
        share > 0.08,
        "only {:.1} % of the picture is drawn",
        share * 100.0
    );
}
