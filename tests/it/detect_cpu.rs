//! CPU detector behaviour beyond parity: chunking, thresholds, argument checks.

use crate::common::detect::{close, data, read_ply_xyz};
use circmesh::detect::{CpuDetector, DetectError, DetectOptions, Detector};
use circmesh::knn::{KnnIndex, PatchParams, Patches};
use circmesh::model::Model;

fn setup() -> (Model, Patches) {
    let model = Model::load(data("random-model.onnx")).unwrap();
    let cloud = read_ply_xyz(&data("golden-cloud.ply"));
    let index = KnnIndex::new(&cloud, None, PatchParams::from_config(&model.config)).unwrap();
    let patches = index.patches_range(1000..1300).unwrap();
    (model, patches)
}

#[test]
fn chunking_does_not_change_results() {
    let (model, patches) = setup();
    let opts = DetectOptions {
        threshold: 0.6,
        keep_logits: true,
    };
    let a = CpuDetector::new(model.clone())
        .detect(&patches, &opts)
        .unwrap();
    for chunk in [1, 7, 33, 1000] {
        let b = CpuDetector::new(model.clone())
            .with_chunk(chunk)
            .detect(&patches, &opts)
            .unwrap();
        let (la, lb) = (a.logits.as_ref().unwrap(), b.logits.as_ref().unwrap());
        assert_eq!(la.len(), 300 * 720);
        for (x, y) in la.iter().zip(lb) {
            assert!(close(*x as f64, *y as f64, 1e-6));
        }
        let cells = |d: &circmesh::detect::Detections| {
            d.selected
                .iter()
                .map(|s| (s.patch, s.cell))
                .collect::<Vec<_>>()
        };
        assert_eq!(cells(&a), cells(&b), "chunk {chunk}");
        assert_eq!(a.offsets.len(), b.offsets.len());
    }
}

#[test]
fn threshold_selects_by_sigmoid() {
    let (model, patches) = setup();
    let det = CpuDetector::new(model);
    for thr in [0.3f32, 0.6, 0.9] {
        let d = det
            .detect(
                &patches,
                &DetectOptions {
                    threshold: thr,
                    keep_logits: true,
                },
            )
            .unwrap();
        let logits = d.logits.as_ref().unwrap();
        let want: Vec<(u32, u32)> = logits
            .iter()
            .enumerate()
            .filter(|(_, &l)| 1.0 / (1.0 + (-(l as f64)).exp()) > thr as f64)
            .map(|(i, _)| ((i / 720) as u32, (i % 720) as u32))
            .collect();
        let got: Vec<(u32, u32)> = d.selected.iter().map(|s| (s.patch, s.cell)).collect();
        assert_eq!(got, want, "threshold {thr}");
        assert_eq!(d.offsets.len(), got.len() * 2 * 3);
        assert!(d.selected.iter().all(|s| s.confidence > thr));
        // Without logits, the same selection.
        let d2 = det.detect(&patches, &DetectOptions::new(thr)).unwrap();
        assert!(d2.logits.is_none());
        assert_eq!(d2.selected, d.selected);
        assert_eq!(d2.offsets, d.offsets);
    }
}

#[test]
fn argument_checks_and_empty_batch() {
    let (model, patches) = setup();
    let det = CpuDetector::new(model);
    assert!(matches!(
        det.detect(&patches, &DetectOptions::new(1.0)),
        Err(DetectError::BadThreshold(_))
    ));
    let mut wrong = patches.clone();
    wrong.k = 20;
    assert!(matches!(
        det.detect(&wrong, &DetectOptions::new(0.5)),
        Err(DetectError::WrongK { .. })
    ));
    let empty = Patches {
        k: 50,
        ..Default::default()
    };
    let d = det.detect(&empty, &DetectOptions::new(0.5)).unwrap();
    assert!(d.selected.is_empty() && d.offsets.is_empty());
    assert!(circmesh::detect::candidates(&det, &empty, 0.5)
        .unwrap()
        .is_empty());
}
