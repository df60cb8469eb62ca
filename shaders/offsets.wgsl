// Stage `offsets` (CPU twin: detect::cpu::offsets): the S offset triples of selected cells only.
//
// off[e, col] = b_o[t*S3 + col] + z[patch] . W_o[:, t*S3 + col], col < S3 = S*3.
// One invocation per selected entry; W_o is stored per cell as [T][G][S4] vec4 (S3 padded to
// 4 * S4 <= 16 columns with zeros), so the z row is read once and the weights of one input are
// one to four contiguous vec4 loads.

struct Params {
    count: u32,   // selected entries
    g: u32,       // global width G
    s3: u32,      // S * 3
    t: u32,       // cells T
    s4: u32,      // ceil(S3 / 4), 1..4
    _p0: u32,
    _p1: u32,
    _p2: u32,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> z: array<f32>;
@group(0) @binding(2) var<storage, read> keys: array<u32>;
@group(0) @binding(3) var<storage, read> w: array<vec4<f32>>;
@group(0) @binding(4) var<storage, read> b: array<f32>;
@group(0) @binding(5) var<storage, read_write> off: array<f32>;

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    let e = (wg.y * nwg.x + wg.x) * 64u + li;
    if (e >= prm.count) {
        return;
    }
    let key = keys[e];
    let pid = key / prm.t;
    let cell = key % prm.t;
    let g = prm.g;
    let s4 = prm.s4;
    let zero = vec4<f32>(0.0);
    var a0 = zero;
    var a1 = zero;
    var a2 = zero;
    var a3 = zero;
    let zb = pid * g;
    let wb = cell * g * s4;
    for (var i = 0u; i < g; i++) {
        let zv = z[zb + i];
        let wr = wb + i * s4;
        a0 += zv * w[wr];
        if (s4 > 1u) {
            a1 += zv * w[wr + 1u];
        }
        if (s4 > 2u) {
            a2 += zv * w[wr + 2u];
        }
        if (s4 > 3u) {
            a3 += zv * w[wr + 3u];
        }
    }
    let s3 = prm.s3;
    let ob = e * s3;
    let bb = cell * s3;
    for (var j = 0u; j < s3; j++) {
        let q = j >> 2u;
        let v = select(select(a0, a1, q == 1u), select(a2, a3, q == 3u), q >= 2u);
        off[ob + j] = b[bb + j] + v[j & 3u];
    }
}
