// Stage `encode` (CPU twin: detect::cpu::encode): positional encoding of the patch rows.
//
// pe[r, 0..3]             = x_r
// pe[r, 3 + c*L + i]      = sin(2^i x_c)
// pe[r, 3 + 3L + c*L + i] = cos(2^i x_c)
//
// One invocation per (row, coordinate c); it loops over the L levels. The argument 2^i x is
// exact in f32; it is reduced modulo 2 pi in fixed point: |x| / (2 pi) = m * C * 2^e with m the
// 24-bit mantissa and C a 96-bit 1/(2 pi), so the 128-bit product m*C is computed once per
// coordinate and each level only moves the binary point by one bit. The result is accurate to
// ~1e-7 absolute at every level, unlike the hardware sin/cos, whose accuracy is only
// specified on [-pi, pi].

struct Params {
    rows: u32,     // number of rows (patches * K)
    levels: u32,   // L
    width: u32,    // 3 + 6 L
    _p0: u32,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> pe: array<f32>;

// sin/cos helpers: shaders/lib/trig.wgsl, prepended by src/detect/gpu/buffers.rs.

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    let gid = (wg.y * nwg.x + wg.x) * 64u + li;
    let row = gid / 3u;
    if (row >= prm.rows) {
        return;
    }
    let c = gid % 3u;
    let xv = x[gid];
    let base = row * prm.width;
    pe[base + c] = xv;
    let bits = bitcast<u32>(xv);
    let ex = (bits >> 23u) & 0xffu;
    let neg = (bits >> 31u) != 0u;
    let p = turns_product((bits & 0x7fffffu) | 0x800000u);
    let a = abs(xv);
    let levels = prm.levels;
    let so = base + 3u + c * levels;
    let co = so + 3u * levels;
    for (var i = 0u; i < levels; i++) {
        let sc = sincos_level(a, ex, p, i);
        pe[so + i] = select(sc.x, -sc.x, neg);
        pe[co + i] = sc.y;
    }
}
