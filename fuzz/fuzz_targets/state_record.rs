#![no_main]
//! Fuzzes the `--resume` state records (`tiling::checkpoint`): no panic, no absurd allocation
//! or hang, and a record that decodes is consistent (every face and candidate vertex has
//! coordinates, coordinates ascend) and survives a round trip. Each input is tried as it is
//! (so flipped bytes meet the checksum) and sealed with its own BLAKE3 checksum (so the
//! mutations reach the structural decoder behind the checksum).

use circmesh::tiling::checkpoint::{DetectedTile, FinalRecord};
use libfuzzer_sys::fuzz_target;

fn covered(coords: &[(u32, [f64; 3])], tri: &[u32; 3]) -> bool {
    tri.iter()
        .all(|v| coords.binary_search_by_key(v, |c| c.0).is_ok())
}

fn check(bytes: &[u8]) {
    if let Ok(d) = DetectedTile::decode(bytes) {
        assert!(d.coords.windows(2).all(|w| w[0].0 < w[1].0));
        assert!(d.cands.iter().all(|c| covered(&d.coords, &c.tri)));
        // compared as bytes: NaN coordinates or confidences are kept bit for bit
        let again = DetectedTile::decode(&d.encode()).expect("re-encoded detection decodes");
        assert_eq!(again.encode(), d.encode());
    }
    if let Ok(r) = FinalRecord::decode(bytes) {
        assert_eq!(r.faces.len(), r.frags.len());
        assert!(r.vertices.windows(2).all(|w| w[0].0 < w[1].0));
        assert!(r.faces.iter().all(|f| covered(&r.vertices, f)));
        let again = FinalRecord::decode(&r.encode()).expect("re-encoded record decodes");
        assert_eq!(again.encode(), r.encode());
    }
}

fuzz_target!(|data: &[u8]| {
    check(data);
    let mut sealed = data.to_vec();
    sealed.extend_from_slice(blake3::hash(data).as_bytes());
    check(&sealed);
});
