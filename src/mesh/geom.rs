//! Small geometric helpers on `[f64; 3]` shared by the assembly stages.

pub(crate) type P3 = [f64; 3];

#[inline]
pub(crate) fn sub(a: P3, b: P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
pub(crate) fn dot(a: P3, b: P3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
pub(crate) fn cross(a: P3, b: P3) -> P3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
pub(crate) fn norm2(a: P3) -> f64 {
    dot(a, a)
}

/// Radius ratio `2r/R` in [0, 1] (1 = equilateral, 0 = degenerate). Non-finite input gives 0.
pub(crate) fn triangle_quality(p0: P3, p1: P3, p2: P3) -> f64 {
    let a = norm2(sub(p1, p2)).sqrt();
    let b = norm2(sub(p0, p2)).sqrt();
    let c = norm2(sub(p0, p1)).sqrt();
    let area2 = norm2(cross(sub(p1, p0), sub(p2, p0))); // (2A)^2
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
pub(crate) fn sum_sq_edges(p0: P3, p1: P3, p2: P3) -> f64 {
    norm2(sub(p1, p0)) + norm2(sub(p2, p1)) + norm2(sub(p0, p2))
}

/// Cosine of the opening (dihedral) angle at edge `ab` between triangles `abc` and `abd`:
/// 1 means the two triangles fold flat onto each other, -1 means they are coplanar and on
/// opposite sides (a flat surface). NaN when degenerate.
pub(crate) fn opening_cos(pa: P3, pb: P3, pc: P3, pd: P3) -> f64 {
    let e = sub(pb, pa);
    let el2 = norm2(e);
    let vc = sub(pc, pa);
    let vd = sub(pd, pa);
    let tc = dot(vc, e) / el2;
    let td = dot(vd, e) / el2;
    let u = [vc[0] - e[0] * tc, vc[1] - e[1] * tc, vc[2] - e[2] * tc];
    let w = [vd[0] - e[0] * td, vd[1] - e[1] * td, vd[2] - e[2] * td];
    dot(u, w) / (norm2(u) * norm2(w)).sqrt()
}

/// True when the opening angle at a shared edge is acceptable (not a fold).
/// `cos_limit` = cos(min opening angle); `None` disables the test. Degenerate → refused.
#[inline]
pub(crate) fn fold_ok(cos_limit: Option<f64>, pa: P3, pb: P3, pc: P3, pd: P3) -> bool {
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
