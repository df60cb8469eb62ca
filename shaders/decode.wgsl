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

// sin/cos helpers: shaders/lib/trig.wgsl, prepended by src/detect/gpu/buffers.rs.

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
