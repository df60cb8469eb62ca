// Stage `dense` (CPU twin: detect::cpu::dense): y = act(x @ W + b) for the point and global MLPs;
// also stage `cell_logits` (CPU twin: detect::cpu::cell_logits): logits = z @ W_l + b_l (relu = 0).
//
// Register-blocked matmul without workgroup memory (barriers are slow on software adapters,
// and the blocks are small enough to live in registers on real GPUs): each invocation
// computes a TM x TN block of y (8 rows x 16 columns, 32 vec4 accumulators). Neighbouring
// invocations take neighbouring column blocks of the same rows, so the W reads (vec4,
// row-major [k, n_pad]) are coalesced and the x reads are broadcasts. W and b are padded with
// zero columns to n_pad (a multiple of 16).

struct Params {
    rows: u32,    // rows of x and y
    n_in: u32,    // inputs per row (row stride of x)
    n_out: u32,   // outputs per row (row stride of y)
    n_pad: u32,   // padded outputs (row stride of W, multiple of 16)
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
    let ncb = prm.n_pad / 16u;
    let rb = gid / ncb;
    let cb = gid % ncb;
    let row0 = rb * TM;
    if (row0 >= prm.rows) {
        return;
    }
    let last = prm.rows - 1u;
    let w4 = prm.n_pad / 4u;
    let k = prm.n_in;
    let b0 = b[cb * 4u + 0u];
    let b1 = b[cb * 4u + 1u];
    let b2 = b[cb * 4u + 2u];
    let b3 = b[cb * 4u + 3u];
    let x0 = min(row0 + 0u, last) * k;
    var a00 = b0;
    var a01 = b1;
    var a02 = b2;
    var a03 = b3;
    let x1 = min(row0 + 1u, last) * k;
    var a10 = b0;
    var a11 = b1;
    var a12 = b2;
    var a13 = b3;
    let x2 = min(row0 + 2u, last) * k;
    var a20 = b0;
    var a21 = b1;
    var a22 = b2;
    var a23 = b3;
    let x3 = min(row0 + 3u, last) * k;
    var a30 = b0;
    var a31 = b1;
    var a32 = b2;
    var a33 = b3;
    let x4 = min(row0 + 4u, last) * k;
    var a40 = b0;
    var a41 = b1;
    var a42 = b2;
    var a43 = b3;
    let x5 = min(row0 + 5u, last) * k;
    var a50 = b0;
    var a51 = b1;
    var a52 = b2;
    var a53 = b3;
    let x6 = min(row0 + 6u, last) * k;
    var a60 = b0;
    var a61 = b1;
    var a62 = b2;
    var a63 = b3;
    let x7 = min(row0 + 7u, last) * k;
    var a70 = b0;
    var a71 = b1;
    var a72 = b2;
    var a73 = b3;
    for (var i = 0u; i < k; i++) {
        let wi = i * w4 + cb * 4u;
        let w0 = w[wi + 0u];
        let w1 = w[wi + 1u];
        let w2 = w[wi + 2u];
        let w3 = w[wi + 3u];
        let v0 = x[x0 + i]; a00 += v0 * w0; a01 += v0 * w1; a02 += v0 * w2; a03 += v0 * w3;
        let v1 = x[x1 + i]; a10 += v1 * w0; a11 += v1 * w1; a12 += v1 * w2; a13 += v1 * w3;
        let v2 = x[x2 + i]; a20 += v2 * w0; a21 += v2 * w1; a22 += v2 * w2; a23 += v2 * w3;
        let v3 = x[x3 + i]; a30 += v3 * w0; a31 += v3 * w1; a32 += v3 * w2; a33 += v3 * w3;
        let v4 = x[x4 + i]; a40 += v4 * w0; a41 += v4 * w1; a42 += v4 * w2; a43 += v4 * w3;
        let v5 = x[x5 + i]; a50 += v5 * w0; a51 += v5 * w1; a52 += v5 * w2; a53 += v5 * w3;
        let v6 = x[x6 + i]; a60 += v6 * w0; a61 += v6 * w1; a62 += v6 * w2; a63 += v6 * w3;
        let v7 = x[x7 + i]; a70 += v7 * w0; a71 += v7 * w1; a72 += v7 * w2; a73 += v7 * w3;
    }
    store(row0 + 0u, cb * 4u + 0u, a00);
    store(row0 + 0u, cb * 4u + 1u, a01);
    store(row0 + 0u, cb * 4u + 2u, a02);
    store(row0 + 0u, cb * 4u + 3u, a03);
    store(row0 + 1u, cb * 4u + 0u, a10);
    store(row0 + 1u, cb * 4u + 1u, a11);
    store(row0 + 1u, cb * 4u + 2u, a12);
    store(row0 + 1u, cb * 4u + 3u, a13);
    store(row0 + 2u, cb * 4u + 0u, a20);
    store(row0 + 2u, cb * 4u + 1u, a21);
    store(row0 + 2u, cb * 4u + 2u, a22);
    store(row0 + 2u, cb * 4u + 3u, a23);
    store(row0 + 3u, cb * 4u + 0u, a30);
    store(row0 + 3u, cb * 4u + 1u, a31);
    store(row0 + 3u, cb * 4u + 2u, a32);
    store(row0 + 3u, cb * 4u + 3u, a33);
    store(row0 + 4u, cb * 4u + 0u, a40);
    store(row0 + 4u, cb * 4u + 1u, a41);
    store(row0 + 4u, cb * 4u + 2u, a42);
    store(row0 + 4u, cb * 4u + 3u, a43);
    store(row0 + 5u, cb * 4u + 0u, a50);
    store(row0 + 5u, cb * 4u + 1u, a51);
    store(row0 + 5u, cb * 4u + 2u, a52);
    store(row0 + 5u, cb * 4u + 3u, a53);
    store(row0 + 6u, cb * 4u + 0u, a60);
    store(row0 + 6u, cb * 4u + 1u, a61);
    store(row0 + 6u, cb * 4u + 2u, a62);
    store(row0 + 6u, cb * 4u + 3u, a63);
    store(row0 + 7u, cb * 4u + 0u, a70);
    store(row0 + 7u, cb * 4u + 1u, a71);
    store(row0 + 7u, cb * 4u + 2u, a72);
    store(row0 + 7u, cb * 4u + 3u, a73);
}

fn store(row: u32, c4: u32, v: vec4<f32>) {
    if (row >= prm.rows) {
        return;
    }
    var o = v;
    if (prm.relu != 0u) {
        o = max(o, vec4<f32>(0.0));
    }
    let base = row * prm.n_out;
    let c0 = c4 * 4u;
    for (var j = 0u; j < 4u; j++) {
        if (c0 + j < prm.n_out) {
            y[base + c0 + j] = o[j];
        }
    }
}
