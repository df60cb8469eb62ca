#![no_main]
//! Fuzzes the ONNX model importer: no panic, no absurd allocation or hang, one-line errors that
//! name the file, and an accepted model has self-consistent weights. Each input is tried twice:
//! as a whole model file (`Model::from_bytes`: protobuf decoding, then every check), and as the
//! `circmesh.config` metadata JSON of the small valid seed model (so config validation is
//! explored without the mutations breaking the protobuf framing first).

use circmesh::model::onnx::ModelProto;
use circmesh::model::{Dense, Model, ModelError};
use libfuzzer_sys::fuzz_target;
use prost::Message;
use std::sync::OnceLock;

static SEED: &[u8] = include_bytes!("../seeds/model_import/tiny-model.onnx");

fn seed() -> &'static ModelProto {
    static P: OnceLock<ModelProto> = OnceLock::new();
    P.get_or_init(|| ModelProto::decode(SEED).expect("seed model decodes"))
}

fn check(r: Result<Model, ModelError>) {
    match r {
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
}

fuzz_target!(|data: &[u8]| {
    check(Model::from_bytes(data, "fuzz.onnx"));
    if let Ok(json) = std::str::from_utf8(data) {
        let mut p = seed().clone();
        for e in &mut p.metadata_props {
            if e.key == "circmesh.config" {
                e.value = json.to_string();
            }
        }
        check(Model::from_proto(&p, "fuzz.onnx"));
    }
});
