//! Importer: accepts the training side's random model, refuses anything else with one clear line.

use crate::common::detect::data;
use circmesh::model::config::{ARCHITECTURE, CONFIG_KEY};
use circmesh::model::onnx::ModelProto;
use circmesh::model::weights::expected_pe_freq;
use circmesh::model::{Model, ModelError};
use prost::Message;

fn bytes() -> Vec<u8> {
    std::fs::read(data("random-model.onnx")).unwrap()
}

fn proto() -> ModelProto {
    ModelProto::decode(bytes().as_slice()).unwrap()
}

fn refuse(p: &ModelProto) -> String {
    let err = Model::from_proto(p, "m.onnx").unwrap_err();
    let msg = err.to_string();
    assert!(msg.starts_with("model file m.onnx: "), "{msg}");
    assert!(!msg.contains('\n'), "one line: {msg}");
    msg
}

fn set_config(p: &mut ModelProto, f: impl FnOnce(&mut serde_json::Value)) {
    let e = p
        .metadata_props
        .iter_mut()
        .find(|e| e.key == CONFIG_KEY)
        .unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&e.value).unwrap();
    f(&mut v);
    e.value = v.to_string();
}

#[test]
fn loads_random_model() {
    let m = Model::load(data("random-model.onnx")).unwrap();
    let c = &m.config;
    assert_eq!(c.architecture, ARCHITECTURE);
    assert_eq!((c.k, c.pe_levels, c.s), (50, 16, 2));
    assert_eq!(m.opset, 17);
    assert_eq!(m.anchors.n_cells(), 720);
    let w = &m.weights;
    assert_eq!(w.pe_freq, expected_pe_freq(16));
    assert_eq!(w.point[0].n_in, 99);
    assert_eq!(w.star.n_in, c.point_width());
    assert_eq!(w.star.n_out, c.star_width());
    assert_eq!(w.global[0].n_in, c.star_width());
    assert_eq!((w.logit.n_in, w.logit.n_out), (c.global_width(), 720));
    assert_eq!(w.offset.n_out, 720 * 2 * 3);
    assert_eq!(m.threshold(), 0.8);
    // Re-encoding our decoded subset still loads (the tests below rely on it).
    Model::from_bytes(&proto().encode_to_vec(), "re-encoded").unwrap();
}

#[test]
fn refuses_truncated_file() {
    let b = bytes();
    for len in [0, 1, 10, 100, b.len() / 3, b.len() / 2, b.len() - 1] {
        match Model::from_bytes(&b[..len], "t.onnx") {
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.starts_with("model file t.onnx: "), "{msg}");
                assert!(!msg.contains('\n'));
            }
            Ok(_) => panic!("truncated to {len} bytes accepted"),
        }
    }
    let err = Model::from_bytes(&b[..b.len() / 2], "t.onnx").unwrap_err();
    assert!(matches!(err, ModelError::Corrupt { .. }), "{err}");
    assert!(
        err.to_string().contains("corrupted/truncated ONNX"),
        "{err}"
    );
}

#[test]
fn refuses_random_bytes() {
    let mut x: u64 = 0x9E3779B97F4A7C15;
    for len in [16usize, 1000, 100_000] {
        let b: Vec<u8> = (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x as u8
            })
            .collect();
        let err = Model::from_bytes(&b, "r.bin").unwrap_err();
        assert!(
            matches!(
                err,
                ModelError::Corrupt { .. } | ModelError::NotCircmesh { .. }
            ),
            "{err}"
        );
    }
}

#[test]
fn refuses_missing_file() {
    let err = Model::load(data("no-such-model.onnx")).unwrap_err();
    assert!(matches!(err, ModelError::Io { .. }), "{err}");
}

#[test]
fn refuses_missing_metadata() {
    let mut p = proto();
    p.metadata_props.clear();
    assert_eq!(
        refuse(&p),
        "model file m.onnx: not a circmesh model (missing metadata circmesh.config)"
    );
}

