//! Whether coordinates survive float32: the writers keep output vertices bit-identical to the
//! input points, so they switch to double (PLY) or warn (STL) by these round-trip checks.

/// Whether PLY must store these coordinates as `double`: some one would change as f32
/// ([`exact_in_f32`]). Output vertices are the input points bit for bit, so a georeferenced
/// double cloud (x ~ 512345, where an f32 step is 1/32) stays double, while a cloud read from
/// a float file stays as compact as it came.
pub fn needs_double<'a>(coords: impl IntoIterator<Item = &'a f64>) -> bool {
    !coords.into_iter().all(|&c| exact_in_f32(c))
}

/// Whether `v` is stored exactly by an f32 (a round trip, not a range check). NaN counts as
/// exact: it stays NaN, and NaN points are never part of the mesh.
pub fn exact_in_f32(v: f64) -> bool {
    v.is_nan() || (v as f32) as f64 == v
}

/// How many of `points` a float32 format (STL) moves: points with a coordinate that is not an
/// f32 value.
pub fn rounded_in_f32<'a>(points: impl IntoIterator<Item = &'a [f64; 3]>) -> u64 {
    points
        .into_iter()
        .filter(|p| !p.iter().all(|&c| exact_in_f32(c)))
        .count() as u64
}
