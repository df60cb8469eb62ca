//! The page and the scripts it runs, compiled into the binary so the viewer works offline
//! (no CDN at run time). three.js r111 and its OrbitControls are pinned copies of Debian 12's
//! `libjs-three` 111+dfsg1-3 (MIT, see `assets/three-LICENSE`).

/// (content type, bytes) of an asset by name.
pub fn asset(name: &str) -> Option<(&'static str, &'static [u8])> {
    Some(match name {
        "index.html" => (
            "text/html; charset=utf-8",
            include_bytes!("assets/index.html"),
        ),
        "viewer.js" => ("text/javascript", include_bytes!("assets/viewer.js")),
        "viewer.css" => ("text/css", include_bytes!("assets/viewer.css")),
        "three.min.js" => ("text/javascript", include_bytes!("assets/three.min.js")),
        "OrbitControls.js" => ("text/javascript", include_bytes!("assets/OrbitControls.js")),
        "three-LICENSE" => ("text/plain", include_bytes!("assets/three-LICENSE")),
        _ => return None,
    })
}
