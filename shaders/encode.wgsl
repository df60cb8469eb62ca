// Stage `encode` (CPU twin: detect::cpu::encode): positional encoding of the patch rows.
//
// pe[r, 0..3]           = x_r
// pe[r, 3 + c*L + i]    = sin(2^i x_c)
// pe[r, 3 + 3L + c*L + i] = cos(2^i x_c)
//
// One invocation per (row, c*L + i); it computes both the sine and the cosine. The argument
// 2^i x is exact in f32; it is reduced modulo 2 pi in fixed point (x times a 96-bit 1/(2 pi)),
// so the result is accurate (~1e-7 absolute) at every level, unlike the hardware sin/cos,
// whose accuracy is only specified on [-pi, pi].

struct Params {
    rows: u32,     // number of rows (patches * K)
    levels: u32,   // L
    width: u32,    // 3 + 6 L
    _pad: u32,
}

@group(0) @binding(0) var<uniform> prm: Params;
@group(0) @binding(1) var<storage, read> x: array<f32>;
@group(0) @binding(2) var<storage, read_write> pe: array<f32>;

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

// sin and cos of r, |r| <= pi/4 (Taylor to r^13 / r^14: truncation < 1e-12).
fn sincos_poly(r: f32) -> vec2<f32> {
    let r2 = r * r;
    let s = r * (1.0 + r2 * (-1.0 / 6.0 + r2 * (1.0 / 120.0 + r2 * (-1.0 / 5040.0
        + r2 * (1.0 / 362880.0 + r2 * (-1.0 / 39916800.0 + r2 * (1.0 / 6227020800.0)))))));
    let c = 1.0 + r2 * (-0.5 + r2 * (1.0 / 24.0 + r2 * (-1.0 / 720.0 + r2 * (1.0 / 40320.0
        + r2 * (-1.0 / 3628800.0 + r2 * (1.0 / 479001600.0 + r2 * (-1.0 / 87178291200.0)))))));
    return vec2<f32>(s, c);
}

// (sin, cos) of a * 2^level for any finite f32 a (exact argument, accurate reduction).
fn sincos_scaled(a: f32, level: u32) -> vec2<f32> {
    let bits = bitcast<u32>(a);
    let neg = (bits >> 31u) != 0u;
    let ex = (bits >> 23u) & 0xffu;
    let scaled_small = abs(a) * exp2(f32(level));
    var sc: vec2<f32>;
    if (ex == 0u || scaled_small <= 0.78539816) {
        // Small argument (or zero/subnormal): no reduction needed.
        sc = sincos_poly(scaled_small);
    } else {
        // |a| = m * 2^(ex - 150); turns = |a| 2^level / (2 pi) = m * C * 2^(ex - 150 + level - 96)
        // with C = floor(2^96 / (2 pi)). The binary point of m*C sits at bit 246 - ex - level.
        let m = (bits & 0x7fffffu) | 0x800000u;
        let q0 = mul_wide(m, 0x7f09d5f4u);
        let q1 = mul_wide(m, 0x9391054au);
        let q2 = mul_wide(m, 0x28be60dbu);
        var p: array<u32, 4>;
        p[0] = q0.y;
        let s1 = q0.x + q1.y;
        let c1 = select(0u, 1u, s1 < q0.x);
        p[1] = s1;
        let s2a = q1.x + q2.y;
        let c2a = select(0u, 1u, s2a < q1.x);
        let s2 = s2a + c1;
        let c2b = select(0u, 1u, s2 < s2a);
        p[2] = s2;
        p[3] = q2.x + c2a + c2b;
        let bp = i32(246u) - i32(ex) - i32(level);
        // The 32 bits just below the binary point: the fraction of a turn.
        let lo = bp - 32;
        var f: u32 = 0u;
        if (lo >= 0 && lo < 96) {
            let w = u32(lo) / 32u;
            let s = u32(lo) % 32u;
            if (s == 0u) {
                f = p[w];
            } else {
                f = (p[w] >> s) | (p[w + 1u] << (32u - s));
            }
        } else if (lo < 0 && lo > -32) {
            // Binary point so low that the fraction's low bits fall off the product (huge
            // arguments): keep what there is.
            f = p[0] << u32(-lo);
        }
        // Octant-centred reduction: q = round(turns * 4) mod 4, r in [-pi/4, pi/4).
        let g = f + 0x20000000u;
        let quadrant = g >> 30u;
        let rem = i32(g & 0x3fffffffu) - 0x20000000;
        let r = f32(rem) * 1.4629180792671596e-9; // 2 pi / 2^32
        let t = sincos_poly(r);
        switch quadrant {
            case 0u: { sc = t; }
            case 1u: { sc = vec2<f32>(t.y, -t.x); }
            case 2u: { sc = vec2<f32>(-t.x, -t.y); }
            default: { sc = vec2<f32>(-t.y, t.x); }
        }
    }
    if (neg) {
        sc.x = -sc.x;
    }
    return sc;
}

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) wg: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
    @builtin(local_invocation_index) li: u32,
) {
    let gid = (wg.y * nwg.x + wg.x) * 64u + li;
    let per_row = 3u * prm.levels;
    let row = gid / per_row;
    if (row >= prm.rows) {
        return;
    }
    let j = gid % per_row;
    let c = j / prm.levels;
    let level = j % prm.levels;
    let xv = x[row * 3u + c];
    let base = row * prm.width;
    if (j < 3u) {
        pe[base + j] = x[row * 3u + j];
    }
    let sc = sincos_scaled(xv, level);
    pe[base + 3u + j] = sc.x;
    pe[base + 3u + 3u * prm.levels + j] = sc.y;
}
