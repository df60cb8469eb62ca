//! The canonical frame of a patch (docs/model-contract.md, "Canonical frame"): the normal is
//! the smallest principal axis of the rows, x points towards the nearest neighbour's in-plane
//! direction. Rotating patches into it spares the network from learning rotation equivariance.

use glam::DVec3;

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    DVec3::from(a).dot(DVec3::from(b))
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    DVec3::from(a).cross(DVec3::from(b)).to_array()
}

/// Rotation `R` with rows `(e1, e2, nrm)` for the normalised rows of one patch.
pub fn canonical_frame(rows: &[[f64; 3]]) -> [[f64; 3]; 3] {
    let nrm = smallest_axis(&covariance(rows));
    let e1 = in_plane_axis(rows, nrm);
    let e2 = cross(nrm, e1);
    [e1, e2, nrm]
}

/// Unit normal of a point set: the smallest principal axis of its covariance (the normal of
/// the least-squares plane), with the sign rule of the canonical frame.
pub fn plane_normal(points: &[[f64; 3]]) -> [f64; 3] {
    smallest_axis(&covariance(points))
}

/// `x' = R x`.
#[inline]
pub fn rotate(r: &[[f64; 3]; 3], x: [f64; 3]) -> [f64; 3] {
    [dot(r[0], x), dot(r[1], x), dot(r[2], x)]
}

/// Covariance of the rows about their mean, `(1/K) sum (x - m)(x - m)^T`.
fn covariance(rows: &[[f64; 3]]) -> [[f64; 3]; 3] {
    let n = rows.len().max(1) as f64;
    let mut m = [0.0; 3];
    for x in rows {
        for c in 0..3 {
            m[c] += x[c];
        }
    }
    m = m.map(|v| v / n);
    let mut cov = [[0.0; 3]; 3];
    for x in rows {
        let d = [x[0] - m[0], x[1] - m[1], x[2] - m[2]];
        for i in 0..3 {
            for j in 0..3 {
                cov[i][j] += d[i] * d[j];
            }
        }
    }
    cov.map(|row| row.map(|v| v / n))
}

/// Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix (cyclic Jacobi),
/// signed so that its first component with |value| > 0.5 is positive.
fn smallest_axis(a: &[[f64; 3]; 3]) -> [f64; 3] {
    let mut a = *a;
    let mut v = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..64 {
        let off = a[0][1].abs() + a[0][2].abs() + a[1][2].abs();
        let diag = a[0][0].abs() + a[1][1].abs() + a[2][2].abs();
        if off <= f64::EPSILON * 1e-3 * diag || off == 0.0 {
            break;
        }
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            if a[p][q] == 0.0 {
                continue;
            }
            let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // A <- J^T A J with the rotation J in the (p, q) plane.
            for row in a.iter_mut() {
                let (akp, akq) = (row[p], row[q]);
                row[p] = c * akp - s * akq;
                row[q] = s * akp + c * akq;
            }
            let (rp, rq) = (a[p], a[q]);
            for k in 0..3 {
                a[p][k] = c * rp[k] - s * rq[k];
                a[q][k] = s * rp[k] + c * rq[k];
            }
            for row in v.iter_mut() {
                let vkp = row[p];
                let vkq = row[q];
                row[p] = c * vkp - s * vkq;
                row[q] = s * vkp + c * vkq;
            }
        }
    }
    let mut best = 0;
    for i in 1..3 {
        if a[i][i] < a[best][best] {
            best = i;
        }
    }
    let mut n = [v[0][best], v[1][best], v[2][best]];
    let len = dot(n, n).sqrt();
    n = n.map(|x| x / len);
    let first = n.iter().position(|x| x.abs() > 0.5).unwrap_or(0);
    if n[first] < 0.0 {
        n = n.map(|x| -x);
    }
    n
}

/// The in-plane part of the first row that lies mostly in the plane, normalised.
fn in_plane_axis(rows: &[[f64; 3]], nrm: [f64; 3]) -> [f64; 3] {
    let in_plane = |x: [f64; 3]| {
        let h = dot(x, nrm);
        [x[0] - h * nrm[0], x[1] - h * nrm[1], x[2] - h * nrm[2]]
    };
    let pick = rows
        .iter()
        .map(|&x| (x, in_plane(x)))
        .find(|(x, ip)| dot(*ip, *ip).sqrt() >= 0.5 * dot(*x, *x).sqrt())
        .map(|(_, ip)| ip);
    // Some row always qualifies for K >= 3 non-collinear neighbours; keep a valid frame anyway.
    let e = pick.unwrap_or_else(|| any_perpendicular(nrm));
    let len = dot(e, e).sqrt();
    e.map(|x| x / len)
}

fn any_perpendicular(n: [f64; 3]) -> [f64; 3] {
    let a = if n[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    cross(n, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tilted_plane_gets_its_normal_as_z_and_rows_land_in_the_xy_plane() {
        let n = [0.3f64, -0.4, 0.866];
        let len = dot(n, n).sqrt();
        let n = n.map(|x| x / len);
        let u = any_perpendicular(n);
        let u = u.map(|x| x / dot(u, u).sqrt());
        let w = cross(n, u);
        let rows: Vec<[f64; 3]> = (0..50)
            .map(|k| {
                let a = k as f64 * 0.7;
                let r = 0.01 + 0.001 * k as f64;
                [0, 1, 2].map(|c| r * (a.cos() * u[c] + a.sin() * w[c]))
            })
            .collect();
        let r = canonical_frame(&rows);
        for c in 0..3 {
            assert!((r[2][c] - n[c]).abs() < 1e-9, "{:?} vs {n:?}", r[2]);
        }
        let x0 = rotate(&r, rows[0]);
        // The first row points along +x of the frame.
        assert!((x0[0] - dot(rows[0], rows[0]).sqrt()).abs() < 1e-12);
        assert!(x0[1].abs() < 1e-12 && x0[2].abs() < 1e-12);
        for x in &rows {
            assert!(rotate(&r, *x)[2].abs() < 1e-9);
        }
        // R is orthonormal and right-handed.
        let det = dot(r[0], cross(r[1], r[2]));
        assert!((det - 1.0).abs() < 1e-12);
    }

    #[test]
    fn jacobi_finds_the_smallest_eigenvector_of_a_dense_matrix() {
        // A = Q diag(3, 2, 0.5) Q^T for a fixed rotation Q; the smallest axis is Q's 3rd column.
        let (c, s) = (0.6f64, 0.8f64);
        let q = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let (c2, s2) = (0.28f64, 0.96f64);
        let q2 = [[1.0, 0.0, 0.0], [0.0, c2, -s2], [0.0, s2, c2]];
        let mut qq = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                qq[i][j] = (0..3).map(|k| q[i][k] * q2[k][j]).sum();
            }
        }
        let d = [3.0, 2.0, 0.5];
        let mut a = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] = (0..3).map(|k| qq[i][k] * d[k] * qq[j][k]).sum();
            }
        }
        let n = smallest_axis(&a);
        let expect = [qq[0][2], qq[1][2], qq[2][2]];
        let align = dot(n, expect).abs();
        assert!((align - 1.0).abs() < 1e-12, "{n:?} vs {expect:?}");
    }
}