#[test]
fn refuses_wrong_architecture() {
    let mut p = proto();
    set_config(&mut p, |v| v["architecture"] = "pointnet-9000".into());
    assert_eq!(
        refuse(&p),
        "model file m.onnx: architecture pointnet-9000, expected circnet-star-v1"
    );
    let mut p = proto();
    set_config(&mut p, |v| v["format_version"] = 1.into());
    assert!(refuse(&p).contains("format_version 1, expected 2"));
    let mut p = proto();
    set_config(&mut p, |v| {
        v["anchors"]["offset_order"] = serde_json::json!(["phi", "theta", "rho"])
    });
    assert!(refuse(&p).contains("offset_order"));
    let mut p = proto();
    set_config(&mut p, |v| v["widths"]["star_beta"] = 5.into());
    assert!(refuse(&p).contains("constant shape.star"), "{}", refuse(&p));
    let mut p = proto();
    p.metadata_props[0].value = "{not json".into();
    assert!(refuse(&p).contains("not valid JSON"));
}

#[test]
fn refuses_missing_initializer() {
    let mut p = proto();
    p.graph
        .as_mut()
        .unwrap()
        .initializer
        .retain(|t| t.name != "star.b");
    assert_eq!(
        refuse(&p),
        "model file m.onnx: graph: missing initializer star.b"
    );
}

#[test]
fn refuses_bad_initializer_shape_or_values() {
    let mut p = proto();
    let g = p.graph.as_mut().unwrap();
    let t = g
        .initializer
        .iter_mut()
        .find(|t| t.name == "head.logit.w")
        .unwrap();
    t.dims.reverse();
    assert!(refuse(&p).contains("initializer head.logit.w has shape"));

    let mut p = proto();
    let g = p.graph.as_mut().unwrap();
    let t = g
        .initializer
        .iter_mut()
        .find(|t| t.name == "pe.freq")
        .unwrap();
    let mut v = t.floats().unwrap();
    v[5] = 3.0;
    t.raw_data = v.iter().flat_map(|x| x.to_le_bytes()).collect();
    t.float_data.clear();
    assert!(refuse(&p).contains("pe.freq differs"));

    let mut p = proto();
    let g = p.graph.as_mut().unwrap();
    let t = g
        .initializer
        .iter_mut()
        .find(|t| t.name == "point.1.b")
        .unwrap();
    t.raw_data.truncate(4);
    t.float_data.clear();
    assert!(refuse(&p).contains("point.1.b"));

    let mut p = proto();
    let g = p.graph.as_mut().unwrap();
    let mut extra = g.initializer[0].clone();
    extra.name = "stray".into();
    g.initializer.push(extra);
    assert!(refuse(&p).contains("unexpected initializer stray"));
}

#[test]
fn refuses_altered_graph() {
    // An op swapped.
    let mut p = proto();
    let g = p.graph.as_mut().unwrap();
    let n = g.node.iter_mut().find(|n| n.op_type == "Relu").unwrap();
    n.op_type = "Sigmoid".into();
    assert!(refuse(&p).contains("is Sigmoid, expected Relu"));
    // A node dropped.
    let mut p = proto();
    p.graph.as_mut().unwrap().node.remove(1);
    assert!(refuse(&p).contains("graph:"));
    // A node appended.
    let mut p = proto();
    let g = p.graph.as_mut().unwrap();
    let last = g.node.last().unwrap().clone();
    g.node.push(last);
    assert!(refuse(&p).contains("extra node"));
    // MatMul fed the wrong weight.
    let mut p = proto();
    let g = p.graph.as_mut().unwrap();
    let n = g
        .node
        .iter_mut()
        .find(|n| n.input.iter().any(|i| i == "global.0.w"))
        .unwrap();
    n.input[1] = "global.1.w".into();
    assert!(refuse(&p).contains("expected initializer global.0.w"));
    // Concat order changed.
    let mut p = proto();
    let g = p.graph.as_mut().unwrap();
    let n = g.node.iter_mut().find(|n| n.op_type == "Concat").unwrap();
    n.input.swap(1, 2);
    assert!(refuse(&p).contains("graph:"));
    // Wrong opset.
    let mut p = proto();
    p.opset_import[0].version = 9;
    assert!(refuse(&p).contains("opset 9"));
    // No graph.
    let mut p = proto();
    p.graph = None;
    assert!(refuse(&p).contains("not a circmesh model (no graph)"));
}

