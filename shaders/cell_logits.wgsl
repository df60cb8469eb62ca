// Stage `cell_logits` (CPU twin: detect::cpu::cell_logits): logits = z @ W_l + b_l, no activation.
//
// Register-blocked matmul without workgroup memory: each invocation computes a TM x TN block
// of y (8 rows x 8 columns, 16 vec4 accumulators). Neighbouring invocations take neighbouring
// column blocks of the same rows, so the W reads (vec4, row-major [k, n_pad]) are coalesced and
// the x reads are broadcasts. W and b are padded with zero columns to n_pad (a multiple of 8).

struct Params {
    m: u32,       // rows
    k: u32,       // inputs per row
    n: u32,       // outputs per row (row stride of y)
    n_pad: u32,   // padded outputs (row stride of W, multiple of 8)
    relu: u32,    // 1: ReLU
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read> w: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read> b: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read_write> y: array<f32>;

const TM: u32 = 8u;

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    let gid = (wg.y * nwg.x + wg.x) * 64u + li;
    let ncb = prm.n_pad / 8u;
    let rb = gid / ncb;
    let cb = gid % ncb;
    let row0 = rb * TM;
    if (row0 >= prm.m) {
        return;
    }
    let last = prm.m - 1u;
    let w4 = prm.n_pad / 4u;
    let b0 = b[cb * 2u];
    let b1 = b[cb * 2u + 1u];
    var a00 = b0; var a01 = b1; var a10 = b0; var a11 = b1;
    var a20 = b0; var a21 = b1; var a30 = b0; var a31 = b1;
    var a40 = b0; var a41 = b1; var a50 = b0; var a51 = b1;
    var a60 = b0; var a61 = b1; var a70 = b0; var a71 = b1;
    let k = prm.k;
    let x0 = min(row0, last) * k;
    let x1 = min(row0 + 1u, last) * k;
    let x2 = min(row0 + 2u, last) * k;
    let x3 = min(row0 + 3u, last) * k;
    let x4 = min(row0 + 4u, last) * k;
    let x5 = min(row0 + 5u, last) * k;
    let x6 = min(row0 + 6u, last) * k;
    let x7 = min(row0 + 7u, last) * k;
    for (var i = 0u; i < k; i++) {
        let wi = i * w4 + cb * 2u;
        let w0 = w[wi];
        let w1 = w[wi + 1u];
        let v0 = x[x0 + i]; a00 += v0 * w0; a01 += v0 * w1;
        let v1 = x[x1 + i]; a10 += v1 * w0; a11 += v1 * w1;
        let v2 = x[x2 + i]; a20 += v2 * w0; a21 += v2 * w1;
        let v3 = x[x3 + i]; a30 += v3 * w0; a31 += v3 * w1;
        let v4 = x[x4 + i]; a40 += v4 * w0; a41 += v4 * w1;
        let v5 = x[x5 + i]; a50 += v5 * w0; a51 += v5 * w1;
        let v6 = x[x6 + i]; a60 += v6 * w0; a61 += v6 * w1;
        let v7 = x[x7 + i]; a70 += v7 * w0; a71 += v7 * w1;
    }
    store(row0, cb, a00, a01);
    store(row0 + 1u, cb, a10, a11);
    store(row0 + 2u, cb, a20, a21);
    store(row0 + 3u, cb, a30, a31);
    store(row0 + 4u, cb, a40, a41);
    store(row0 + 5u, cb, a50, a51);
    store(row0 + 6u, cb, a60, a61);
    store(row0 + 7u, cb, a70, a71);
}

fn store(row: u32, cb: u32, lo: vec4<f32>, hi: vec4<f32>) {
    if (row >= prm.m) {
        return;
    }
    var v0 = lo;
    var v1 = hi;
    if (prm.relu != 0u) {
        v0 = max(v0, vec4<f32>(0.0));
        v1 = max(v1, vec4<f32>(0.0));
    }
    let base = row * prm.n;
    let c0 = cb * 8u;
    for (var j = 0u; j < 4u; j++) {
        if (c0 + j < prm.n) {
            y[base + c0 + j] = v0[j];
        }
        if (c0 + 4u + j < prm.n) {
            y[base + c0 + 4u + j] = v1[j];
        }
    }
}
