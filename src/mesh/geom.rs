//! Small geometric helpers shared by the assembly stages, on glam's `DVec3`. The public APIs
//! hold points as `[f64; 3]`; [`point`] converts at that boundary (a copy, no arithmetic, so
//! results are bit-identical to the hand-written helpers this replaced).

use glam::DVec3;

/// Vertex `v` of `vertices`.
#[inline]
pub(crate) fn point(vertices: &[[f64; 3]], v: u32) -> DVec3 {
    DVec3::from_array(vertices[v as usize])
}

/// Radius ratio `2r/R` in [0, 1] (1 = equilateral, 0 = degenerate). Non-finite input gives 0.
pub(crate) fn triangle_quality(p0: DVec3, p1: DVec3, p2: DVec3) -> f64 {
    let a = (p1 - p2).length();
    let b = (p0 - p2).length();
    let c = (p0 - p1).length();
    let area2 = (p1 - p0).cross(p2 - p0).length_squared(); // (2A)^2
    let den = (a + b + c) * a * b * c;
    // 16 A^2 / ((a+b+c) abc) = 4 (2A)^2 / ((a+b+c) abc)
    let q = 4.0 * area2 / den;
    if q.is_finite() && q > 0.0 {
        q.min(1.0)
    } else {
        0.0
    }
}

/// Sum of squared edge lengths (>= 4*sqrt(3)*area, equality for equilateral triangles).
pub(crate) fn sum_sq_edges(p0: DVec3, p1: DVec3, p2: DVec3) -> f64 {
    (p1 - p0).length_squared() + (p2 - p1).length_squared() + (p0 - p2).length_squared()
}

/// Cosine of the opening (dihedral) angle at edge `ab` between triangles `abc` and `abd`:
/// 1 means the two triangles fold flat onto each other, -1 means they are coplanar and on
/// opposite sides (a flat surface). NaN when degenerate.
pub(crate) fn opening_cos(pa: DVec3, pb: DVec3, pc: DVec3, pd: DVec3) -> f64 {
    let e = pb - pa;
    let el2 = e.length_squared();
    let vc = pc - pa;
    let vd = pd - pa;
    let tc = vc.dot(e) / el2;
    let td = vd.dot(e) / el2;
    let u = vc - e * tc;
    let w = vd - e * td;
    u.dot(w) / (u.length_squared() * w.length_squared()).sqrt()
}

/// True when the opening angle at a shared edge is acceptable (not a fold).
/// `cos_limit` = cos(min opening angle); `None` disables the test. Degenerate → refused.
#[inline]
pub(crate) fn fold_ok(cos_limit: Option<f64>, pa: DVec3, pb: DVec3, pc: DVec3, pd: DVec3) -> bool {
    match cos_limit {
        None => true,
        Some(lim) => {
            let c = opening_cos(pa, pb, pc, pd);
            c.is_finite() && c <= lim
        }
    }
}

/// `Some(cos(deg))` for a positive angle, `None` (test disabled) otherwise.
pub(crate) fn cos_limit_from_deg(deg: f64) -> Option<f64> {
    if deg.is_finite() && deg > 0.0 {
        Some(deg.min(180.0).to_radians().cos())
    } else {
        None
    }
}
