// Stage `offsets` (CPU twin: detect::cpu::offsets): the S offset triples of selected cells only.
//
// off[e, col] = b_o[t*S3 + col] + z[patch] . W_o[:, t*S3 + col], col < S3 = S*3.
// One invocation per selected entry; W_o is stored per cell as [T][G][S3] so that the S3
// weights of one input are contiguous, and the z row is read once.

struct Params {
    count: u32,   // selected entries
    g: u32,       // global width G
    s3: u32,      // S * 3 (<= 16)
    t: u32,       // cells T
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> z: array<f32>;
@group(0) @binding(2) var<storage, read> keys: array<u32>;
@group(0) @binding(3) var<storage, read> w: array<f32>;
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
    let s3 = prm.s3;
    var acc: array<f32, 16>;
    for (var j = 0u; j < 16u; j++) {
        acc[j] = 0.0;
    }
    let zb = pid * g;
    let wb = cell * g * s3;
    for (var i = 0u; i < g; i++) {
        let zv = z[zb + i];
        let wr = wb + i * s3;
        for (var j = 0u; j < s3; j++) {
            acc[j] += zv * w[wr + j];
        }
    }
    for (var j = 0u; j < s3; j++) {
        off[e * s3 + j] = b[cell * s3 + j] + acc[j];
    }
}