#[test]
fn anchor_grid_from_metadata() {
    use std::f64::consts::PI;
    let m = Model::load(data("random-model.onnx")).unwrap();
    let a = &m.config.anchors;
    let g = m.anchors;
    assert_eq!((g.n_rho, g.n_theta, g.n_phi), (a.n_rho, a.n_theta, a.n_phi));
    assert_eq!((g.d_rho, g.d_theta, g.d_phi), (a.d_rho, a.d_theta, a.d_phi));
    assert_eq!((g.n_rho, g.n_theta, g.n_phi), (10, 12, 6));
    assert_eq!(g.d_rho, 0.02);
    assert!((g.d_theta - PI / 6.0).abs() < 1e-15 && (g.d_phi - PI / 6.0).abs() < 1e-15);
    // Contract formulas, cell by cell.
    for ir in 0..10 {
        for it in 0..12 {
            for ip in 0..6 {
                let t = (ir * 12 + it) * 6 + ip;
                assert_eq!(g.cell_index(ir, it, ip), t);
                let c = g.centre(t);
                assert_eq!(c[0], (ir as f64 + 0.5) * 0.02);
                assert_eq!(c[1], -PI + (it as f64 + 0.5) * a.d_theta);
                assert_eq!(c[2], -PI / 2.0 + (ip as f64 + 0.5) * a.d_phi);
            }
        }
    }
}

#[test]
fn corrupted_bytes_never_panic() {
    let b = bytes();
    let mut x: u64 = 0x2545F4914F6CDD1D;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    for _ in 0..300 {
        let mut c = b.clone();
        for _ in 0..1 + next() % 4 {
            let pos = (next() % c.len() as u64) as usize;
            c[pos] = next() as u8;
        }
        // Ok (a weight byte changed) or a one-line refusal; never a panic.
        if let Err(e) = Model::from_bytes(&c, "c.onnx") {
            assert!(e.to_string().starts_with("model file c.onnx: "));
        }
    }
}

/// The decoding fields: a file written before them (only `fit_tol`, as the shipped v1) loads
/// with the contract's defaults; values outside their ranges are refused with one line.
#[test]
fn decode_fields_default_and_are_checked() {
    let mut p = proto();
    set_config(&mut p, |v| {
        v["decode"] = serde_json::json!({"fit_tol": 0.2})
    });
    let d = Model::from_proto(&p, "m.onnx").unwrap().config.decode;
    assert_eq!((d.candidates, d.centre_tol, d.empty_margin), (6, 0.8, 0.02));
    for (field, value, words) in [
        (
            "candidates",
            serde_json::json!(1),
            "decode.candidates = 1 not in 2..=8",
        ),
        (
            "candidates",
            serde_json::json!(9),
            "decode.candidates = 9 not in 2..=8",
        ),
        (
            "centre_tol",
            serde_json::json!(-0.5),
            "decode.centre_tol = -0.5 invalid",
        ),
        (
            "empty_margin",
            serde_json::json!(1.0),
            "decode.empty_margin = 1 not in [0, 1)",
        ),
    ] {
        let mut p = proto();
        set_config(&mut p, |v| v["decode"][field] = value);
        let msg = refuse(&p);
        assert!(msg.contains(words), "{msg}");
    }
}
