//! Validation of point clouds: NaN/Inf, duplicates, degenerate shapes, extreme scales.

use circmesh::cloud::CloudError;
use circmesh::cloud::{mean_spacing, PointCloud, ValidateOptions, MIN_POINTS};

/// n points on a wavy 2-D grid patch (not coplanar), scaled by `s` and offset by `o`.
fn patch(n: usize, s: f64, o: f64) -> PointCloud {
    let side = (n as f64).sqrt().ceil() as usize;
    let points = (0..n)
        .map(|i| {
            let (u, v) = ((i % side) as f64, (i / side) as f64);
            [
                o + s * u,
                o + s * v,
                o + s * 0.3 * (u * 0.7).sin() * (v * 0.5).cos(),
            ]
        })
        .collect();
    PointCloud { points }
}

#[test]
fn a_normal_cloud_passes() {
    let c = patch(100, 1.0, 0.0);
    let r = c.validate(&ValidateOptions::default()).unwrap();
    assert_eq!((r.usable_count, r.duplicates, r.non_finite), (100, 0, 0));
    assert!(r.usable.iter().all(|&u| u));
    assert!(!r.coplanar);
    let s = mean_spacing(&c.points, &r.usable).unwrap();
    assert!((s - 1.0).abs() < 0.2, "grid spacing ≈ 1, got {s}");
}

#[test]
fn nan_and_inf_are_errors_unless_dropped() {
    let mut c = patch(60, 1.0, 0.0);
    c.points[3][1] = f64::NAN;
    c.points[7] = [f64::INFINITY, 0.0, 0.0];
    let e = c.validate(&ValidateOptions::default()).unwrap_err();
    assert!(
        matches!(e, CloudError::NonFinite { count: 2, first: 3 }),
        "{e}"
    );
    assert!(e
        .to_string()
        .starts_with("2 point(s) have NaN or infinite coordinates"));
    let r = c
        .validate(&ValidateOptions {
            drop_invalid: true,
            ..Default::default()
        })
        .unwrap();
    assert_eq!((r.usable_count, r.non_finite), (58, 2));
    assert_eq!(r.usable.len(), 60, "indices keep matching the input");
    assert!(!r.usable[3] && !r.usable[7] && r.usable[4]);
    assert!(r.bbox.min.iter().chain(&r.bbox.max).all(|v| v.is_finite()));
}

#[test]
fn duplicates_are_masked_and_counted() {
    let mut c = patch(60, 1.0, 0.0);
    c.points.push(c.points[5]);
    c.points.push(c.points[5]);
    c.points.push([-0.0, 0.0, 0.0]); // same point as index 0 ([0, 0, 0])
    let r = c.validate(&ValidateOptions::default()).unwrap();
    assert_eq!((r.duplicates, r.usable_count), (3, 60));
    assert!(r.usable[5] && !r.usable[60] && !r.usable[61] && !r.usable[62]);
}

#[test]
fn too_few_identical_and_collinear() {
    let c = patch(MIN_POINTS - 1, 1.0, 0.0);
    let e = c.validate(&ValidateOptions::default()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "needs at least K+1 = 51 distinct points, got 50"
    );
    // 60 points of which only 50 distinct.
    let mut c = patch(50, 1.0, 0.0);
    c.points.extend_from_within(0..10);
    let e = c.validate(&ValidateOptions::default()).unwrap_err();
    assert!(
        matches!(
            e,
            CloudError::TooFewPoints {
                needed: 51,
                got: 50
            }
        ),
        "{e}"
    );

    let c = PointCloud {
        points: vec![[1.0, 2.0, 3.0]; 100],
    };
    let e = c.validate(&ValidateOptions::default()).unwrap_err();
    assert_eq!(e.to_string(), "all 100 points are identical");

    let line = |s: f64| PointCloud {
        points: (0..100)
            .map(|i| [s * i as f64, s * 2.0 * i as f64, s * -(i as f64)])
            .collect(),
    };
    for s in [1.0, 1e30, 1e-30] {
        let e = line(s).validate(&ValidateOptions::default()).unwrap_err();
        assert!(
            matches!(e, CloudError::Collinear { count: 100 }),
            "scale {s}: {e}"
        );
    }
    // A line stored in f32 is still a line.
    let c = PointCloud {
        points: (0..100)
            .map(|i| {
                [
                    (0.1 * i as f64) as f32 as f64,
                    (0.3 * i as f64) as f32 as f64,
                    0.0,
                ]
            })
            .collect(),
    };
    assert!(matches!(
        c.validate(&ValidateOptions::default()),
        Err(CloudError::Collinear { .. })
    ));
    let e = PointCloud {
        points: vec![[f64::NAN; 3]; 100],
    }
    .validate(&ValidateOptions {
        drop_invalid: true,
        ..Default::default()
    })
    .unwrap_err();
    assert!(matches!(e, CloudError::TooFewPoints { got: 0, .. }), "{e}");
}

#[test]
fn coplanar_is_fine() {
    let c = PointCloud {
        points: (0..100)
            .map(|i| [(i % 10) as f64, (i / 10) as f64, 5.0])
            .collect(),
    };
    let r = c.validate(&ValidateOptions::default()).unwrap();
    assert!(r.coplanar);
}

#[test]
fn extreme_scales_work() {
    for (s, o) in [
        (1e30, 0.0),
        (1e-30, 0.0),
        (1e-30, 1e-27),
        (1e300, -1e300),
        (1e-300, 0.0),
    ] {
        let c = patch(100, s, o);
        let r = c
            .validate(&ValidateOptions::default())
            .unwrap_or_else(|e| panic!("scale {s}: {e}"));
        assert!(!r.coplanar, "scale {s}");
        let local: Vec<_> = c.points.iter().map(|p| r.frame.to_local(p)).collect();
        assert!(
            local.iter().flatten().all(|v| v.abs() <= 0.5 + 1e-12),
            "local frame is unit sized"
        );
        let spacing = mean_spacing(&c.points, &r.usable).unwrap();
        assert!(
            (spacing / s - 1.0).abs() < 0.2,
            "scale {s}: spacing {spacing}"
        );
        assert!(r.bbox.diagonal().is_finite() && r.bbox.diagonal() > 0.0);
    }
    let c = PointCloud {
        points: (0..100)
            .map(|i| {
                [
                    f64::MAX * if i % 2 == 0 { 1.0 } else { -1.0 },
                    i as f64,
                    (i * i) as f64,
                ]
            })
            .collect(),
    };
    assert!(matches!(
        c.validate(&ValidateOptions::default()),
        Err(CloudError::ScaleOverflow { .. })
    ));
}
