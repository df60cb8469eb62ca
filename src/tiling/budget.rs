//! `--max-memory`: how a memory budget bounds the run. A cost model measured on this code
//! (bench/tiling_bench.py, bench/RESULTS.md): meshing in memory takes ~600 bytes per point; a
//! tiled run ~4 KB per point of tile size (the tile's KNN index, patches, candidates, and the
//! tiles waiting for their neighbours) plus ~120 bytes per point of a cloud held in memory
//! (none once spilled to files), plus 8 bytes per point and input attribute when a cloud is
//! read whole with its attributes (the out-of-core route re-reads them when it writes), plus
//! a fixed ~130 MB (binary, model, detection batch buffers, thread stacks).

/// Bytes per point of an in-memory (untiled) run.
pub const IN_MEMORY_BYTES_PER_POINT: u64 = 600;
/// Bytes per point of tile size in a tiled run.
pub const TILE_BYTES_PER_POINT: u64 = 4_000;
/// Bytes per point of a cloud held in memory by a tiled run (not spilled).
pub const HELD_BYTES_PER_POINT: u64 = 120;
/// Fixed cost of any run.
pub const BASE_BYTES: u64 = 130 << 20;
/// Smallest useful tile: below this, halos outweigh the tiles.
pub const MIN_TILE_POINTS: usize = 2_000;

/// Parses a size: bytes, or with a suffix K, M, G, T (powers of 1024; "KB", "MiB", ... too).
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let x: f64 = num
        .parse()
        .map_err(|_| format!("'{s}' is not a size (e.g. 2G, 1500M)"))?;
    let mult = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 1u64,
        "K" | "KB" | "KIB" => 1 << 10,
        "M" | "MB" | "MIB" => 1 << 20,
        "G" | "GB" | "GIB" => 1 << 30,
        "T" | "TB" | "TIB" => 1 << 40,
        _ => return Err(format!("'{s}': unknown size unit (use K, M, G or T)")),
    };
    let bytes = x * mult as f64;
    if !(bytes.is_finite() && bytes >= 1.0 && bytes < u64::MAX as f64) {
        return Err(format!("'{s}' is not a usable size"));
    }
    Ok(bytes as u64)
}

fn mb(b: u64) -> String {
    format!("{:.0} MB", b as f64 / (1u64 << 20) as f64)
}

/// Bytes an untiled run of `n` points takes, with `attribute_bytes` per point of attribute
/// values read with the cloud (the reader holds every attribute of the input as a double).
pub fn in_memory_bytes(n: u64, attribute_bytes: u64) -> u64 {
    BASE_BYTES + n.saturating_mul(IN_MEMORY_BYTES_PER_POINT + attribute_bytes)
}

/// Whether an untiled run of `n` points (see [`in_memory_bytes`]) fits in `budget`.
pub fn fits_in_memory(n: u64, attribute_bytes: u64, budget: u64) -> bool {
    in_memory_bytes(n, attribute_bytes) <= budget
}

/// How a tiled run of `n` points keeps within `budget`: the tile size (at most `requested`)
/// and whether the cloud must be spilled to files. Errors, before any work, when even the
/// smallest useful tile does not fit.
pub fn tiled_plan(n: u64, requested: usize, budget: u64) -> Result<(usize, bool), String> {
    let room = |held: u64| budget.saturating_sub(BASE_BYTES + held) / TILE_BYTES_PER_POINT;
    let held = n.saturating_mul(HELD_BYTES_PER_POINT);
    let (tile, spill) = if room(held) >= MIN_TILE_POINTS as u64 {
        (room(held), false)
    } else {
        (room(0), true)
    };
    if tile < MIN_TILE_POINTS as u64 && (n as usize) > tile as usize {
        let need = BASE_BYTES + MIN_TILE_POINTS as u64 * TILE_BYTES_PER_POINT;
        return Err(format!(
            "memory budget {}: too small for this cloud; a tiled run needs at least {}",
            mb(budget),
            mb(need)
        ));
    }
    Ok(((tile as usize).min(requested).max(1), spill))
}

/// The error for a tile that exceeds the budget (a single dense grid cell, which cannot be
/// split further).
pub fn tile_too_large(points: usize, budget: u64) -> String {
    format!(
        "memory budget {}: a tile of {points} points (one dense grid cell) needs about {}",
        mb(budget),
        mb(BASE_BYTES + points as u64 * TILE_BYTES_PER_POINT)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("2G").unwrap(), 2 << 30);
        assert_eq!(parse_size("1500M").unwrap(), 1500 << 20);
        assert_eq!(parse_size("512 MiB").unwrap(), 512 << 20);
        assert_eq!(parse_size("1000000").unwrap(), 1_000_000);
        assert_eq!(parse_size("1.5g").unwrap(), 3 << 29);
        for bad in ["", "G", "-1G", "12X", "0", "nanM"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn attributes_read_with_the_cloud_count_against_the_budget() {
        let n = 1_000_000;
        let budget = in_memory_bytes(n, 0) + n * 8;
        assert!(fits_in_memory(n, 0, budget));
        assert!(fits_in_memory(n, 8, budget));
        assert!(!fits_in_memory(n, 16, budget), "two attributes do not fit");
    }

    #[test]
    fn tile_size_follows_the_budget() {
        let (t, spill) = tiled_plan(20_000_000, 200_000, 2 << 30).unwrap();
        assert!(!spill || t >= MIN_TILE_POINTS);
        assert!(BASE_BYTES + t as u64 * TILE_BYTES_PER_POINT <= 2 << 30);
        // a small budget forces spilling and small tiles, still within the budget
        let (t2, spill2) = tiled_plan(20_000_000, 200_000, 300 << 20).unwrap();
        assert!(spill2 && t2 < t && t2 >= MIN_TILE_POINTS);
        assert!(BASE_BYTES + t2 as u64 * TILE_BYTES_PER_POINT <= 300 << 20);
        // the requested size is an upper bound
        assert_eq!(tiled_plan(1_000_000, 5_000, 2 << 30).unwrap().0, 5_000);
        // too small for any tile: an error naming what is needed
        let e = tiled_plan(1_000_000, 200_000, 50 << 20).unwrap_err();
        assert!(e.contains("at least"), "{e}");
    }
}
