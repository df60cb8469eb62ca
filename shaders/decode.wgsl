// Stage `decode` (CPU twin: decode::decode_rows / decode_patch): circumcentre -> triangle.
//
// One invocation per (selected entry, offset slot). The centre c is decoded from the anchor
// cell and the offsets in f32 (accurate sin/cos, as in encode.wgsl), then over the K rows:
// e_k = | |x_k - c| - r | / r, r = |c|; u, v = the two smallest (ties to the smaller row).
// Rejections as the CPU twin: r == 0 (or not finite), e_v > fit_tol, degenerate at p.
// The CPU twin works in f64; where the f32 decision could differ (a near tie between the
// second and third best rows or the best two, e_v near fit_tol, a near-degenerate angle, a
// tiny radius), bit 4 of the status asks the host to redo this centre in f64.
//
// out[2i] = u | (v << 16); out[2i + 1] = status: 0 accept, 2 zero radius, 3 bad fit,
// 4 degenerate, plus 16 when uncertain.

struct Params {
    count: u32,     // selected entries
    s: u32,         // offset slots per entry
    k: u32,         // neighbours per patch
    t: u32,         // cells T
    fit_tol: f32,
    margin: f32,    // margin on e for "uncertain"
    d_rho: f32,
    d_theta: f32,
    d_phi: f32,
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> rows: array<f32>;
@group(0) @binding(2) var<storage, read> keys: array<u32>;
@group(0) @binding(3) var<storage, read> off: array<f32>;
@group(0) @binding(4) var<storage, read> anchors: array<f32>;
@group(0) @binding(5) var<storage, read_write> out: array<u32>;

// ---- accurate sin/cos (shared by encode.wgsl and decode.wgsl) ----

// 32 x 32 -> 64 bit product as (hi, lo).
fn mul_wide(a: u32, b: u32) -> vec2<u32> {
    let a0 = a & 0xffffu;
    let a1 = a >> 16u;
    let b0 = b & 0xffffu;
    let b1 = b >> 16u;
    let p00 = a0 * b0;
    let p01 = a0 * b1;
    let p10 = a1 * b0;
    let p11 = a1 * b1;
    let mid = (p00 >> 16u) + (p01 & 0xffffu) + (p10 & 0xffffu);
    let lo = (p00 & 0xffffu) | (mid << 16u);
    let hi = p11 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
    return vec2<u32>(hi, lo);
}

// m * floor(2^96 / (2 pi)) as four little-endian words (m < 2^24).
fn turns_product(m: u32) -> vec4<u32> {
    let q0 = mul_wide(m, 0x7f09d5f4u);
    let q1 = mul_wide(m, 0x9391054au);
    let q2 = mul_wide(m, 0x28be60dbu);
    let s1 = q0.x + q1.y;
    let c1 = select(0u, 1u, s1 < q0.x);
    let s2a = q1.x + q2.y;
    let c2a = select(0u, 1u, s2a < q1.x);
    let s2 = s2a + c1;
    let c2b = select(0u, 1u, s2 < s2a);
    return vec4<u32>(q0.y, s1, s2, q2.x + c2a + c2b);
}

// The 32 bits of p at [lo, lo + 32) (lo in (-32, 96)); bits below 0 are zero.
fn extract32(p: vec4<u32>, lo: i32) -> u32 {
    if (lo <= -32 || lo >= 96) {
        return 0u;
    }
    if (lo < 0) {
        return p.x << u32(-lo);
    }
    let w = u32(lo) >> 5u;
    let s = u32(lo) & 31u;
    let a = select(select(p.x, p.y, w == 1u), p.z, w == 2u);
    let b = select(select(p.y, p.z, w == 1u), p.w, w == 2u);
    // (b << 32) is undefined in WGSL: shift in two steps.
    return (a >> s) | ((b << (31u - s)) << 1u);
}

// sin and cos of r, |r| <= pi/4 (Taylor to r^13 / r^14: truncation < 1e-12).
fn sincos_poly(r: f32) -> vec2<f32> {
    let r2 = r * r;
    let s = r * (1.0 + r2 * (-1.0 / 6.0 + r2 * (1.0 / 120.0 + r2 * (-1.0 / 5040.0
        + r2 * (1.0 / 362880.0 + r2 * (-1.0 / 39916800.0 + r2 * (1.0 / 6227020800.0)))))));
    let c = 1.0 + r2 * (-0.5 + r2 * (1.0 / 24.0 + r2 * (-1.0 / 720.0 + r2 * (1.0 / 40320.0
        + r2 * (-1.0 / 3628800.0 + r2 * (1.0 / 479001600.0 + r2 * (-1.0 / 87178291200.0)))))));
    return vec2<f32>(s, c);
}

// (sin, cos) of the angle f * 2 pi / 2^32 (f = fraction of a turn in fixed point).
fn sincos_turn(f: u32) -> vec2<f32> {
    // Octant-centred: quadrant = round(turns * 4) mod 4, r in [-pi/4, pi/4).
    let g = f + 0x20000000u;
    let quadrant = g >> 30u;
    let rem = i32(g & 0x3fffffffu) - 0x20000000;
    let t = sincos_poly(f32(rem) * 1.4629180792671596e-9); // 2 pi / 2^32
    // q = 1: (cos, -sin); q = 2: -(sin, cos); q = 3: -(cos, -sin).
    var sc = select(t, vec2<f32>(t.y, -t.x), (quadrant & 1u) != 0u);
    return select(sc, -sc, (quadrant & 2u) != 0u);
}

// (sin, cos) of |a| * 2^level, given p = turns_product(mantissa of a) and its biased exponent.
fn sincos_level(a_abs: f32, ex: u32, p: vec4<u32>, level: u32) -> vec2<f32> {
    let scaled = a_abs * exp2(f32(level));
    if (ex == 0u || scaled <= 0.78539816) {
        return sincos_poly(scaled);
    }
    // |a| = m * 2^(ex - 150): the binary point of p sits at bit 246 - ex - level.
    let lo = i32(246u) - i32(ex) - i32(level) - 32;
    return sincos_turn(extract32(p, lo));
}

// (sin, cos) of any finite f32 a.
fn sincos_accurate(a: f32) -> vec2<f32> {
    let bits = bitcast<u32>(a);
    let ex = (bits >> 23u) & 0xffu;
    let p = turns_product((bits & 0x7fffffu) | 0x800000u);
    var sc = sincos_level(abs(a), ex, p, 0u);
    if ((bits >> 31u) != 0u) {
        sc.x = -sc.x;
    }
    return sc;
}

// ---- end of shared sin/cos ----

const ACCEPT: u32 = 0u;
const ZERO_RADIUS: u32 = 2u;
const BAD_FIT: u32 = 3u;
const DEGENERATE: u32 = 4u;
const UNCERTAIN: u32 = 16u;
const NONE: u32 = 0xffffffffu;

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    let idx = (wg.y * nwg.x + wg.x) * 64u + li;
    if (idx >= prm.count * prm.s) {
        return;
    }
    let e = idx / prm.s;
    let key = keys[e];
    let pid = key / prm.t;
    let cell = key % prm.t;
    let o = idx * 3u;
    let rho = max(anchors[cell * 3u] + off[o] * prm.d_rho, 0.0);
    let theta = anchors[cell * 3u + 1u] + off[o + 1u] * prm.d_theta;
    let phi = anchors[cell * 3u + 2u] + off[o + 2u] * prm.d_phi;
    let st = sincos_accurate(theta);
    let sp = sincos_accurate(phi);
    let c = vec3<f32>(rho * sp.y * st.y, rho * sp.y * st.x, rho * sp.x);
    let r = sqrt(dot(c, c));
    var status = ACCEPT;
    var u = NONE;
    var v = NONE;
    // A radius so small that f32 might flush what f64 keeps.
    var unsure = r < 1e-30;
    if (!(r > 0.0) || r > 3.0e38) {
        status = ZERO_RADIUS;
    } else {
        var e1 = 3.0e38;
        var e2 = 3.0e38;
        var e3 = 3.0e38;
        let base = pid * prm.k;
        for (var kk = 0u; kk < prm.k; kk++) {
            let rb = (base + kk) * 3u;
            let x = vec3<f32>(rows[rb], rows[rb + 1u], rows[rb + 2u]);
            let d = x - c;
            let ek = abs(sqrt(dot(d, d)) - r) / r;
            if (ek < e1) {
                e3 = e2;
                e2 = e1; v = u;
                e1 = ek; u = kk;
            } else if (ek < e2) {
                e3 = e2;
                e2 = ek; v = kk;
            } else if (ek < e3) {
                e3 = ek;
            }
        }
        let m = prm.margin;
        if (e2 - e1 <= m || e3 - e2 <= m || abs(e2 - prm.fit_tol) <= m) {
            unsure = true;
        }
        if (v == NONE || !(e2 <= prm.fit_tol)) {
            status = BAD_FIT;
        } else {
            let ab = (base + u) * 3u;
            let bb = (base + v) * 3u;
            let a = vec3<f32>(rows[ab], rows[ab + 1u], rows[ab + 2u]);
            let bv = vec3<f32>(rows[bb], rows[bb + 1u], rows[bb + 2u]);
            let cr = cross(a, bv);
            let lhs = dot(cr, cr);
            let rhs = dot(a, a) * dot(bv, bv);
            if (lhs <= 1e-12 * rhs) {
                status = DEGENERATE;
            }
            if (lhs <= 1e-9 * rhs) {
                unsure = true;
            }
        }
    }
    if (unsure) {
        status = status | UNCERTAIN;
    }
    out[idx * 2u] = (u & 0xffffu) | ((v & 0xffffu) << 16u);
    out[idx * 2u + 1u] = status;
}
