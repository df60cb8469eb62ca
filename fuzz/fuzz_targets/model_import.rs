#![no_main]
//! Fuzzes the ONNX model importer (`Model::from_bytes`): no panic, no absurd allocation or
//! hang, errors name the file, and an accepted model has self-consistent weights.

use circmesh::model::{Dense, Model};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match Model::from_bytes(data, "fuzz.onnx") {
        Ok(m) => {
            let w = &m.weights;
            let dense: Vec<&Dense> = w
                .point
                .iter()
                .chain(&w.global)
                .chain([&w.star, &w.logit, &w.offset])
                .collect();
            for d in dense {
                assert_eq!(d.w.len(), d.n_in * d.n_out);
                assert_eq!(d.b.len(), d.n_out);
            }
            assert_eq!(m.anchors.n_cells(), m.config.n_cells());
            assert_eq!(w.logit.n_out, m.config.n_cells());
            let _ = circmesh::model_summary(&m);
        }
        Err(e) => {
            let s = e.to_string();
            assert!(s.starts_with("model file fuzz.onnx: "), "{s:?}");
            assert!(
                !s.contains('\n') && !s.contains('\r'),
                "multi-line error: {s:?}"
            );
        }
    }
});
