// Accurate f32 sin/cos shared by encode.wgsl and decode.wgsl; src/detect/gpu/buffers.rs
// prepends this file to both (WGSL has no include), and tests/it/gpu_shaders.rs validates the
// composed sources.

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
