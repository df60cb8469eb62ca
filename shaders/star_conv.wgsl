// Stage `star_conv` (CPU twin: detect::cpu::star_conv): the dynamic star convolution.
//
// g[k, o] = relu(h[k, :] . W_s[:, o] + b_s[o])  (o = c*beta + j, per neighbour k)
// s[o]    = sum_k g[k, o] * h[k, c]              (per patch)
//
// Fused: g is never written to memory. Each invocation owns a block of TP = 8 patches x 8
// output columns; neighbouring invocations take neighbouring column blocks of the same patches
// (coalesced vec4 reads of W_s, broadcast reads of h): 16 + 16 vec4 accumulators. W_s and b_s
// are padded to cb_pad columns (a multiple of 16).

struct Params {
    np: u32,      // patches
    k: u32,       // neighbours per patch
    c: u32,       // point feature width C
    cb: u32,      // C * beta (row stride of s)
    cb_pad: u32,  // padded columns of W_s (multiple of 8)
    beta: u32,
    _p0: u32,
    _p1: u32,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> h: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> s: array<f32>;

// h[patch, kk, c] for the feature index of each of the 4 columns starting at col.
fn hsel(row: u32, col: u32) -> vec4<f32> {
    let c = prm.c;
    let last = c - 1u;
    let beta = prm.beta;
    return vec4<f32>(
        h[row * c + min(col / beta, last)],
        h[row * c + min((col + 1u) / beta, last)],
        h[row * c + min((col + 2u) / beta, last)],
        h[row * c + min((col + 3u) / beta, last)],
    );
}

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    let gid = (wg.y * nwg.x + wg.x) * 64u + li;
    let ncb = prm.cb_pad / 8u;
    let pb = gid / ncb;
    let cb = gid % ncb;
    let p0 = pb * 8u;
    if (p0 >= prm.np) {
        return;
    }
    let lastp = prm.np - 1u;
    let q0 = min(p0 + 0u, lastp);
    let q1 = min(p0 + 1u, lastp);
    let q2 = min(p0 + 2u, lastp);
    let q3 = min(p0 + 3u, lastp);
    let q4 = min(p0 + 4u, lastp);
    let q5 = min(p0 + 5u, lastp);
    let q6 = min(p0 + 6u, lastp);
    let q7 = min(p0 + 7u, lastp);
    let kn = prm.k;
    let c = prm.c;
    let w4 = prm.cb_pad / 4u;
    let col0 = cb * 8u;
    let b0 = b[cb * 2u];
    let b1 = b[cb * 2u + 1u];
    let zero = vec4<f32>(0.0);
    var s00 = zero; var s01 = zero;
    var s10 = zero; var s11 = zero;
    var s20 = zero; var s21 = zero;
    var s30 = zero; var s31 = zero;
    var s40 = zero; var s41 = zero;
    var s50 = zero; var s51 = zero;
    var s60 = zero; var s61 = zero;
    var s70 = zero; var s71 = zero;
    for (var kk = 0u; kk < kn; kk++) {
        let r0 = q0 * kn + kk;
        let r1 = q1 * kn + kk;
        let r2 = q2 * kn + kk;
        let r3 = q3 * kn + kk;
        let r4 = q4 * kn + kk;
        let r5 = q5 * kn + kk;
        let r6 = q6 * kn + kk;
        let r7 = q7 * kn + kk;
        var g00 = b0; var g01 = b1;
        var g10 = b0; var g11 = b1;
        var g20 = b0; var g21 = b1;
        var g30 = b0; var g31 = b1;
        var g40 = b0; var g41 = b1;
        var g50 = b0; var g51 = b1;
        var g60 = b0; var g61 = b1;
        var g70 = b0; var g71 = b1;
        for (var i = 0u; i < c; i++) {
            let wi = i * w4 + cb * 2u;
            let w0 = w[wi];
            let w1 = w[wi + 1u];
            let v0 = h[r0 * c + i]; g00 += v0 * w0; g01 += v0 * w1;
            let v1 = h[r1 * c + i]; g10 += v1 * w0; g11 += v1 * w1;
            let v2 = h[r2 * c + i]; g20 += v2 * w0; g21 += v2 * w1;
            let v3 = h[r3 * c + i]; g30 += v3 * w0; g31 += v3 * w1;
            let v4 = h[r4 * c + i]; g40 += v4 * w0; g41 += v4 * w1;
            let v5 = h[r5 * c + i]; g50 += v5 * w0; g51 += v5 * w1;
            let v6 = h[r6 * c + i]; g60 += v6 * w0; g61 += v6 * w1;
            let v7 = h[r7 * c + i]; g70 += v7 * w0; g71 += v7 * w1;
        }
        s00 += max(g00, zero) * hsel(r0, col0); s01 += max(g01, zero) * hsel(r0, col0 + 4u);
        s10 += max(g10, zero) * hsel(r1, col0); s11 += max(g11, zero) * hsel(r1, col0 + 4u);
        s20 += max(g20, zero) * hsel(r2, col0); s21 += max(g21, zero) * hsel(r2, col0 + 4u);
        s30 += max(g30, zero) * hsel(r3, col0); s31 += max(g31, zero) * hsel(r3, col0 + 4u);
        s40 += max(g40, zero) * hsel(r4, col0); s41 += max(g41, zero) * hsel(r4, col0 + 4u);
        s50 += max(g50, zero) * hsel(r5, col0); s51 += max(g51, zero) * hsel(r5, col0 + 4u);
        s60 += max(g60, zero) * hsel(r6, col0); s61 += max(g61, zero) * hsel(r6, col0 + 4u);
        s70 += max(g70, zero) * hsel(r7, col0); s71 += max(g71, zero) * hsel(r7, col0 + 4u);
    }
    store(p0 + 0u, col0, s00, s01);
    store(p0 + 1u, col0, s10, s11);
    store(p0 + 2u, col0, s20, s21);
    store(p0 + 3u, col0, s30, s31);
    store(p0 + 4u, col0, s40, s41);
    store(p0 + 5u, col0, s50, s51);
    store(p0 + 6u, col0, s60, s61);
    store(p0 + 7u, col0, s70, s71);
}

fn store(p: u32, col0: u32, lo: vec4<f32>, hi: vec4<f32>) {
    if (p >= prm.np) {
        return;
    }
    let base = p * prm.cb;
    for (var j = 0u; j < 4u; j++) {
        if (col0 + j < prm.cb) {
            s[base + col0 + j] = lo[j];
        }
        if (col0 + 4u + j < prm.cb) {
            s[base + col0 + 4u + j] = hi[j];
        }
    }
}
