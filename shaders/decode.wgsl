// Stage `decode` (CPU twin: decode::decode_rows / decode_patch): circumcentre -> triangle.
//
// One invocation per (selected entry, offset slot). The centre c is decoded from the anchor
// cell and the offsets in f32 (accurate sin/cos, as in encode.wgsl). Over the K rows,
// e_k = | |x_k - c| - r | / r, r = |c|; the `candidates` rows with the smallest e (ties to the
// smaller row) are ranked. Among their pairs (u, v), not degenerate at p, the triangle is the
// one whose circumcentre cc is nearest to c (d = |cc - c| / r <= centre_tol, ties to the first
// pair in rank order) and whose circumsphere is empty: no other row closer to cc than
// (1 - empty_margin) |cc|. Rejections as the CPU twin: r == 0 (or not finite), no such pair,
// every pair degenerate.
// The CPU twin works in f64; where the f32 decision could differ (the last candidate row near
// the next one, d near centre_tol or near another pair's d, a row near the emptiness bound, a
// pair close to degenerate, a tiny radius), bit 4 of the status asks the host to redo this
// centre in f64.
//
// out[2i] = u | (v << 16); out[2i + 1] = status: 0 accept, 2 zero radius, 3 bad fit,
// 4 degenerate, plus 16 when uncertain.

struct Params {
    count: u32,        // selected entries
    s: u32,            // offset slots per entry
    k: u32,            // neighbours per patch
    t: u32,            // cells T
    centre_tol: f32,
    margin: f32,       // relative margin for "uncertain"
    d_rho: f32,
    d_theta: f32,
    d_phi: f32,
    candidates: u32,   // at most MAX_M
    empty_margin: f32,
    _p0: u32,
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
const BIG: f32 = 3.0e38;
const MAX_M: u32 = 8u;
// |a x b|^2 / (|a|^2 |b|^2) below which a pair is degenerate (the contract's 1e-12), and below
// which the f32 circumcentre is too inaccurate to decide on (angle at p under ~1.8 degrees).
const DEGENERATE_SIN2: f32 = 1e-12;
const UNSURE_SIN2: f32 = 1e-3;

fn row(base: u32, kk: u32) -> vec3<f32> {
    let rb = (base + kk) * 3u;
    return vec3<f32>(rows[rb], rows[rb + 1u], rows[rb + 2u]);
}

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
    let m = min(max(prm.candidates, 2u), MAX_M);
    let mg = prm.margin;
    var status = ACCEPT;
    var u = NONE;
    var v = NONE;
    // A radius so small that f32 might flush what f64 keeps.
    var unsure = r < 1e-30;
    if (!(r > 0.0) || r > BIG) {
        status = ZERO_RADIUS;
    } else {
        let base = pid * prm.k;
        // The m best rows plus one more, to see whether the m-th is a near tie with the next.
        var re: array<f32, 9>;
        var ri: array<u32, 9>;
        var n = 0u;
        for (var kk = 0u; kk < prm.k; kk++) {
            let d = row(base, kk) - c;
            var ek = abs(sqrt(dot(d, d)) - r) / r;
            if (!(ek < BIG)) {
                ek = BIG;
            }
            if (n == m + 1u) {
                if (!(ek < re[m])) {
                    continue;
                }
            } else {
                n += 1u;
            }
            var at = n - 1u;
            while (at > 0u && ek < re[at - 1u]) {
                re[at] = re[at - 1u];
                ri[at] = ri[at - 1u];
                at -= 1u;
            }
            re[at] = ek;
            ri[at] = kk;
        }
        if (n == m + 1u && re[m] - re[m - 1u] <= mg) {
            unsure = true;
        }
        let nm = min(n, m);
        var best = BIG;
        var any_pair = false;
        for (var i = 0u; i < nm; i++) {
            for (var j = i + 1u; j < nm; j++) {
                let a = row(base, ri[i]);
                let b = row(base, ri[j]);
                let cr = cross(a, b);
                let lhs = dot(cr, cr);
                let la = dot(a, a);
                let lb = dot(b, b);
                if (lhs <= UNSURE_SIN2 * la * lb) {
                    unsure = true;
                }
                if (lhs <= DEGENERATE_SIN2 * la * lb) {
                    continue;
                }
                any_pair = true;
                let cc = (lb * cross(cr, a) + la * cross(b, cr)) / (2.0 * lhs);
                let dd = length(cc - c) / r;
                if (abs(dd - prm.centre_tol) <= mg * (1.0 + dd)) {
                    unsure = true;
                }
                if (!(dd <= prm.centre_tol)) {
                    continue;
                }
                let rc = length(cc);
                let inner = rc * (1.0 - prm.empty_margin);
                var empty = true;
                for (var kk = 0u; kk < prm.k; kk++) {
                    if (kk == ri[i] || kk == ri[j]) {
                        continue;
                    }
                    let dist = length(row(base, kk) - cc);
                    if (abs(dist - inner) <= mg * rc) {
                        unsure = true;
                    }
                    if (dist < inner) {
                        empty = false;
                    }
                }
                if (!empty) {
                    continue;
                }
                if (abs(dd - best) <= mg * (1.0 + dd)) {
                    unsure = true;
                }
                if (dd < best) {
                    best = dd;
                    u = ri[i];
                    v = ri[j];
                }
            }
        }
        if (nm >= 2u && !any_pair) {
            status = DEGENERATE;
        } else if (u == NONE) {
            status = BAD_FIT;
        }
    }
    if (unsure) {
        status = status | UNCERTAIN;
    }
    out[idx * 2u] = (u & 0xffffu) | ((v & 0xffffu) << 16u);
    out[idx * 2u + 1u] = status;
}
